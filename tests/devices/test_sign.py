"""The device protocol's sign of force, enforced: a reversed device is caught by the physics its
side can see (hapnet.devices.sign) and held safe with a named fault; a right one never is."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.devices.port import OperatorPort, TeleoperatorPort
from hapnet.devices.sign import CONTACT_FLOOR_N, ContactWork, HandleResponse
from hapnet.devices.sim import SimulatedHand, SimulatedRobot
from hapnet.plant.device import HsiArm
from hapnet.plant.operator import make_intent
from hapnet.sim.loop import SimConfig, simulate
from tests.devices.spies import spy_ports

TS = 1e-3


@settings(max_examples=200, deadline=None)
@given(
    stiffness=st.floats(50.0, 1e5),
    damping=st.floats(0.0, 50.0),
    steps=st.lists(st.floats(-2e-4, 2e-4), min_size=10, max_size=400),
)
def test_a_passive_spring_damper_pressed_along_any_path_never_trips(
    stiffness: float, damping: float, steps: list[float]
) -> None:
    """The work the robot does on a unilateral spring-damper is what it stores and dissipates:
    the check, which pairs each tick's force with that tick's motion, never sees it negative
    beyond the energy stored below the contact floor."""
    check = ContactWork(1, TS)
    x = previous = 0.0
    for step in steps:
        x += step
        force = max(0.0, stiffness * x + damping * (x - previous) / TS) if x > 0 else 0.0
        previous = x
        assert check.observe([x], [force]) is None


def test_a_reversed_contact_force_trips_within_the_trip_time_of_the_press() -> None:
    """The same spring read with the other sign: an active environment, caught the trip time
    after the press has done 0.1 mJ of gross work."""
    check = ContactWork(1, TS)
    tripped_at = None
    for n in range(200):
        x = 1e-4 * n  # 0.1 m/s into a 250 N/m spring
        if check.observe([x], [-250.0 * x]) is not None:
            tripped_at = n
            break
    assert tripped_at is not None
    floor = next(n for n in range(200) if 250.0 * 1e-4 * n >= CONTACT_FLOOR_N)
    # From the contact floor: a few ticks to 0.1 mJ of gross work, then the trip time.
    assert check.trip_ticks <= tripped_at - floor <= 2 * check.trip_ticks


def _hand(flip: bool, forces: list[float]) -> int | None:
    """The simulated hand (arm, carriage) pushed by ``forces`` along +x, observed by the check;
    ``flip``: a device module that pushes the other way. The tick of the trip, if any."""
    intent = make_intent("probe", 0.02, 1, 0)
    plant = HsiArm(40.0, TS, intent)
    hand = SimulatedHand.of(plant)
    check = HandleResponse(1, TS)
    for n, force in enumerate(forces):
        _, v = hand.measure()
        if check.observe(v.tolist()) is not None:
            return n
        check.applied([force])
        hand.actuate(np.array([-force if flip else force]))
    return None


@settings(max_examples=40, deadline=None)
@given(
    forces=st.lists(st.floats(-5.0, 5.0), min_size=50, max_size=300),
)
def test_the_handle_follows_the_force_it_is_given(forces: list[float]) -> None:
    """Any force sequence applied the right way round: the handle accelerates along it, and
    the check never trips; the same sequence reversed trips once the force varies enough."""
    assert _hand(False, forces) is None
    steps = np.diff(forces)
    if len(steps) > 40 and float(np.std(steps[:40])) > 0.5:
        assert _hand(True, forces) is not None


@pytest.mark.parametrize(
    ("env", "codec", "k", "delay_ms"),
    [("rigid", "raw", 1, 0.0), ("rigid", "eds", 10, 5.0), ("medium", "eds", 10, 20.0),
     ("soft", "raw", 1, 5.0)],
)  # fmt: skip
@pytest.mark.parametrize("side", ["operator", "teleoperator", "none"])
def test_a_reversed_device_is_held_safe_with_a_named_fault_within_50_ms_of_contact(
    monkeypatch: pytest.MonkeyPatch, side: str, env: str, codec: str, k: int, delay_ms: float
) -> None:
    """The closed loop of the simulated plants behind the adapters (``sim-measured``), with one
    side's device module written with the other sign: that side goes safe for the rest of the run
    with the ``sign`` fault, within 50 ms of the first contact; the right signs never trip."""
    ports = spy_ports(monkeypatch, OperatorPort, TeleoperatorPort)
    if side == "operator":
        actuate = SimulatedHand.actuate
        monkeypatch.setattr(SimulatedHand, "actuate", lambda s, f: actuate(s, -np.asarray(f)))
    elif side == "teleoperator":
        measure = SimulatedRobot.measure

        def reversed_measure(self: SimulatedRobot) -> Any:
            x, f = measure(self)
            return x, -f

        monkeypatch.setattr(SimulatedRobot, "measure", reversed_measure)
    config = SimConfig(
        codec=codec, k=k, env=env, delay_ms=delay_ms, seconds=1.0, device="sim-measured"
    )
    run = simulate(config)
    operator, teleoperator = ports
    touched = run.traces.to_position_m[:, 0] > config.environment.wall_m
    contact = int(np.argmax(touched)) if touched.any() else None
    for port, name in ((operator, "operator"), (teleoperator, "teleoperator")):
        if name != side:
            assert port.sign_fault is None and port.faults["sign"] == 0, name
            continue
        assert port.faults["sign"] == 1 and port.sign_fault is not None
        assert "docs/devices.md" in port.sign_fault and port.faulted
        assert [f.kind for f in port.take_faults()][-1] == "sign"
    if side == "none":
        assert contact is not None, "the probe touched the environment"
        return
    # The trip's tick: the first after which the side's command stays zero (safe for good).
    traces = run.traces
    commands = traces.hsi_force_n[:, 0] if side == "operator" else traces.to_command_m_per_s[:, 0]
    tripped = len(commands) - int(np.argmax(commands[::-1] != 0.0))
    assert tripped < len(commands), "held safe to the end"
    if contact is not None and contact < tripped:  # (a reversed handle may trip before contact)
        assert tripped - contact <= 50, (tripped, contact)
