"""The device adapters: explicit scattering from measured values, limits, and every safety case."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.devices.port import OperatorPort, PortLimits, TeleoperatorPort

B = 40.0
finite = st.floats(-5.0, 5.0, allow_nan=False)


class Scripted:
    """A device whose measurements are given; records what it was told to do."""

    def __init__(self, first: Any = (0.0,), second: Any = (0.0,)) -> None:
        self.values: Any = (np.asarray(first, float), np.asarray(second, float))
        self.commands: list[np.ndarray] = []
        self.fail_measure: Exception | None = None
        self.fail_actuate: Exception | None = None

    def measure(self) -> Any:
        if self.fail_measure is not None:
            raise self.fail_measure
        return self.values

    def actuate(self, command: np.ndarray) -> None:
        if self.fail_actuate is not None:
            raise self.fail_actuate
        self.commands.append(np.asarray(command, float).copy())


class Clock:
    def __init__(self, step_ns: int = 1_000) -> None:
        self.now, self.step_ns = 0, step_ns

    def __call__(self) -> int:
        self.now += self.step_ns
        return self.now


def operator(
    device: Scripted, limits: PortLimits | None = None, clock: Clock | None = None
) -> OperatorPort:
    return OperatorPort(device, B, 1, limits or PortLimits(), clock or Clock(), ts_s=1e-3)


def teleoperator(device: Scripted, limits: PortLimits | None = None) -> TeleoperatorPort:
    return TeleoperatorPort(device, B, 1, limits or PortLimits(), Clock(), ts_s=1e-3)


@settings(max_examples=200)
@given(v=st.floats(-1.9, 1.9), h_l=finite)
def test_operator_scattering_is_exact_when_not_clipped(v: float, h_l: float) -> None:
    device = Scripted((0.01,), (v,))
    port = operator(device, PortLimits(max_force_n=1e6))
    g_l = port.step([h_l])
    on_hand = device.commands[-1][0]  # the device protocol: the force the device puts on the hand
    f_c = -on_hand  # the hand's on the port: what the channel is credited with, times v
    assert f_c == pytest.approx(B * v - math.sqrt(2 * B) * h_l)
    assert v * f_c == pytest.approx(0.5 * (g_l[0] ** 2 - h_l**2), abs=1e-9)


@settings(max_examples=300)
@given(v=st.floats(-1.9, 1.9), h_l=finite, limit=st.floats(0.1, 50.0))
def test_a_clipped_operator_force_never_credits_the_channel_with_more_than_the_hand_gave(
    v: float, h_l: float, limit: float
) -> None:
    device = Scripted((0.01,), (v,))
    g_l = operator(device, PortLimits(max_force_n=limit)).step([h_l])
    on_hand = device.commands[-1][0]
    assert abs(on_hand) <= limit
    assert 0.5 * (g_l[0] ** 2 - h_l**2) <= v * -on_hand + 1e-9


@settings(max_examples=300)
@given(force=st.floats(-300, 300), g_r=finite, limit=st.floats(0.01, 2.0))
def test_a_clipped_velocity_command_never_returns_more_than_the_robot_absorbed(
    force: float, g_r: float, limit: float
) -> None:
    device = Scripted((0.01,), (-force,))  # the environment's on the robot: -force
    h_r = teleoperator(device, PortLimits(max_velocity_m_per_s=limit)).step([g_r])
    v = device.commands[-1][0]
    assert abs(v) <= limit
    # The port absorbs at least what the robot did: it never claims energy it did not get back.
    assert 0.5 * (g_r**2 - h_r[0] ** 2) >= force * v - 1e-9


def test_teleoperator_scattering_is_exact_when_not_clipped() -> None:
    device = Scripted((0.02,), (-3.0,))  # the environment pushes the robot back along -x
    h_r = teleoperator(device).step([1.2])
    v_c = device.commands[-1][0]
    assert v_c == pytest.approx((math.sqrt(2 * B) * 1.2 - 3.0) / B)
    assert h_r[0] == pytest.approx(1.2 - math.sqrt(2 / B) * 3.0)


def test_the_convention_a_port_damper_resists_the_motion_and_a_wall_slows_the_robot() -> None:
    """The device protocol's signs, physically (docs/devices.md §Convention): with nothing
    received the operator's port is the damper ``b``, so a hand moving along +x is pushed back
    along -x; a robot that the environment pushes along -x (a wall ahead) is commanded slower."""
    hand = Scripted((0.01,), (0.1,))
    operator(hand).step([0.0])
    assert hand.commands[-1][0] == pytest.approx(-B * 0.1)
    free, pressed = Scripted((0.01,), (0.0,)), Scripted((0.01,), (-2.0,))
    teleoperator(free).step([1.0])
    teleoperator(pressed).step([1.0])
    assert pressed.commands[-1][0] == pytest.approx(free.commands[-1][0] - 2.0 / B)


def _faults(port: Any) -> list[str]:
    return [f.kind for f in port.take_faults()]


@pytest.mark.parametrize(
    ("break_it", "kind"),
    [
        (lambda d: setattr(d, "fail_measure", OSError("USB unplugged")), "exception"),
        (lambda d: setattr(d, "values", (np.array([np.nan]), np.array([0.0]))), "not_finite"),
        (lambda d: setattr(d, "values", (np.zeros(2), np.zeros(2))), "shape"),
        (lambda d: setattr(d, "values", (np.array([0.5]), np.array([0.0]))), "out_of_range"),
        (lambda d: setattr(d, "values", (np.array([0.0]), np.array([5.0]))), "out_of_range"),
        (lambda d: setattr(d, "values", "garbage"), "exception"),
        (lambda d: setattr(d, "values", (["a"], [0.0])), "shape"),
    ],
)
def test_a_bad_measurement_puts_the_operator_in_its_safe_state(break_it: Any, kind: str) -> None:
    device = Scripted((0.0,), (0.1,))
    port = operator(device, PortLimits(recover_ticks=3))
    assert any(port.step([0.5]))
    break_it(device)
    out = port.step([0.5])
    assert np.array_equal(out, [0.0]) and np.array_equal(device.commands[-1], [0.0])
    assert _faults(port) == [kind] and port.faults[kind] == 1 and port.faulted
    device.values, device.fail_measure = (np.array([0.0]), np.array([0.1])), None
    for _ in range(2):  # still safe while recovering
        assert np.array_equal(port.step([0.5]), [0.0])
    assert any(port.step([0.5])) and not port.faulted, "couples again after 3 good"


def test_a_late_measure_faults() -> None:
    device = Scripted((0.0,), (0.1,))
    port = operator(device, PortLimits(late_ns=500_000), Clock(step_ns=600_000))
    assert np.array_equal(port.step([0.5]), [0.0])
    assert _faults(port) == ["late"]


def test_the_teleoperator_faults_on_excess_contact_force_and_holds() -> None:
    device = Scripted((0.0,), (400.0,))
    port = teleoperator(device)
    assert np.array_equal(port.step([1.0]), [0.0])
    assert np.array_equal(device.commands[-1], [0.0]), "zero velocity: the robot holds"
    assert _faults(port) == ["out_of_range"]


def test_an_actuate_that_raises_is_counted_and_the_loop_goes_on() -> None:
    device = Scripted((0.0,), (0.1,))
    device.fail_actuate = RuntimeError("amplifier fault")
    port = operator(device)
    for _ in range(50):
        port.step([0.5])
    assert port.faults["actuate_failed"] >= 50 and port.summary()["actuate_failed"] >= 50
    # Every fault counted, one reported: a device that stays broken is one event in the log.
    assert [f.kind for f in port.take_faults()] == ["actuate_failed"]


def test_clips_are_counted_and_the_safe_step_displays_nothing() -> None:
    device = Scripted((0.0,), (1.0,))
    port = operator(device, PortLimits(max_force_n=1.0))
    port.step([0.0])
    assert device.commands[-1][0] == -1.0 and port.clipped_ticks == 1
    assert np.array_equal(port.safe_step(), [0.0]) and np.array_equal(device.commands[-1], [0.0])


def test_limits_are_checked() -> None:
    from hapnet.errors import ConfigError

    with pytest.raises(ConfigError, match="max_force_n"):
        PortLimits(max_force_n=0.0)
    with pytest.raises(ConfigError, match="late_ns"):
        PortLimits(late_ns=0)
