"""The two carriages: the HSI held by the operator's arm, and the velocity-controlled TO.

Both are the paper's linear actuators (2.5 kg carriage, friction compensated, 310 mm workspace,
312 N peak force) and step once per network tick with the wave they received, returning the wave
they send. Each is vectorized over channels (DoF, or DoF × trials): the batch job. A tick's
``(dof,)`` channels run the same equations in floats (:mod:`hapnet.plant.tick`).

**HSI (operator side), trap 1 of DESIGN.md §5.** The wave termination
``f_c = b·v_o − √(2b)·h_l`` (eq. 6) is a damper ``b`` on the HSI. Evaluated with the previous
velocity, free space (where the TO reflects the whole wave) has poles outside the unit circle once
``b·Ts/m`` exceeds the arm's damping. So ``v_o`` is solved implicitly together with the carriage's
velocity update and the arm's damping (backward Euler in velocity, symplectic Euler in position)::

    (m/Ts + b + B_a)·v' = (m/Ts)·v + K_a·(x_i − x) + B_a·v_i + √(2b)·h_l

and ``f_c``, ``g_l`` are formed from that ``v'``. The port then satisfies
``v_o·f_c = ½(g_l² − h_l²)`` exactly each tick, so the wave energy the channel sees is the
mechanical energy the operator exchanges.

**TO (teleoperator side), trap 2.** The TO is under PI velocity control: it tracks the
velocity command ``v_c`` and its integral ``x_c = ∫v_c``, ``F = K_v·(v_c − v) + K_p·(x_c − x)``.
Pure velocity control (``K_p = 0``) is a damper ``K_v`` against a rigid wall: the operator would
feel a 400 N·s/m damper instead of the wall and the HSI would drift away from the stopped TO on
every stroke, as a first version of this model showed. The command ``v_c = (√(2b)·g_r − f_t)/b``
contains ``−f_t/b``, which the controller turns into ``−(K'/b)·f_t`` (``K' = K_v + K_p·h``): the
contact stiffness seen by the TO mass is multiplied by ``G = 1 + K'/b`` (×11 with the defaults).
The TO and its environment are therefore integrated with backward Euler, unconditionally stable at
any stiffness, at ``substeps`` internal steps per tick (default 5, i.e. 5 kHz) for accuracy at
contact transitions. With the contact force ``f = F0 + C·v'`` (``F0 = K_e·(x − x_w)``,
``C = K_e·h + B_e``) and ``D = K_v·a + K_p·(x_c − x + h·a)``, ``a = √(2b)·g_r/b``, each sub-step
solves::

    (m/h + K' + G·C)·v' = (m/h)·v + D − G·F0          (free space: C = F0 = 0, G·C → 0)

The tick's ``f_t`` is the mean sub-step force, and ``v_c`` and ``h_r`` both use that same value,
so the port identity holds exactly on this side too.

The TO port ``Z_p = Z_e·Z_c/(m·s + Z_c + Z_e)`` (``Z_c = K_v + K_p/s``, ``Z_e = B_e + K_e/s``)
must be positive real for the loop to be stable for any delay: the channel being passive is not
enough if the TO reflects more wave energy than it receives. :func:`port_passivity_margin` checks
it; with too little contact damping the raw rigid loop diverges while the channel stays passive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hapnet.core.energy import FloatArray
from hapnet.core.wave import check_impedance
from hapnet.errors import ConfigError
from hapnet.plant.environment import TO_MASS_KG, Environment
from hapnet.plant.operator import ArmParams, Intent


def port_impedance(
    omega_rad_s: FloatArray, params: TeleoperatorParams, env: Environment
) -> npt.NDArray[np.complex128]:
    """``Z_p(jω) = Z_e·Z_c/(m·jω + Z_c + Z_e)``: contact force over commanded velocity."""
    s = 1j * omega_rad_s
    z_c = params.velocity_gain_n_s_per_m + params.position_gain_n_per_m / s
    z_e = env.mass_kg * s + env.damping_n_s_per_m + env.stiffness_n_per_m / s
    return np.asarray(z_e * z_c / (params.mass_kg * s + z_c + z_e), dtype=np.complex128)


def port_passivity_margin(params: TeleoperatorParams, env: Environment) -> float:
    """``min_ω Re Z_p(jω)`` over 0.01 Hz to 100 kHz, in N·s/m: ≥ 0 when the TO port is passive."""
    if env.stiffness_n_per_m == 0 and env.damping_n_s_per_m == 0 and env.mass_kg == 0:
        return 0.0
    omega = 2 * np.pi * np.logspace(-2, 5, 4000)
    return float(np.min(port_impedance(omega, params, env).real))


def contact_step(
    env: Environment,
    known: FloatArray,
    free_den: FloatArray | float,
    x: FloatArray,
    v: FloatArray,
    h: float,
    gain: float = 1.0,
) -> tuple[FloatArray, FloatArray]:
    """One backward-Euler sub-step of a carriage at ``(x, v)`` touching ``env``: the new velocity
    and the environment's force, from the free-space equation ``free_den·v' = known``.

    The force is ``F0 + C·v'`` with ``F0 = K_e·(x − x_w) − (M_e/h)·v`` and
    ``C = K_e·h + B_e + M_e/h`` (spring, damper and the environment's mass ``M_e``, all
    implicit); it enters the equation ``gain`` times (the teleoperator's command multiplies it,
    trap 2; a hand on the environment directly: 1). A wall (``bilateral`` False, no mass) acts
    only while the carriage is past it and the force pushes (unilateral); an attached
    environment acts always."""
    v_free = known / free_den
    k_e = env.stiffness_n_per_m
    if not env.bilateral and k_e == 0.0:
        return v_free, np.zeros_like(v_free)
    contact_c = k_e * h + env.damping_n_s_per_m
    offset = k_e * (x - env.wall_m)
    if env.mass_kg:
        contact_c = contact_c + env.mass_kg / h
        offset = offset - (env.mass_kg / h) * v
    v_contact = (known - gain * offset) / (free_den + gain * contact_c)
    f_contact = offset + contact_c * v_contact
    if env.bilateral:
        return v_contact, f_contact
    touching = (x + h * v_free > env.wall_m) & (f_contact > 0.0)
    return np.where(touching, v_contact, v_free), np.where(touching, f_contact, 0.0)


@dataclass(frozen=True, slots=True)
class HsiParams:
    """The operator-side carriage."""

    mass_kg: float = 2.5
    """Carriage with knob and force sensor (the paper's rig)."""
    damping_n_s_per_m: float = 0.0
    """Residual viscous friction after friction compensation."""


@dataclass(frozen=True, slots=True)
class TeleoperatorParams:
    """The teleoperator-side carriage and its velocity controller."""

    mass_kg: float = TO_MASS_KG
    velocity_gain_n_s_per_m: float = 400.0
    """Velocity-control gain ``K_v`` (the controller's damping)."""
    position_gain_n_per_m: float = 20_000.0
    """Integral gain ``K_p`` on the integrated command: a 14 Hz, ζ = 0.9 servo on 2.5 kg."""
    substeps: int = 5
    """Backward-Euler steps per network tick."""

    def __post_init__(self) -> None:
        if not 1 <= self.substeps <= 1000:
            raise ConfigError("to.substeps", self.substeps, "an integer from 1 to 1000")
        if not (math.isfinite(self.velocity_gain_n_s_per_m) and self.velocity_gain_n_s_per_m > 0):
            raise ConfigError("to.velocity_gain_n_s_per_m", self.velocity_gain_n_s_per_m, "> 0")
        if not (math.isfinite(self.position_gain_n_per_m) and self.position_gain_n_per_m >= 0):
            raise ConfigError("to.position_gain_n_per_m", self.position_gain_n_per_m, ">= 0")


@dataclass(slots=True)
class HsiArm:
    """HSI carriage held by the arm model; state per channel."""

    b_n_s_per_m: float
    ts_s: float
    intent: Intent
    arm: ArmParams = field(default_factory=ArmParams)
    hsi: HsiParams = field(default_factory=HsiParams)
    position_m: FloatArray = field(init=False)
    velocity_m_per_s: FloatArray = field(init=False)
    force_n: FloatArray = field(init=False)
    """Force displayed during the last tick, ``f_c``."""
    time_s: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        self.b_n_s_per_m = check_impedance(self.b_n_s_per_m)
        start, _ = self.intent.at(0.0)
        self.position_m = start.copy()
        self.velocity_m_per_s = np.zeros_like(start)
        self.force_n = np.zeros_like(start)

    def safe_step(self) -> FloatArray:
        """Advance one tick displaying zero force (the watchdog's safe state); sends a zero wave."""
        self._advance(np.zeros_like(self.position_m), coupled=False)
        return np.zeros_like(self.position_m)

    def step(self, h_l: FloatArray) -> FloatArray:
        """Advance one tick with the received wave ``h_l``; return the wave to send, ``g_l``."""
        return self._advance(h_l, coupled=True)

    def push(self, force_n: FloatArray) -> None:
        """Advance one tick with a given force displayed on the HSI, against the hand (a measured
        interface behind :class:`hapnet.devices.port.OperatorPort`: explicit, no implicit
        damper ``b``)::

            (m/Ts + B_a + B_hsi)·v' = (m/Ts)·v + K_a·(x_i − x) + B_a·v_i − f
        """
        force = np.asarray(force_n, dtype=np.float64)
        mass = self.hsi.mass_kg + self.arm.mass_kg
        x_i, v_i = self.intent.at(self.time_s)
        k_a, b_a = self.arm.stiffness_n_per_m, self.arm.damping_n_s_per_m
        rhs = (mass / self.ts_s) * self.velocity_m_per_s + k_a * (x_i - self.position_m)
        rhs = rhs + b_a * v_i - force
        velocity = rhs / (mass / self.ts_s + b_a + self.hsi.damping_n_s_per_m)
        self.force_n = force.copy()
        self.velocity_m_per_s = velocity
        self.position_m = self.position_m + self.ts_s * velocity
        self.time_s += self.ts_s

    def _advance(self, h_l: FloatArray, coupled: bool) -> FloatArray:
        b = self.b_n_s_per_m if coupled else 0.0
        root = math.sqrt(2.0 * self.b_n_s_per_m)
        mass = self.hsi.mass_kg + self.arm.mass_kg
        x_i, v_i = self.intent.at(self.time_s)
        k_a, b_a = self.arm.stiffness_n_per_m, self.arm.damping_n_s_per_m
        rhs = (mass / self.ts_s) * self.velocity_m_per_s + k_a * (x_i - self.position_m)
        rhs = rhs + b_a * v_i + (root * h_l if coupled else 0.0)
        velocity = rhs / (mass / self.ts_s + b + b_a + self.hsi.damping_n_s_per_m)
        self.force_n = b * velocity - root * h_l if coupled else np.zeros_like(velocity)
        self.velocity_m_per_s = velocity
        self.position_m = self.position_m + self.ts_s * velocity
        self.time_s += self.ts_s
        g_l: FloatArray = root * velocity - h_l
        return g_l


@dataclass(slots=True)
class Teleoperator:
    """Velocity-controlled TO carriage touching an environment; state per channel."""

    b_n_s_per_m: float
    ts_s: float
    env: Environment
    channels: tuple[int, ...]
    params: TeleoperatorParams = field(default_factory=TeleoperatorParams)
    position_m: FloatArray = field(init=False)
    velocity_m_per_s: FloatArray = field(init=False)
    force_n: FloatArray = field(init=False)
    """Measured contact force during the last tick, ``f_t`` (mean over sub-steps)."""
    command_m_per_s: FloatArray = field(init=False)
    """Velocity command during the last tick, ``v_c``."""
    command_position_m: FloatArray = field(init=False)
    """The integrated command ``x_c`` the controller tracks."""

    def __post_init__(self) -> None:
        self.b_n_s_per_m = check_impedance(self.b_n_s_per_m)
        self.command_position_m = np.zeros(self.channels)
        self.position_m = np.zeros(self.channels)
        self.velocity_m_per_s = np.zeros(self.channels)
        self.force_n = np.zeros(self.channels)
        self.command_m_per_s = np.zeros(self.channels)

    @property
    def port_passive(self) -> bool:
        """Whether the TO port is passive with this environment (see the module docstring)."""
        return port_passivity_margin(self.params, self.env) >= 0.0

    def safe_step(self) -> FloatArray:
        """Advance one tick with a zero velocity command (the watchdog's safe state): the servo
        holds its command position; sends a zero wave."""
        self._advance(np.zeros(self.channels), coupled=False)
        self.command_m_per_s = np.zeros(self.channels)
        return np.zeros(self.channels)

    def step(self, g_r: FloatArray) -> FloatArray:
        """Advance one tick with the received wave ``g_r``; return the wave to send, ``h_r``."""
        self._advance(g_r, coupled=True)
        b = self.b_n_s_per_m
        self.command_m_per_s = (math.sqrt(2.0 * b) * g_r - self.force_n) / b
        h_r: FloatArray = g_r - math.sqrt(2.0 / b) * self.force_n
        return h_r

    def follow(self, command_m_per_s: FloatArray) -> None:
        """Advance one tick tracking a given velocity command (a measured robot behind
        :class:`hapnet.devices.port.TeleoperatorPort`): the command does not depend on this
        tick's force, so there is no implicit gain; ``x_c`` integrates the command."""
        command = np.asarray(command_m_per_s, dtype=np.float64)
        self._integrate(command, 1.0, command)
        self.command_m_per_s = command.copy()

    def _advance(self, g_r: FloatArray, coupled: bool) -> None:
        b = self.b_n_s_per_m
        p = self.params
        h = self.ts_s / p.substeps
        k_eff = p.velocity_gain_n_s_per_m + p.position_gain_n_per_m * h
        # Decoupled (safe state), v_c = 0 does not depend on the contact force: no G factor.
        gain = 1.0 + k_eff / b if coupled else 1.0
        self._integrate(math.sqrt(2.0 * b) * g_r / b, gain, None if coupled else False)

    def _integrate(self, a: FloatArray, gain: float, track: FloatArray | bool | None) -> None:
        """The sub-steps, with the velocity reference ``a``: ``track`` None integrates
        ``x_c`` by ``a − f/b`` (coupled to the wave), False holds it (safe state), an array
        integrates it by that command (:meth:`follow`)."""
        b = self.b_n_s_per_m
        p = self.params
        h = self.ts_s / p.substeps
        k_eff = p.velocity_gain_n_s_per_m + p.position_gain_n_per_m * h
        free_den = p.mass_kg / h + k_eff
        x, v, x_c = self.position_m, self.velocity_m_per_s, self.command_position_m
        total = np.zeros(self.channels)
        k_v_a, h_a = p.velocity_gain_n_s_per_m * a, h * a  # the same each sub-step: made once
        for _ in range(p.substeps):
            known = (p.mass_kg / h) * v + k_v_a
            known = known + p.position_gain_n_per_m * (x_c - x + h_a)
            v, force = contact_step(self.env, known, free_den, x, v, h, gain)
            total = total + force
            x = x + h * v
            if track is None:
                x_c = x_c + h * (a - force / b)
            elif track is not False:
                x_c = x_c + h * track
        self.position_m, self.velocity_m_per_s, self.command_position_m = x, v, x_c
        self.force_n = total / p.substeps
