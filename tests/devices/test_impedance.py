"""The teleoperator's impedance mode: a robot that holds contact with its own loop, behind a port
that terminates the wave on its virtual coupling, solved implicitly (hapnet.devices.port)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.devices.port import (
    ImpedancePort,
    OperatorPort,
    PortLimits,
    TeleoperatorPort,
    teleoperator_port,
)
from hapnet.devices.sides import measured_side
from hapnet.errors import ConfigError
from hapnet.sim.loop import SimConfig, simulate
from tests.devices.spies import spy_ports

B, TS = 40.0, 1e-3


class Robot:
    """Scripted measurements, a declared impedance; records the set-points it was sent."""

    impedance: Any = (20_000.0, 400.0)

    def __init__(self, positions: list[float], force_on_robot: float = 0.0) -> None:
        self.positions = list(positions)
        self.force = force_on_robot
        self.setpoints: list[float] = []

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        x = self.positions.pop(0) if len(self.positions) > 1 else self.positions[0]
        return np.array([x]), np.array([self.force])

    def actuate(self, setpoint_m: np.ndarray) -> None:
        self.setpoints.append(float(setpoint_m[0]))


def _port(robot: Robot, limit: float = 2.0) -> ImpedancePort:
    port = teleoperator_port(
        robot, B, 1, PortLimits(max_velocity_m_per_s=limit), lambda: 0, ts_s=TS
    )
    assert isinstance(port, ImpedancePort)
    return port


@settings(max_examples=300)
@given(
    x0=st.floats(-0.05, 0.05),
    dx=st.floats(-1e-3, 1e-3),
    g1=st.floats(-5.0, 5.0),
    g2=st.floats(-5.0, 5.0),
)
def test_the_coupling_is_solved_with_the_command_and_the_port_identity_holds(
    x0: float, dx: float, g1: float, g2: float
) -> None:
    """``f = K_d·(x_d + Ts·v_c − x) + B_d·(v_c − v)`` with ``v_c = (√(2b)·g − f)/b``: the wave
    terminates on the coupling as it will be at the tick's end, and ``v_c·f = ½(g² − h²)``."""
    robot = Robot([x0, x0 + dx])
    port = _port(robot, limit=1e6)
    port.step([g1])
    setpoint = port.setpoint_m
    assert setpoint is not None
    x_d = float(setpoint[0])
    h = port.step([g2])[0]
    v_c, f = float(port.velocity_m_per_s[0]), float(port.coupling_force_n[0])
    k, c = robot.impedance
    v = dx / TS
    assert f == pytest.approx(k * (x_d + TS * v_c - (x0 + dx)) + c * (v_c - v), abs=1e-6)
    assert v_c == pytest.approx((math.sqrt(2 * B) * g2 - f) / B, abs=1e-9)
    assert v_c * f == pytest.approx(0.5 * (g2**2 - h**2), abs=1e-6)
    assert robot.setpoints[-1] == pytest.approx(x_d + TS * v_c, abs=1e-15)


@settings(max_examples=300)
@given(g=st.floats(-5.0, 5.0), offset=st.floats(-0.01, 0.01), limit=st.floats(0.01, 2.0))
def test_a_clipped_set_point_speed_never_returns_more_than_the_coupling_absorbed(
    g: float, offset: float, limit: float
) -> None:
    robot = Robot([0.0])
    port = _port(robot, limit=limit)
    port.setpoint_m = np.array([offset])
    h = port.step([g])[0]
    v, f = float(port.velocity_m_per_s[0]), float(port.coupling_force_n[0])
    assert abs(v) <= limit
    assert 0.5 * (g**2 - h**2) >= f * v - 1e-9


def test_the_safe_state_holds_the_set_point() -> None:
    robot = Robot([0.01])
    port = _port(robot)
    port.step([1.0])
    held = robot.setpoints[-1]
    assert np.array_equal(port.safe_step(), [0.0])
    assert robot.setpoints[-1] == held and port.coupling_force_n[0] == 0.0


def test_closing_holds_the_set_point_it_never_sends_the_robot_to_zero() -> None:
    """At exit the wave ports actuate zero (no force, no velocity); for a set-point, zero is a
    place, so the impedance port's exit holds where the robot was told to be."""
    robot = Robot([0.02])
    port = _port(robot)
    port.close()
    assert robot.setpoints == [0.02], "before any step: where the robot is"
    port = _port(robot := Robot([0.02]))
    port.step([2.0])
    moved = robot.setpoints[-1]
    port.close()
    assert robot.setpoints[-1] == moved


def test_a_declared_impedance_is_checked_and_mm_refuses_one() -> None:
    for bad in [(-1.0, 0.0), (0.0, 0.0), (math.nan, 1.0), "stiff", (1.0,)]:
        robot = Robot([0.0])
        robot.impedance = bad
        with pytest.raises(ConfigError, match="device"):
            teleoperator_port(robot, B, 1, PortLimits(), lambda: 0, ts_s=TS)
    plain = Robot([0.0])
    plain.impedance = None
    assert type(teleoperator_port(plain, B, 1, PortLimits(), lambda: 0, ts_s=TS)) is (
        TeleoperatorPort
    )
    with pytest.raises(ConfigError, match="sim or sim-measured for codec mm"):
        SimConfig(codec="mm", k=18, device="sim-impedance")
    with pytest.raises(ConfigError, match="velocity-commanded robot for codec mm"):
        measured_side(
            Robot([0.0]), role="teleoperator", path="mm", b_n_s_per_m=B, dof=1,
            limits=PortLimits(), clock_ns=lambda: 0, ts_s=TS,
        )  # fmt: skip


@pytest.mark.parametrize("delay_ms", [0.0, 5.0])
def test_the_stiff_plate_behind_raw_is_held_by_the_robots_own_loop(
    monkeypatch: pytest.MonkeyPatch, delay_ms: float
) -> None:
    """The 10⁵ N/m plate behind raw at 0 and 5 ms, measured devices: in velocity mode the loop
    runs to the force limit (docs/devices.md); with the robot holding the contact in its own
    loop the hand's peak force is within 1.5× the implicit simulation's and nothing clips."""
    ports = spy_ports(monkeypatch, OperatorPort, ImpedancePort)
    config = SimConfig(codec="raw", k=1, env="rigid", delay_ms=delay_ms, seconds=4.0)
    implicit = simulate(config)
    held = simulate(dataclasses.replace(config, device="sim-impedance"))
    peak_implicit = float(np.abs(implicit.traces.hsi_force_n).max())
    peak = float(np.abs(held.traces.hsi_force_n).max())
    assert peak > 5.0, "the hand pressed the plate"
    assert peak <= 1.5 * peak_implicit, (peak, peak_implicit)
    assert [p.clipped_ticks for p in ports] == [0, 0]
    assert sum(sum(p.faults.values()) for p in ports) == 0
    assert held.stable and held.passive
