"""Measured devices behind a wave port: the scattering, the limits and the safe state (pure).

A real device is *measured*, then *actuated* (docs/devices.md): unlike the simulated HSI, whose
velocity is solved implicitly with the wave received in the same tick (DESIGN.md §5, trap 1), a
haptic interface gives the position and velocity it had at the start of the tick, and the force
computed from them is applied for the tick that follows. The adapter does the scattering from
those measured values, explicitly (eq. 6):

* operator side: ``f_c = b·v_o − √(2b)·h_l`` to ``actuate``, ``g_l = √(2b)·v_o − h_l`` sent;
* teleoperator side: ``v_c = (√(2b)·g_r − f_t)/b`` to ``actuate``, ``h_r = g_r − √(2/b)·f_t``
  sent, with ``f_t`` the measured contact force.

Both identities hold at the port with the measured values, ``v_o·f_c = ½(g_l² − h_l²)``, so the
channel sees exactly the energy the adapter claims; what the one-tick delay costs is in the
device's own loop (docs/devices.md, measured).

**Safety.** ``measure()`` raising, a value that is not finite or of the wrong shape, a position or
velocity or force beyond its limit, or a ``measure()`` that took longer than ``late_ns`` faults
the port: it actuates zero (zero force; zero velocity: the robot holds) and sends a zero wave,
counts the fault by kind and reports it (:meth:`take_faults`, logged as ``DeviceFaulted``). It
stays safe until measurements have been good for ``recover_ticks`` in a row. The force (operator)
or velocity (teleoperator) command is clipped to its limit before ``actuate``, always, and every
clip is counted. The clock is passed in (``clock_ns``), so all of this is testable without one.

**Sign.** The device protocol's forces are the device's on the hand and the environment's on the
robot, along +axis (docs/devices.md §Convention); the port works in eq. 6's ``f_c`` and ``f_t``,
their negatives (:func:`device_force`). Its sign checks (:mod:`hapnet.devices.sign`) fault a
device that has either the other way round (``sign``), for the rest of the run.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.core.wave import (
    check_impedance,
    operator_force,
    operator_wave_out,
    teleop_velocity,
    teleop_wave_out,
)
from hapnet.devices.sign import ContactWork, HandleResponse
from hapnet.errors import ConfigError

Floats = list[float]
"""One value per DoF: the port's tick runs on floats, its waves and its state (numpy only at the
device protocol's edge, ``measure`` and ``actuate``), as the endpoint's does
(:mod:`hapnet.core.tick`; :mod:`hapnet.devices.waves`)."""


def device_force(force_n: FloatArray) -> FloatArray:
    """Between the channel's sign of force and the device protocol's, either way: the negative
    (``+ 0.0`` turns ``−0`` into ``0``; every other value is negated exactly)."""
    flipped: FloatArray = -force_n + 0.0
    return flipped


def _negated(values: Floats) -> Floats:
    """:func:`device_force` on a tick's floats."""
    return [-v + 0.0 for v in values]


def _sign(value: float) -> float:
    """``np.sign`` of one float (0 for 0)."""
    return (value > 0.0) - (value < 0.0)


def _scaled(command: Floats, clipped: Floats, force: Floats) -> Floats:
    """A clipped velocity's force in the wave: ``f·v_clip/v_c`` where the command was clipped
    (the robot absorbs ``f·v_clip``; the wave must not claim it returned more), else ``f``."""
    return [f * (v / c) if c != v else f for c, v, f in zip(command, clipped, force, strict=True)]


FAULT_KINDS = (
    "exception",
    "not_finite",
    "shape",
    "out_of_range",
    "late",
    "actuate_failed",
    "sign",
)
"""Why a port went to its safe state."""


@dataclass(frozen=True, slots=True)
class PortLimits:
    """What the adapter enforces (defaults: the paper's rig, docs/devices.md)."""

    max_force_n: float = 40.0
    """Operator side: the largest force sent to ``actuate`` (clipped, counted). Set it to the
    device's rating: 40 N is well inside the paper's rig (312 N peak) and above desktop devices
    (Force Dimension omega.3: 12 N continuous), which need ``--max-force-n`` lower."""
    max_velocity_m_per_s: float = 2.0
    """Teleoperator side: the largest velocity command (clipped, counted); operator side: a
    measured velocity beyond it faults. A hand's fast reach peaks at about 1-2 m/s."""
    max_contact_force_n: float = 312.0
    """Teleoperator side: a measured contact force beyond it faults (the rig's peak force)."""
    workspace_m: float = 0.31
    """A measured position beyond ``±workspace_m`` faults (the paper's rig: 310 mm)."""
    late_ns: int = 1_000_000
    """A ``measure()`` that takes longer than this (a whole 1 kHz tick: its values are a tick
    stale) faults. Preemption counts too: on a busy machine without real-time scheduling a
    stall of the thread can fault it (docs/devices.md)."""
    recover_ticks: int = 100
    """Good measurements in a row before a faulted port couples again (100 ms at 1 kHz)."""

    def __post_init__(self) -> None:
        for name in ("max_force_n", "max_velocity_m_per_s", "max_contact_force_n", "workspace_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(name, value, "a finite value > 0")
        if not 1 <= self.late_ns <= 1_000_000_000:
            raise ConfigError("late_ns", self.late_ns, "1 ns to 1 s")
        if not 0 <= self.recover_ticks <= 1_000_000:
            raise ConfigError("recover_ticks", self.recover_ticks, "0 to 1000000 ticks")


@dataclass(frozen=True, slots=True)
class DeviceFault:
    """One fault: the port went (or stayed) safe."""

    kind: str
    detail: str


class _Port:
    """What both sides share: measuring safely, the fault latch, the counters."""

    def __init__(
        self,
        device: Any,
        b_n_s_per_m: float,
        dof: int,
        limits: PortLimits,
        clock_ns: Callable[[], int],
        *,
        ts_s: float,
        check_sign: bool = True,
    ) -> None:
        self.device = device
        self.b = check_impedance(b_n_s_per_m)
        self.dof = dof
        self.limits = limits
        self.clock_ns = clock_ns
        self.handle = HandleResponse(dof, ts_s)
        """The operator's sign check (Newton at the handle, :mod:`hapnet.devices.sign`)."""
        self.contact = ContactWork(dof, ts_s)
        """The teleoperator's sign check (a passive environment)."""
        self.checks_sign = check_sign
        """Whether the sign checks run (off only for batches of simulated plants, whose sign
        is the protocol's by construction: ``tests/devices/test_sign.py``)."""
        self.sign_fault: str | None = None
        """Why this side's device keeps the other sign of force, once a check found it: the side
        stays safe for the rest of the run (a module's convention does not mend itself)."""
        self._observed = False
        self.position_m: Floats | FloatArray = [0.0] * dof
        self.velocity_m_per_s: Floats | FloatArray = [0.0] * dof
        self.force_n: Floats | FloatArray = [0.0] * dof
        self.faults: Counter[str] = Counter()
        """Faults by kind (:data:`FAULT_KINDS`)."""
        self.clipped_ticks = 0
        """Ticks whose command was clipped to its limit."""
        self.faulted = False
        self._good = 0
        self._last_kind = ""
        self._reported: list[DeviceFault] = []

    def take_faults(self) -> list[DeviceFault]:
        """Faults since the last call (for the log's events)."""
        out, self._reported = self._reported, []
        return out

    def _fault(self, kind: str, detail: str) -> None:
        """Count every fault; report (log) one when the port goes safe or the kind changes, so
        a device that stays broken is one event, not a thousand a second."""
        self.faults[kind] += 1
        if not self.faulted or kind != self._last_kind:
            self._reported.append(DeviceFault(kind, detail))
        self._last_kind = kind
        self.faulted = True
        self._good = 0

    def _reversed(self, dof: int, what: str) -> None:
        """A sign check found the device's force reversed on ``dof``: fault, for good."""
        self.sign_fault = (
            f"DoF {dof}: {what} (docs/devices.md §Convention: actuate(force_n) is the force the "
            "device puts on the hand, measure()'s force the environment's on the robot, both "
            "along +axis)"
        )
        self._fault("sign", self.sign_fault)

    def _vector(self, value: Any, what: str) -> Floats | None:
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:  # not numbers at all
            self._fault("shape", f"{what} is not numbers: {exc}")
            return None
        if array.shape != (self.dof,):
            self._fault("shape", f"{what} has shape {array.shape}, not ({self.dof},)")
            return None
        values: Floats = array.tolist()
        if not all(map(math.isfinite, values)):
            self._fault("not_finite", f"{what} = {values}")
            return None
        return values

    def _measure(self) -> tuple[Floats, Floats] | None:
        """Call ``measure()``; None (and a fault) unless it gave two good vectors in time."""
        start = self.clock_ns()
        try:
            first, second = self.device.measure()
        except Exception as exc:  # a device's bug or I/O error must never end the loop
            self._fault("exception", f"measure(): {type(exc).__name__}: {exc}")
            return None
        took = self.clock_ns() - start
        if took > self.limits.late_ns:
            self._fault("late", f"measure() took {took / 1e3:.0f} µs")
            return None
        a = self._vector(first, "measure()[0]")
        b = None if a is None else self._vector(second, "measure()[1]")
        if a is None or b is None:  # one fault per tick, the first found
            return None
        if any(abs(x) > self.limits.workspace_m for x in a):
            self._fault("out_of_range", f"position {a} m beyond ±{self.limits.workspace_m}")
            return None
        return a, b

    def _measure_hand(self) -> tuple[Floats, Floats] | None:
        """A haptic interface's ``(position, velocity)``, or None (and a fault) if it is not
        good or the hand moves faster than the velocity limit."""
        measured = self._measure()
        limit = self.limits.max_velocity_m_per_s
        if measured is not None and any(abs(v) > limit for v in measured[1]):
            self._fault("out_of_range", f"velocity {measured[1]} m/s beyond ±{limit:g}")
            return None
        if measured is not None and self.sign_fault is None and self.checks_sign:
            self._observed = True
            reversed_dof = self.handle.observe(measured[1])
            if reversed_dof is not None:
                self._reversed(
                    reversed_dof, "the handle accelerated against the force the device was given"
                )
        return measured

    def _measure_robot(self) -> tuple[Floats, Floats] | None:
        """A robot's ``(position, f_t)``, or None (and a fault) if it is not good or the force
        is beyond the contact force limit. The device gives the force the environment puts on
        the robot; ``f_t``, the channel's sign, is the force the robot puts on the environment,
        its negative."""
        measured = self._measure()
        limit = self.limits.max_contact_force_n
        if measured is not None and any(abs(f) > limit for f in measured[1]):
            self._fault("out_of_range", f"force {measured[1]} N beyond ±{limit:g}")
            return None
        if measured is None:
            return None
        position, force = measured[0], _negated(measured[1])
        if self.sign_fault is None and self.checks_sign:
            reversed_dof = self.contact.observe(position, force)
            if reversed_dof is not None:
                self._reversed(
                    reversed_dof,
                    "the robot did negative work on what it touched (an active environment)",
                )
        return position, force

    def _actuate(self, command: FloatArray | Floats) -> None:
        """``actuate`` with the command as an array (the device protocol's type)."""
        try:
            self.device.actuate(np.array(command, dtype=np.float64))
        except Exception as exc:
            self._fault("actuate_failed", f"actuate(): {type(exc).__name__}: {exc}")

    def _coupled(self, measured: object | None) -> bool:
        """Whether this tick couples: measured well, and not within a fault's recovery."""
        if measured is None or self.sign_fault is not None:
            return False
        if self.faulted:
            self._good += 1
            if self._good < self.limits.recover_ticks:
                return False
            self.faulted = False
        return True

    def _clip(self, command: Floats, limit: float) -> Floats:
        clipped = [min(max(c, -limit), limit) for c in command]
        if clipped != command:
            self.clipped_ticks += 1
        return clipped

    def close(self) -> None:
        """Actuate the safe command, then close the device if it can be (the daemon's exit)."""
        command = self._safe_command()
        if command is not None:
            self._actuate(command)
        close = getattr(self.device, "close", None)
        if callable(close):
            close()

    def _safe_command(self) -> FloatArray | Floats | None:
        """What ``actuate`` gets to do nothing: zero force, zero velocity (None: nothing is
        safe to send)."""
        return np.zeros(self.dof)

    def summary(self) -> dict[str, int]:
        """Faults by kind and clipped ticks, for the exit summary."""
        return {**{kind: self.faults[kind] for kind in FAULT_KINDS}, "clipped": self.clipped_ticks}


class HandPort(_Port):
    """What the operator's ports share (:class:`OperatorPort`, mm's): displaying a force."""

    def _display(self, force_c: Floats) -> None:
        """Display ``f_c``, the force the hand puts on the port (the channel's sign), as the
        device protocol's force: the device on the hand along +axis, ``−f_c``."""
        on_hand = _negated(force_c)
        self._actuate(on_hand)
        if self._observed:
            self.handle.applied(on_hand)
        elif self.checks_sign:  # a tick whose velocity was not observed: the check starts again
            self.handle = HandleResponse(self.dof, self.handle.ts_s)
        self._observed = False


class OperatorPort(HandPort):
    """A haptic interface (``measure() -> (position_m, velocity_m_per_s)``,
    ``actuate(force_n)``) as the operator's wave port, in floats."""

    wave_floats = True

    def step(self, h_l: Sequence[float]) -> Floats:
        """One tick with the received wave ``h_l``: measure, display ``f_c``, send ``g_l``."""
        measured = self._measure_hand()
        if not self._coupled(measured):
            return self._hold()
        assert measured is not None
        position, v = measured
        self.position_m, self.velocity_m_per_s = position, v
        h, b = h_l, self.b
        wanted = [operator_force(vi, hi, b) for vi, hi in zip(v, h, strict=True)]
        force = self._clip(wanted, self.limits.max_force_n)
        self.force_n = force
        self._display(force)
        g_l = [operator_wave_out(vi, hi, b) for vi, hi in zip(v, h, strict=True)]
        if force != wanted:
            # The channel must not be credited with more than the hand put in, v·f_clip: with
            # g_l unchanged it would get v·f_c. Shrink |g_l| to ½(g_l² − h_l²) = min(v·f_c,
            # v·f_clip); feasible, since v·f_clip ≥ −h_l²/2 (docs/devices.md).
            g_l = [
                _sign(g) * math.sqrt(max(0.0, hi * hi + 2.0 * min(vi * fw, vi * fc)))
                for g, hi, vi, fw, fc in zip(g_l, h, v, wanted, force, strict=True)
            ]
        return g_l

    def safe_step(self) -> Floats:
        """The watchdog's safe state: measure (for the log), display no force, send nothing."""
        measured = self._measure()
        if measured is not None:
            self.position_m, self.velocity_m_per_s = measured
        return self._hold()

    def _hold(self) -> Floats:
        self.force_n = [0.0] * self.dof
        self._display([0.0] * self.dof)
        return [0.0] * self.dof


class RobotPort(_Port):
    """What the teleoperator's ports share (:class:`TeleoperatorPort`, mm's)."""

    @property
    def command_m_per_s(self) -> Floats | FloatArray:
        """The velocity command of the last tick (what ``actuate`` got)."""
        return self.velocity_m_per_s


class TeleoperatorPort(RobotPort):
    """A velocity-controlled robot (``measure() -> (position_m, force_n)``,
    ``actuate(velocity_m_per_s)``) as the teleoperator's wave port, in floats."""

    wave_floats = True

    def step(self, g_r: Sequence[float]) -> Floats:
        """One tick with the received wave ``g_r``: measure, command ``v_c``, send ``h_r``."""
        measured = self._measure_robot()
        if not self._coupled(measured):
            return self._hold()
        assert measured is not None
        position, force = measured
        self.position_m, self.force_n = position, force
        g, b = g_r, self.b
        command = [teleop_velocity(gi, fi, b) for gi, fi in zip(g, force, strict=True)]
        velocity = self._clip(command, self.limits.max_velocity_m_per_s)
        self.velocity_m_per_s = velocity
        self._actuate(velocity)
        # A clipped command: the robot absorbs f·v_clip, and the wave must not claim it returned
        # more. Scaling the force in h_r by r = v_clip/v_c ∈ (0, 1] gives the port
        # ½(g_r² − h_r²) = f·v_clip + r(1 − r)·f²/b ≥ f·v_clip (docs/devices.md); r = 1 unclipped.
        scaled = _scaled(command, velocity, force)
        return [teleop_wave_out(gi, fi, b) for gi, fi in zip(g, scaled, strict=True)]

    def safe_step(self) -> Floats:
        """The watchdog's safe state: measure (for the log), command zero velocity (hold)."""
        measured = self._measure()
        if measured is not None:
            self.position_m, self.force_n = measured[0], _negated(measured[1])
        return self._hold()

    def _hold(self) -> Floats:
        self.velocity_m_per_s = [0.0] * self.dof
        self._actuate(self.velocity_m_per_s)
        return [0.0] * self.dof


class ImpedancePort(TeleoperatorPort):
    """A robot that holds contact with its own impedance loop, as the teleoperator's wave port.

    Its device declares ``impedance = (stiffness_n_per_m, damping_n_s_per_m)`` and takes, in
    ``actuate``, a position set-point ``x_d`` that its own loop (faster than the tick) tracks
    with ``F = K_d·(x_d − x) + B_d·(ẋ_d − ẋ)``, the set-point moving at ``v_c`` over the tick.
    The port terminates the wave on that virtual coupling, solved implicitly with the command
    (as the simulated HSI is, DESIGN.md §5 trap 1): with ``x`` measured and ``v`` its change
    over the last tick, the coupling's force at the end of this tick,
    ``f = K_d·(x_d + Ts·v_c − x) + B_d·(v_c − v)``, and ``v_c = (√(2b)·g_r − f)/b`` give

        ``v_c = (√(2b)·g_r − K_d·(x_d − x) + B_d·v) / (b + K_d·Ts + B_d)``

    and ``h_r = g_r − √(2/b)·f``, so ``v_c·f = ½(g_r² − h_r²)`` exactly, as in velocity mode.
    The loop closed through the network no longer uses a force measured a tick earlier against a
    stiff contact (loop gain ``K_e·Ts/b``): its gain is the coupling's, and the contact is the
    robot's own loop's to hold (DESIGN.md §5; docs/devices.md §Stiff contact). The measured
    contact force is still read, limited, logged and sign-checked.
    """

    def __init__(
        self,
        device: Any,
        b_n_s_per_m: float,
        dof: int,
        limits: PortLimits,
        clock_ns: Callable[[], int],
        *,
        ts_s: float,
        check_sign: bool = True,
    ) -> None:
        super().__init__(
            device, b_n_s_per_m, dof, limits, clock_ns, ts_s=ts_s, check_sign=check_sign
        )
        self.stiffness_n_per_m, self.damping_n_s_per_m = declared_impedance(device)
        self.ts_s = ts_s
        self._setpoint: Floats | None = None
        self.coupling_force_n: Floats = [0.0] * dof
        """The coupling's force of the last tick, the channel's ``f_t`` (the robot's on the
        set-point: what the operator feels)."""
        self._previous: Floats | None = None

    @property
    def setpoint_m(self) -> FloatArray | None:
        """The position set-point last sent (None before the first measurement)."""
        return None if self._setpoint is None else np.array(self._setpoint)

    @setpoint_m.setter
    def setpoint_m(self, value: FloatArray | None) -> None:
        self._setpoint = None if value is None else np.asarray(value, dtype=np.float64).tolist()

    def step(self, g_r: Sequence[float]) -> Floats:
        """One tick with the received wave ``g_r``: measure, move the set-point at ``v_c``,
        send ``h_r`` from the coupling's force."""
        measured = self._measure_robot()
        if not self._coupled(measured):
            return self._hold()
        assert measured is not None
        x, force = measured
        self.position_m, self.force_n = x, force
        v = self._velocity(x)
        setpoint = x if self._setpoint is None else self._setpoint
        k, c, b, ts = self.stiffness_n_per_m, self.damping_n_s_per_m, self.b, self.ts_s
        root = math.sqrt(2.0 * b)
        g = g_r
        command = [
            (root * gi - k * (si - xi) + c * vi) / (b + k * ts + c)
            for gi, si, xi, vi in zip(g, setpoint, x, v, strict=True)
        ]
        # = k·(x_d + Ts·v_c − x) + c·(v_c − v)
        coupling = [root * gi - b * ci for gi, ci in zip(g, command, strict=True)]
        velocity = self._clip(command, self.limits.max_velocity_m_per_s)
        self.velocity_m_per_s = velocity
        self.coupling_force_n = coupling
        self._setpoint = [si + ts * vi for si, vi in zip(setpoint, velocity, strict=True)]
        self._actuate(self._setpoint)
        # A clipped set-point's speed: the same scaling of the force as in velocity mode.
        scaled = _scaled(command, velocity, coupling)
        return [teleop_wave_out(gi, fi, b) for gi, fi in zip(g, scaled, strict=True)]

    def safe_step(self) -> Floats:
        """The watchdog's safe state: measure (for the log), hold the set-point."""
        measured = self._measure()
        if measured is not None:
            x = measured[0]
            self.position_m, self.force_n = x, _negated(measured[1])
            self._previous = x  # the next coupled tick's velocity: from here
            if self._setpoint is None:
                self._setpoint = list(x)
        return self._hold()

    def _velocity(self, x: Floats) -> Floats:
        previous = x if self._previous is None else self._previous
        self._previous = x
        return [(xi - pi) / self.ts_s for xi, pi in zip(x, previous, strict=True)]

    def _hold(self) -> Floats:
        """Safe: the set-point stays where it is (the robot's loop holds there)."""
        self.velocity_m_per_s = [0.0] * self.dof
        self.coupling_force_n = [0.0] * self.dof
        command = self._safe_command()
        if command is not None:
            self._actuate(command)
        return [0.0] * self.dof

    def _safe_command(self) -> FloatArray | Floats | None:
        """The set-point where it is, or, before any, where the robot is measured to be; None
        if it cannot be measured (no set-point is safe then: zero is a place, not a stop)."""
        if self._setpoint is None:
            measured = self._measure()
            if measured is None:
                return None
            self.position_m = measured[0]
            self._setpoint = list(measured[0])
        return self._setpoint


def declared_impedance(device: Any) -> tuple[float, float]:
    """A device's ``impedance = (stiffness_n_per_m, damping_n_s_per_m)``, checked."""
    try:
        stiffness, damping = (float(v) for v in device.impedance)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            "device", getattr(device, "impedance", None), "impedance = (stiffness, damping)"
        ) from exc
    if not (math.isfinite(stiffness) and math.isfinite(damping)) or stiffness < 0 or damping < 0:
        raise ConfigError(
            "device", (stiffness, damping), "impedance with stiffness >= 0 N/m, damping >= 0 N·s/m"
        )
    if stiffness + damping <= 0:
        raise ConfigError("device", (stiffness, damping), "an impedance that is not zero")
    return stiffness, damping


def teleoperator_port(
    device: Any,
    b_n_s_per_m: float,
    dof: int,
    limits: PortLimits,
    clock_ns: Callable[[], int],
    *,
    ts_s: float,
    check_sign: bool = True,
) -> TeleoperatorPort:
    """The teleoperator's port for ``device``: :class:`ImpedancePort` if it declares an
    ``impedance``, else the velocity-commanded :class:`TeleoperatorPort`."""
    kind = ImpedancePort if getattr(device, "impedance", None) is not None else TeleoperatorPort
    return kind(device, b_n_s_per_m, dof, limits, clock_ns, ts_s=ts_s, check_sign=check_sign)
