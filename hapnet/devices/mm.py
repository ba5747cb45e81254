"""The two sides of the model-mediated link over the device protocol (DESIGN.md §10; pure).

The operator renders the model it last received, locally, at every tick; the teleoperator
follows the operator's position and estimates the environment it touches. Both are the device
protocol's adapters (:mod:`hapnet.devices.port`: measured, then actuated; the same limits,
faults and safe state), so a real haptic interface and a real robot plug in as they do for the
wave codecs, and the simulated plants run behind :mod:`hapnet.devices.sim`'s adapters.

Both ports tick in floats, a flat list per sample (:mod:`hapnet.core.mm.tick`: ``width`` rows
of ``dof`` values); :class:`MmOperatorArrayPort` and :class:`MmTeleoperatorArrayPort` are the
same ports on arrays ``(width, channels)``, for the simulator's batch of independent runs
(``perceive``), and equal to the bit (``tests/mm/test_tick.py``).

* :class:`MmOperatorPort` ``step(model) -> (x, v)``: measure, render ``model`` (the rules
  of :class:`~hapnet.core.mm.render.ModelRenderer`, tank and all), actuate that force, send the
  position and velocity. Safe: no force, and it sends the position it had when it went safe with
  zero velocity, so the robot holds there.
* :class:`MmTeleoperatorPort` ``step(command) -> model``: measure, estimate (the RLS of
  :class:`~hapnet.core.mm.estimator.ContactEstimator`), and track the commanded position through
  a first-order set-point filter (:data:`SETPOINT_TAU_S`) whose rate is the velocity command the
  robot's servo follows: with the simulated robot's PI velocity servo that is a PD position servo
  (``K_p``, ``K_v``) to the filtered set-point. Safe: the robot holds; the estimate goes on.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.core.mm.estimator import ContactEstimator
from hapnet.core.mm.render import ModelRenderer, RenderLimits
from hapnet.core.mm.tick import TickEstimator, TickRenderer
from hapnet.devices.port import Floats, HandPort, PortLimits, RobotPort

SETPOINT_TAU_S = 0.01
"""Time constant of the teleoperator's set-point filter. A command frame corrects the
extrapolation by a step (up to about a millimetre at 40:1 on a 1 Hz press); filtered over 10 ms
the correction is a 0.1 m/s velocity command, not a one-tick spike the servo would turn into a
force impulse on the environment. It adds 10 ms of lag to the robot, which the operator does not
feel: the operator feels the model."""


class _MmHand(HandPort):
    """What both forms of the operator's port share: the rendering's limits and state."""

    renderer: TickRenderer | ModelRenderer

    def __init__(
        self,
        device: Any,
        dof: int,
        ts_s: float,
        limits: PortLimits,
        clock_ns: Callable[[], int],
        device_damping_n_s_per_m: float | None = None,
        added_compliance_m_per_n: float = 0.0,
        check_sign: bool = True,
    ) -> None:
        super().__init__(device, 1.0, dof, limits, clock_ns, ts_s=ts_s, check_sign=check_sign)
        render = RenderLimits(
            ts_s,
            max_force_n=limits.max_force_n,
            added_compliance_m_per_n=added_compliance_m_per_n,
        )
        if device_damping_n_s_per_m is not None:
            render = dataclasses.replace(render, device_damping_n_s_per_m=device_damping_n_s_per_m)
        self._start(render)

    def _start(self, render: RenderLimits) -> None:
        raise NotImplementedError

    @property
    def tank_j(self) -> Floats | FloatArray:
        """The renderer's energy tank (the passivity observer)."""
        return self.renderer.tank_j

    @property
    def balance_j(self) -> Floats | FloatArray:
        """Energy the hand has put into the rendered model under zero-order hold,
        ``Σ f[n]·(x[n+1] − x[n])`` (uncapped)."""
        return self.renderer.observed_j

    @property
    def rendered_stiffness_n_per_m(self) -> Floats | FloatArray:
        """The stiffness rendered last tick (the bound applied)."""
        return self.renderer.rendered_stiffness_n_per_m


class MmOperatorPort(_MmHand):
    """A haptic interface rendering the received model (the wave port's measuring, limits and
    safe state; its own step and held command). Its path carries flat lists (``(x, v)`` out,
    the model in)."""

    wave_floats = True
    renderer: TickRenderer

    def _start(self, render: RenderLimits) -> None:
        self.renderer = TickRenderer(render, self.dof)
        self.model: Floats = [0.0] * (3 * self.dof)
        """The model rendered last tick."""
        self._held: Floats | None = None

    def step(self, model: Floats) -> Floats:
        """One tick with the received ``model``: measure, render, send ``(x, v)``."""
        renderer = self.renderer
        measured = self._measure_hand()
        if not self._coupled(measured):
            renderer.release(None if measured is None else measured[0])
            return self._hold()
        assert measured is not None
        x, v = measured
        self.position_m, self.velocity_m_per_s = x, v
        self.model = model
        force, wanted = renderer.step(model, x, v)
        limit = self.limits.max_force_n
        if any(abs(w) >= limit for w in wanted):
            self.clipped_ticks += 1
        self.force_n = force
        self._display(force)
        self._held = None
        return x + v

    def safe_step(self) -> Floats:
        """The watchdog's safe state: measure, settle the tank, display no force, and tell the
        robot to hold."""
        measured = self._measure()
        if measured is not None:
            self.position_m, self.velocity_m_per_s = measured
        self.renderer.release(None if measured is None else measured[0])
        return self._hold()

    def _hold(self) -> Floats:
        """No force; the robot is told to hold where the hand was when this side went safe."""
        self.force_n = [0.0] * self.dof
        self._display([0.0] * self.dof)
        if self._held is None:
            self._held = list(self.position_m)
        return list(self._held) + [0.0] * self.dof


class MmOperatorArrayPort(_MmHand):
    """:class:`MmOperatorPort` on arrays: its path carries ``(width, channels)`` arrays."""

    wave_floats = False
    renderer: ModelRenderer

    def _start(self, render: RenderLimits) -> None:
        self.renderer = ModelRenderer(render, (self.dof,))
        self.position_m, self.velocity_m_per_s = np.zeros(self.dof), np.zeros(self.dof)
        self.force_n = np.zeros(self.dof)
        self.model: FloatArray = np.zeros((3, self.dof))
        self._held: FloatArray | None = None

    def step(self, model: FloatArray) -> FloatArray:
        """One tick with the received ``model``: measure, render, send ``(x, v)``."""
        renderer = self.renderer
        measured = self._measure_hand()
        if not self._coupled(measured):
            renderer.release(None if measured is None else np.array(measured[0]))
            return self._hold()
        assert measured is not None
        self.position_m, self.velocity_m_per_s = np.array(measured[0]), np.array(measured[1])
        self.model = model
        rendered = renderer.step(model, self.position_m, self.velocity_m_per_s)
        if np.any(np.abs(rendered.model_force_n) >= self.limits.max_force_n):
            self.clipped_ticks += 1
        self.force_n = rendered.force_n
        self._display(self.force_n.tolist())
        self._held = None
        return np.stack([self.position_m, self.velocity_m_per_s])

    def safe_step(self) -> FloatArray:
        """:meth:`MmOperatorPort.safe_step` on arrays."""
        measured = self._measure()
        if measured is not None:
            self.position_m, self.velocity_m_per_s = np.array(measured[0]), np.array(measured[1])
        self.renderer.release(None if measured is None else np.array(measured[0]))
        return self._hold()

    def _hold(self) -> FloatArray:
        self.force_n = np.zeros(self.dof)
        self._display([0.0] * self.dof)
        if self._held is None:
            self._held = np.array(self.position_m)
        return np.stack([self._held, np.zeros(self.dof)])


class _MmRobot(RobotPort):
    """What both forms of the teleoperator's port share: the set-point filter's constant."""

    estimator: TickEstimator | ContactEstimator

    def __init__(
        self,
        device: Any,
        dof: int,
        ts_s: float,
        limits: PortLimits,
        clock_ns: Callable[[], int],
        check_sign: bool = True,
    ) -> None:
        super().__init__(device, 1.0, dof, limits, clock_ns, ts_s=ts_s, check_sign=check_sign)
        self.ts_s = ts_s
        self._alpha = 1.0 - float(np.exp(-ts_s / SETPOINT_TAU_S))
        self._start()

    def _start(self) -> None:
        raise NotImplementedError

    @property
    def model(self) -> Floats | FloatArray:
        """The model published last tick."""
        return self.estimator.model


class MmTeleoperatorPort(_MmRobot):
    """A velocity-commanded robot following the operator's position and estimating its
    environment (the wave port's measuring, limits and safe state; its own step). Its path
    carries flat lists (the command ``(x, v)`` in, the model out)."""

    wave_floats = True
    estimator: TickEstimator

    def _start(self) -> None:
        self.estimator = TickEstimator(self.dof)
        self._setpoint: Floats | None = None
        self._previous: Floats | None = None
        self.measured_velocity_m_per_s: Floats = [0.0] * self.dof
        """The robot's velocity from its measured positions (the estimator's regressor)."""
        self.balance_j: Floats = [0.0] * self.dof
        """Energy the robot has put into the environment, ``T·Σ f·v`` from its measurements."""

    def _observe(self) -> bool:
        """Measure and estimate; whether the measurement was good."""
        measured = self._measure_robot()
        if measured is None:
            return False
        x, f = measured
        ts = self.ts_s
        previous = x if self._previous is None else self._previous
        velocity = [(xi - pi) / ts for xi, pi in zip(x, previous, strict=True)]
        self.measured_velocity_m_per_s = velocity
        self._previous = x
        self.position_m, self.force_n = x, f
        self.balance_j = [
            b + ts * fi * vi for b, fi, vi in zip(self.balance_j, f, velocity, strict=True)
        ]
        if self._setpoint is None:
            self._setpoint = list(x)
        self.estimator.step(x, velocity, f)
        return True

    def step(self, command: Floats) -> Floats:
        """One tick with the received ``command`` ``(x, v)``: measure, estimate, track."""
        good = self._observe()
        if not self._coupled(True if good else None):
            return self._hold()
        setpoint = self._setpoint
        assert setpoint is not None
        alpha, ts = self._alpha, self.ts_s
        wanted = [((s + alpha * (c - s)) - s) / ts for s, c in zip(setpoint, command, strict=False)]
        velocity = self._clip(wanted, self.limits.max_velocity_m_per_s)
        self._setpoint = [s + u * ts for s, u in zip(setpoint, velocity, strict=True)]
        self.velocity_m_per_s = velocity
        self._actuate(velocity)
        return list(self.estimator.model)

    def safe_step(self) -> Floats:
        """The watchdog's safe state: measure and estimate, command zero velocity (hold)."""
        self._observe()
        return self._hold()

    def _hold(self) -> Floats:
        self.velocity_m_per_s = [0.0] * self.dof
        self._actuate(self.velocity_m_per_s)
        return list(self.estimator.model)


class MmTeleoperatorArrayPort(_MmRobot):
    """:class:`MmTeleoperatorPort` on arrays: its path carries ``(width, channels)`` arrays."""

    wave_floats = False
    estimator: ContactEstimator

    def _start(self) -> None:
        self.estimator = ContactEstimator((self.dof,))
        self.position_m, self.velocity_m_per_s = np.zeros(self.dof), np.zeros(self.dof)
        self.force_n = np.zeros(self.dof)
        self._setpoint: FloatArray | None = None
        self._previous: FloatArray | None = None
        self.measured_velocity_m_per_s: FloatArray = np.zeros(self.dof)
        self.balance_j: FloatArray = np.zeros(self.dof)

    def _observe(self) -> bool:
        measured = self._measure_robot()
        if measured is None:
            return False
        x, f = np.array(measured[0]), np.array(measured[1])
        previous = x if self._previous is None else self._previous
        self.measured_velocity_m_per_s = (x - previous) / self.ts_s
        self._previous = x
        self.position_m, self.force_n = x, f
        self.balance_j = self.balance_j + self.ts_s * f * self.measured_velocity_m_per_s
        if self._setpoint is None:
            self._setpoint = x.copy()
        self.estimator.step(x, self.measured_velocity_m_per_s, f)
        return True

    def step(self, command: FloatArray) -> FloatArray:
        """:meth:`MmTeleoperatorPort.step` on arrays."""
        good = self._observe()
        if not self._coupled(True if good else None):
            return self._hold()
        setpoint = self._setpoint
        assert setpoint is not None
        target = setpoint + self._alpha * (command[0] - setpoint)
        wanted = (target - setpoint) / self.ts_s
        velocity = np.array(self._clip(wanted.tolist(), self.limits.max_velocity_m_per_s))
        self._setpoint = setpoint + velocity * self.ts_s
        self.velocity_m_per_s = velocity
        self._actuate(velocity)
        return np.array(self.estimator.model, copy=True)

    def safe_step(self) -> FloatArray:
        self._observe()
        return self._hold()

    def _hold(self) -> FloatArray:
        self.velocity_m_per_s = np.zeros(self.dof)
        self._actuate(self.velocity_m_per_s)
        return np.array(self.estimator.model, copy=True)
