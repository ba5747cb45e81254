"""The Force Dimension adapter against a stand-in of forcedimension-core's ``dhd`` API (no
hardware here: the adapter is documented as not yet tried on a device)."""

from __future__ import annotations

import sys
import types
from typing import Any

import numpy as np
import pytest

from hapnet.devices.forcedimension import ForceDimensionDevice
from hapnet.devices.port import OperatorPort, PortLimits
from hapnet.devices.registry import open_device
from hapnet.errors import ConfigError


class StandInDhd:
    """The calls the adapter makes, with the binding's conventions (-1 and errorGetLastStr)."""

    def __init__(self, present: bool = True) -> None:
        self.present = present
        self.position = [0.01, -0.02, 0.03]
        self.velocity = [0.1, 0.0, -0.1]
        self.forces: list[list[float]] = []
        self.enabled = False
        self.closed: list[int] = []
        self.fail_next = ""

    def open(self) -> int:
        return 7 if self.present else -1

    def errorGetLastStr(self) -> str:  # noqa: N802 (the binding's name)
        return "communication error"

    def enableForce(self, enable: bool, ID: int = -1) -> int:  # noqa: N802, N803
        self.enabled = enable and ID == 7
        return 0

    def getPosition(self, out: list[float], ID: int = -1) -> int:  # noqa: N802, N803
        if self.fail_next == "position":
            return -1
        out[:] = self.position
        return 0

    def getLinearVelocity(self, out: list[float], ID: int = -1) -> int:  # noqa: N802, N803
        out[:] = self.velocity
        return 0

    def setForce(self, f: list[float], ID: int = -1) -> int:  # noqa: N802, N803
        self.forces.append(list(f))
        return 0

    def close(self, ID: int = -1) -> int:  # noqa: N803
        self.closed.append(ID)
        return 0


@pytest.fixture
def dhd(monkeypatch: pytest.MonkeyPatch) -> StandInDhd:
    stand_in = StandInDhd()
    package = types.ModuleType("forcedimension_core")
    package.dhd = stand_in  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "forcedimension_core", package)
    return stand_in


def test_measure_and_actuate_map_dof_to_the_device_axes(dhd: StandInDhd) -> None:
    device: Any = open_device("forcedimension", 2, 1e-3)
    assert isinstance(device, ForceDimensionDevice) and dhd.enabled
    position, velocity = device.measure()
    assert np.array_equal(position, [0.01, -0.02]) and np.array_equal(velocity, [0.1, 0.0])
    device.actuate(np.array([1.5, -2.0]))
    assert dhd.forces[-1] == [1.5, -2.0, 0.0], "z, beyond the DoF, gets no force"
    device.close()
    assert dhd.forces[-1] == [0.0, 0.0, 0.0] and dhd.closed == [7]


def test_behind_the_port_a_binding_error_is_a_fault_and_zero_force(dhd: StandInDhd) -> None:
    device = open_device("forcedimension", 1, 1e-3)
    port = OperatorPort(device, 40.0, 1, PortLimits(), lambda: 0, ts_s=1e-3)
    port.step([0.0])
    dhd.fail_next = "position"
    assert np.array_equal(port.step([0.5]), [0.0])
    assert dhd.forces[-1] == [0.0, 0.0, 0.0]
    fault = port.take_faults()[0]
    assert fault.kind == "exception" and "communication error" in fault.detail


def test_no_device_or_no_bindings_is_a_config_error(monkeypatch: pytest.MonkeyPatch) -> None:
    absent = types.ModuleType("forcedimension_core")
    absent.dhd = StandInDhd(present=False)  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "forcedimension_core", absent)
    with pytest.raises(ConfigError, match="no Force Dimension device: communication error"):
        open_device("forcedimension", 1, 1e-3)
    monkeypatch.setitem(sys.modules, "forcedimension_core", None)  # not installed
    with pytest.raises(ConfigError, match=r"pip install 'hapnet\[forcedimension\]'"):
        open_device("forcedimension", 1, 1e-3)
    with pytest.raises(ConfigError, match="1 to 3"):
        ForceDimensionDevice(StandInDhd(), 4)


class PhysicalDhd(StandInDhd):
    """The SDK as its documentation describes the physics: ``dhdSetForce`` sets "the force to
    be applied to the end-effector", so the handle (0.2 kg, held by a hand of 200 N/m and
    5 N·s/m about 0) accelerates along it; ``dhdGetLinearVelocity`` is the SDK's windowed
    estimate (the position's change over the last 20 ms, its default window). ``reverse``: a
    device wired the other way round."""

    def __init__(self, reverse: bool = False) -> None:
        super().__init__()
        self.reverse = reverse
        self.x, self.v, self.force = 0.002, 0.0, 0.0
        self.history = [self.x] * 21

    def getPosition(self, out: list[float], ID: int = -1) -> int:  # noqa: N802, N803
        out[:] = [self.x, 0.0, 0.0]
        return 0

    def getLinearVelocity(self, out: list[float], ID: int = -1) -> int:  # noqa: N802, N803
        out[:] = [(self.history[-1] - self.history[0]) / 0.020, 0.0, 0.0]
        return 0

    def setForce(self, f: list[float], ID: int = -1) -> int:  # noqa: N802, N803
        super().setForce(f)
        applied = -f[0] if self.reverse else f[0]
        self.v += 1e-3 * (applied - 200.0 * self.x - 5.0 * self.v) / 0.2
        self.x += 1e-3 * self.v
        self.history = [*self.history[1:], self.x]
        return 0


@pytest.mark.parametrize("reverse", [False, True])
def test_the_adapter_keeps_the_sdks_sign_of_force(
    monkeypatch: pytest.MonkeyPatch, reverse: bool
) -> None:
    """Behind the port with nothing received, the link is the damper b on the hand: a handle
    released 2 mm from rest settles with the adapter's sign (dhdSetForce's force is on the
    end-effector, the protocol's), and the sign check never trips; a device wired the other
    way round is a negative damper, caught and held safe before it runs away."""
    physical = PhysicalDhd(reverse)
    package = types.ModuleType("forcedimension_core")
    package.dhd = physical  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "forcedimension_core", package)
    device = open_device("forcedimension", 1, 1e-3)
    port = OperatorPort(device, 40.0, 1, PortLimits(), lambda: 0, ts_s=1e-3)
    for _ in range(1000):
        port.step([0.0])
    if not reverse:
        assert port.sign_fault is None and abs(physical.x) < 1e-4, "settled"
        # The hand's spring pulls the handle back toward 0 (along -x): the damper resists that.
        assert physical.forces[5][0] > 0.0, "the damper's force opposed the handle's motion"
    else:
        assert port.faults["sign"] == 1 and port.sign_fault is not None
        assert abs(physical.x) < 0.31 and physical.forces[-1] == [0.0, 0.0, 0.0], "held safe"
