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
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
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


def device_force(force_n: FloatArray) -> FloatArray:
    """Between the channel's sign of force and the device protocol's, either way: the negative
    (``+ 0.0`` turns ``−0`` into ``0``; every other value is negated exactly)."""
    flipped: FloatArray = -force_n + 0.0
    return flipped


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
        self.position_m = np.zeros(dof)
        self.velocity_m_per_s = np.zeros(dof)
        self.force_n = np.zeros(dof)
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

    def _vector(self, value: Any, what: str) -> FloatArray | None:
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:  # not numbers at all
            self._fault("shape", f"{what} is not numbers: {exc}")
            return None
        if array.shape != (self.dof,):
            self._fault("shape", f"{what} has shape {array.shape}, not ({self.dof},)")
            return None
        if not np.all(np.isfinite(array)):
            self._fault("not_finite", f"{what} = {array.tolist()}")
            return None
        return array

    def _measure(self) -> tuple[FloatArray, FloatArray] | None:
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
        if np.any(np.abs(a) > self.limits.workspace_m):
            self._fault(
                "out_of_range", f"position {a.tolist()} m beyond ±{self.limits.workspace_m}"
            )
            return None
        return a, b

    def _measure_hand(self) -> tuple[FloatArray, FloatArray] | None:
        """A haptic interface's ``(position, velocity)``, or None (and a fault) if it is not
        good or the hand moves faster than the velocity limit."""
        measured = self._measure()
        limit = self.limits.max_velocity_m_per_s
        if measured is not None and np.any(np.abs(measured[1]) > limit):
            self._fault("out_of_range", f"velocity {measured[1].tolist()} m/s beyond ±{limit:g}")
            return None
        if measured is not None and self.sign_fault is None and self.checks_sign:
            self._observed = True
            reversed_dof = self.handle.observe(measured[1].tolist())
            if reversed_dof is not None:
                self._reversed(
                    reversed_dof, "the handle accelerated against the force the device was given"
                )
        return measured

    def _measure_robot(self) -> tuple[FloatArray, FloatArray] | None:
        """A robot's ``(position, f_t)``, or None (and a fault) if it is not good or the force
        is beyond the contact force limit. The device gives the force the environment puts on
        the robot; ``f_t``, the channel's sign, is the force the robot puts on the environment,
        its negative."""
        measured = self._measure()
        limit = self.limits.max_contact_force_n
        if measured is not None and np.any(np.abs(measured[1]) > limit):
            self._fault("out_of_range", f"force {measured[1].tolist()} N beyond ±{limit:g}")
            return None
        if measured is None:
            return None
        position, force = measured[0], device_force(measured[1])
        if self.sign_fault is None and self.checks_sign:
            reversed_dof = self.contact.observe(position.tolist(), force.tolist())
            if reversed_dof is not None:
                self._reversed(
                    reversed_dof,
                    "the robot did negative work on what it touched (an active environment)",
                )
        return position, force

    def _actuate(self, command: FloatArray) -> None:
        try:
            self.device.actuate(command)
        except Exception as exc:
            self._fault("actuate_failed", f"actuate(): {type(exc).__name__}: {exc}")

    def _coupled(self, measured: tuple[FloatArray, FloatArray] | None) -> bool:
        """Whether this tick couples: measured well, and not within a fault's recovery."""
        if measured is None or self.sign_fault is not None:
            return False
        if self.faulted:
            self._good += 1
            if self._good < self.limits.recover_ticks:
                return False
            self.faulted = False
        return True

    def _clip(self, command: FloatArray, limit: float) -> FloatArray:
        clipped: FloatArray = np.clip(command, -limit, limit)
        if np.any(clipped != command):
            self.clipped_ticks += 1
        return clipped

    def close(self) -> None:
        """Actuate zero, then close the device if it can be (the daemon's exit)."""
        self._actuate(np.zeros(self.dof))
        close = getattr(self.device, "close", None)
        if callable(close):
            close()

    def summary(self) -> dict[str, int]:
        """Faults by kind and clipped ticks, for the exit summary."""
        return {**{kind: self.faults[kind] for kind in FAULT_KINDS}, "clipped": self.clipped_ticks}


class OperatorPort(_Port):
    """A haptic interface (``measure() -> (position_m, velocity_m_per_s)``,
    ``actuate(force_n)``) as the operator's wave port."""

    def step(self, h_l: FloatArray) -> FloatArray:
        """One tick with the received wave ``h_l``: measure, display ``f_c``, send ``g_l``."""
        measured = self._measure_hand()
        if not self._coupled(measured):
            return self._hold()
        assert measured is not None
        self.position_m, v = measured
        self.velocity_m_per_s = v
        wanted = operator_force(v, h_l, self.b)
        force = self._clip(wanted, self.limits.max_force_n)
        self.force_n = force
        self._display(force)
        g_l = operator_wave_out(v, h_l, self.b)
        if np.any(force != wanted):
            # The channel must not be credited with more than the hand put in, v·f_clip: with
            # g_l unchanged it would get v·f_c. Shrink |g_l| to ½(g_l² − h_l²) = min(v·f_c,
            # v·f_clip); feasible, since v·f_clip ≥ −h_l²/2 (docs/devices.md).
            target = np.minimum(v * wanted, v * force)
            g_l = np.sign(g_l) * np.sqrt(np.maximum(0.0, h_l * h_l + 2.0 * target))
        return g_l

    def safe_step(self) -> FloatArray:
        """The watchdog's safe state: measure (for the log), display no force, send nothing."""
        measured = self._measure()
        if measured is not None:
            self.position_m, self.velocity_m_per_s = measured
        return self._hold()

    def _display(self, force_c: FloatArray) -> None:
        """Display ``f_c``, the force the hand puts on the port (the channel's sign), as the
        device protocol's force: the device on the hand along +axis, ``−f_c``."""
        on_hand = device_force(force_c)
        self._actuate(on_hand)
        if self._observed:
            self.handle.applied(on_hand.tolist())
        elif self.checks_sign:  # a tick whose velocity was not observed: the check starts again
            self.handle = HandleResponse(self.dof, self.handle.ts_s)
        self._observed = False

    def _hold(self) -> FloatArray:
        self.force_n = np.zeros(self.dof)
        self._display(self.force_n)
        return np.zeros(self.dof)


class TeleoperatorPort(_Port):
    """A velocity-controlled robot (``measure() -> (position_m, force_n)``,
    ``actuate(velocity_m_per_s)``) as the teleoperator's wave port."""

    @property
    def command_m_per_s(self) -> FloatArray:
        """The velocity command of the last tick (what ``actuate`` got)."""
        return self.velocity_m_per_s

    def step(self, g_r: FloatArray) -> FloatArray:
        """One tick with the received wave ``g_r``: measure, command ``v_c``, send ``h_r``."""
        measured = self._measure_robot()
        if not self._coupled(measured):
            return self._hold()
        assert measured is not None
        self.position_m, force = measured
        self.force_n = force
        command = teleop_velocity(g_r, force, self.b)
        velocity = self._clip(command, self.limits.max_velocity_m_per_s)
        self.velocity_m_per_s = velocity
        self._actuate(velocity)
        # A clipped command: the robot absorbs f·v_clip, and the wave must not claim it returned
        # more. Scaling the force in h_r by r = v_clip/v_c ∈ (0, 1] gives the port
        # ½(g_r² − h_r²) = f·v_clip + r(1 − r)·f²/b ≥ f·v_clip (docs/devices.md); r = 1 unclipped.
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(command != velocity, velocity / command, 1.0)
        return teleop_wave_out(g_r, force * ratio, self.b)

    def safe_step(self) -> FloatArray:
        """The watchdog's safe state: measure (for the log), command zero velocity (hold)."""
        measured = self._measure()
        if measured is not None:
            self.position_m, self.force_n = measured[0], device_force(measured[1])
        return self._hold()

    def _hold(self) -> FloatArray:
        self.velocity_m_per_s = np.zeros(self.dof)
        self._actuate(self.velocity_m_per_s)
        return np.zeros(self.dof)
