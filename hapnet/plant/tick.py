"""The two carriages on a tick's floats: one list per DoF, as the endpoint's kernel runs.

:class:`TickHsiArm` and :class:`TickTeleoperator` are :class:`~hapnet.plant.device.HsiArm`
and :class:`~hapnet.plant.device.Teleoperator` for the one-sample job (a daemon's, or
``hapnet.Link``'s, or the simulator's closed loop of ``(dof,)`` channels): the same equations
(that module's docstring: the HSI's implicit velocity, trap 1; the teleoperator's backward-Euler
sub-steps with the command's gain, trap 2), the same operations in the same order on IEEE
doubles, so the same state to the bit (``tests/plant/test_tick_plant.py`` holds them equal
under hypothesis). The array classes keep the batch job: DoF × trials in ``perceive``.

They are wave ports in floats (:data:`wave_floats`): ``step`` takes the received wave as one
float per DoF and returns the sent wave as a list, and the port state (``position_m``,
``velocity_m_per_s``, ``force_n``) is a list per DoF, as the log records it. ``push`` and
``follow``, the measured device protocol's side (:mod:`hapnet.devices.sim`), take any sequence
of floats (an array from that protocol's edge too).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.core.wave import check_impedance
from hapnet.errors import ConfigError
from hapnet.plant.device import HsiParams, TeleoperatorParams, port_passivity_margin
from hapnet.plant.environment import Environment
from hapnet.plant.operator import ArmParams, Intent, intent_at

Floats = list[float]


def _floats(values: Sequence[float] | FloatArray) -> Floats:
    """One float per DoF, from a list or an array (the measured protocol's edge)."""
    if isinstance(values, np.ndarray):
        result: Floats = values.tolist()
        return result
    return [float(v) for v in values]


def _per_channel(value: object, dof: int, name: str) -> Floats:
    """A parameter given as one value or one per DoF (a cohort's arm), as ``dof`` floats."""
    array = np.asarray(value, dtype=np.float64)
    try:
        result: Floats = np.broadcast_to(array, (dof,)).tolist()
    except ValueError:
        raise ConfigError(name, array.shape, f"one value or {dof} (one per DoF)") from None
    return result


@dataclass(slots=True)
class TickHsiArm:
    """:class:`~hapnet.plant.device.HsiArm` of ``(dof,)`` channels, in floats."""

    b_n_s_per_m: float
    ts_s: float
    intent: Intent
    arm: ArmParams = field(default_factory=ArmParams)
    hsi: HsiParams = field(default_factory=HsiParams)
    position_m: Floats = field(init=False)
    velocity_m_per_s: Floats = field(init=False)
    force_n: Floats = field(init=False)
    """Force displayed during the last tick, ``f_c``."""
    time_s: float = field(init=False, default=0.0)
    _arm: list[tuple[float, float, float]] = field(init=False)
    """Per channel, the arm's (mass, stiffness, damping)."""
    _intent: list[tuple[float, float, float, float]] = field(init=False)
    """Per channel, the intent's parameters (:meth:`Intent.channels`)."""

    wave_floats: ClassVar[bool] = True
    """A wave port in floats (:mod:`hapnet.devices.waves`)."""

    def __post_init__(self) -> None:
        self.b_n_s_per_m = check_impedance(self.b_n_s_per_m)
        start, _ = self.intent.at(0.0)
        if start.ndim != 1:
            raise ConfigError("channels", start.shape, "(dof,) on the tick path")
        dof = start.shape[0]
        self.position_m = start.tolist()
        self.velocity_m_per_s = [0.0] * dof
        self.force_n = [0.0] * dof
        self._intent = self.intent.channels()
        arm = self.arm
        values = (arm.mass_kg, arm.stiffness_n_per_m, arm.damping_n_s_per_m)
        columns = [_per_channel(v, dof, "arm") for v in values]
        self._arm = list(zip(*columns, strict=True))

    def safe_step(self) -> Floats:
        """Advance one tick displaying zero force (the watchdog's safe state); sends a zero wave."""
        dof = len(self.position_m)
        self._advance([0.0] * dof, coupled=False)
        return [0.0] * dof

    def step(self, h_l: Sequence[float]) -> Floats:
        """Advance one tick with the received wave ``h_l``; return the wave to send, ``g_l``."""
        return self._advance(h_l, coupled=True)

    def push(self, force_n: Sequence[float] | FloatArray) -> None:
        """:meth:`HsiArm.push <hapnet.plant.device.HsiArm.push>`: one tick with a given force
        displayed on the HSI, against the hand."""
        ts, hsi = self.ts_s, self.hsi
        x_i, v_i = intent_at(self._intent, self.time_s)
        force = _floats(force_n)
        velocities, positions = [], []
        for x, v, f, xi, vi, (arm_mass, k_a, b_a) in zip(
            self.position_m, self.velocity_m_per_s, force, x_i, v_i, self._arm, strict=True
        ):
            mass = hsi.mass_kg + arm_mass
            rhs = (mass / ts) * v + k_a * (xi - x)
            rhs = rhs + b_a * vi - f
            velocity = rhs / (mass / ts + b_a + hsi.damping_n_s_per_m)
            velocities.append(velocity)
            positions.append(x + ts * velocity)
        self.force_n = force
        self.velocity_m_per_s = velocities
        self.position_m = positions
        self.time_s += ts

    def _advance(self, h_l: Sequence[float], coupled: bool) -> Floats:
        b = self.b_n_s_per_m if coupled else 0.0
        root = math.sqrt(2.0 * self.b_n_s_per_m)
        ts, hsi = self.ts_s, self.hsi
        x_i, v_i = intent_at(self._intent, self.time_s)
        positions, velocities, forces, waves = [], [], [], []
        for x, v, h, xi, vi, (arm_mass, k_a, b_a) in zip(
            self.position_m, self.velocity_m_per_s, h_l, x_i, v_i, self._arm, strict=True
        ):
            mass = hsi.mass_kg + arm_mass
            rhs = (mass / ts) * v + k_a * (xi - x)
            rhs = rhs + b_a * vi + (root * h if coupled else 0.0)
            velocity = rhs / (mass / ts + b + b_a + hsi.damping_n_s_per_m)
            forces.append(b * velocity - root * h if coupled else 0.0)
            velocities.append(velocity)
            positions.append(x + ts * velocity)
            waves.append(root * velocity - h)
        self.force_n = forces
        self.velocity_m_per_s = velocities
        self.position_m = positions
        self.time_s += ts
        return waves


@dataclass(slots=True)
class TickTeleoperator:
    """:class:`~hapnet.plant.device.Teleoperator` of ``(dof,)`` channels, in floats."""

    b_n_s_per_m: float
    ts_s: float
    env: Environment
    channels: tuple[int, ...]
    params: TeleoperatorParams = field(default_factory=TeleoperatorParams)
    position_m: Floats = field(init=False)
    velocity_m_per_s: Floats = field(init=False)
    force_n: Floats = field(init=False)
    """Measured contact force during the last tick, ``f_t`` (mean over sub-steps)."""
    command_m_per_s: Floats = field(init=False)
    """Velocity command during the last tick, ``v_c``."""
    command_position_m: Floats = field(init=False)
    """The integrated command ``x_c`` the controller tracks."""

    wave_floats: ClassVar[bool] = True
    """A wave port in floats (:mod:`hapnet.devices.waves`)."""

    def __post_init__(self) -> None:
        self.b_n_s_per_m = check_impedance(self.b_n_s_per_m)
        if len(self.channels) != 1:
            raise ConfigError("channels", self.channels, "(dof,) on the tick path")
        dof = int(self.channels[0])
        self.command_position_m = [0.0] * dof
        self.position_m = [0.0] * dof
        self.velocity_m_per_s = [0.0] * dof
        self.force_n = [0.0] * dof
        self.command_m_per_s = [0.0] * dof

    @property
    def port_passive(self) -> bool:
        """Whether the TO port is passive with this environment."""
        return port_passivity_margin(self.params, self.env) >= 0.0

    def safe_step(self) -> Floats:
        """Advance one tick with a zero velocity command (the watchdog's safe state): the servo
        holds its command position; sends a zero wave."""
        dof = len(self.position_m)
        self._advance([0.0] * dof, coupled=False)
        self.command_m_per_s = [0.0] * dof
        return [0.0] * dof

    def step(self, g_r: Sequence[float]) -> Floats:
        """Advance one tick with the received wave ``g_r``; return the wave to send, ``h_r``."""
        self._advance(g_r, coupled=True)
        b = self.b_n_s_per_m
        root, scale = math.sqrt(2.0 * b), math.sqrt(2.0 / b)
        force = self.force_n
        self.command_m_per_s = [(root * g - f) / b for g, f in zip(g_r, force, strict=True)]
        return [g - scale * f for g, f in zip(g_r, force, strict=True)]

    def follow(self, command_m_per_s: Sequence[float] | FloatArray) -> None:
        """:meth:`Teleoperator.follow <hapnet.plant.device.Teleoperator.follow>`: one tick
        tracking a given velocity command; ``x_c`` integrates the command."""
        command = _floats(command_m_per_s)
        self._integrate(command, 1.0, "follow")
        self.command_m_per_s = command

    def _advance(self, g_r: Sequence[float], coupled: bool) -> None:
        b = self.b_n_s_per_m
        root = math.sqrt(2.0 * b)
        p = self.params
        k_eff = p.velocity_gain_n_s_per_m + p.position_gain_n_per_m * (self.ts_s / p.substeps)
        gain = 1.0 + k_eff / b if coupled else 1.0
        references = [root * g / b for g in g_r]
        self._integrate(references, gain, "wave" if coupled else "hold")

    def _integrate(self, references: Floats, gain: float, track: str) -> None:
        """The sub-steps with the velocity reference ``a`` per channel: ``track`` ``wave``
        integrates ``x_c`` by ``a − f/b``, ``hold`` holds it, ``follow`` integrates it by the
        reference itself (:func:`~hapnet.plant.device.contact_step`'s equations)."""
        b = self.b_n_s_per_m
        p = self.params
        h = self.ts_s / p.substeps
        k_v, k_p = p.velocity_gain_n_s_per_m, p.position_gain_n_per_m
        k_eff = k_v + k_p * h
        env = self.env
        k_e, b_e, wall = env.stiffness_n_per_m, env.damping_n_s_per_m, env.wall_m
        m_over_h = p.mass_kg / h
        free_den = m_over_h + k_eff
        contact_c = k_e * h + b_e
        env_m_over_h = env.mass_kg / h
        if env.mass_kg:
            contact_c = contact_c + env_m_over_h
        contact_den = free_den + gain * contact_c
        bilateral, has_mass = env.bilateral, bool(env.mass_kg)
        engaged = bilateral or k_e > 0.0
        integrate_wave, integrate_follow = track == "wave", track == "follow"
        substeps = range(p.substeps)
        positions, velocities, commands, forces = [], [], [], []
        # Per channel, the same operations in the same order as contact_step's (bit-equal);
        # what does not change over the sub-steps is computed once.
        for a, x, v, x_c in zip(
            references, self.position_m, self.velocity_m_per_s, self.command_position_m, strict=True
        ):
            total = 0.0
            k_v_a, h_a = k_v * a, h * a
            for _ in substeps:
                known = m_over_h * v + k_v_a
                known = known + k_p * (x_c - x + h_a)
                v_free = known / free_den
                force = 0.0
                if engaged:
                    offset = k_e * (x - wall)
                    if has_mass:
                        offset = offset - env_m_over_h * v
                    v_contact = (known - gain * offset) / contact_den
                    f_contact = offset + contact_c * v_contact
                    if bilateral or (x + h * v_free > wall and f_contact > 0.0):
                        v, force = v_contact, f_contact
                    else:
                        v = v_free
                    total = total + force
                else:
                    v = v_free
                x = x + h * v
                if integrate_wave:
                    x_c = x_c + h * (a - force / b)
                elif integrate_follow:
                    x_c = x_c + h_a
            positions.append(x)
            velocities.append(v)
            commands.append(x_c)
            forces.append(total / p.substeps)
        self.position_m = positions
        self.velocity_m_per_s = velocities
        self.command_position_m = commands
        self.force_n = forces
