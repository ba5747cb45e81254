"""A Force Dimension haptic interface (omega.x, delta.x, sigma.x, Novint Falcon) as the
operator's device, through ``forcedimension-core`` (``pip install 'hapnet[forcedimension]'``,
plus Force Dimension's SDK and its drivers or udev rules).

**Not yet tried on hardware.** It is tested against a stand-in of the binding's API
(``tests/devices/test_forcedimension.py``): ``dhd.open() -> ID`` (-1 on error),
``dhd.getPosition(out=...)``, ``dhd.getLinearVelocity(out=...)``, ``dhd.setForce([fx, fy, fz])``
(each -1 on error, with ``dhd.errorGetLastStr()``), ``dhd.enableForce(...)`` and
``dhd.close(ID)``, as the binding's documentation shows them. hapnet's DoF 0, 1, 2 are the
device's x, y, z in its own frame (metres, m/s, newtons); the others are left at zero force.

**Sign.** The SDK's ``dhdSetForce`` sets "the force to be applied to the end-effector", in the
device's frame: the force the device puts on the hand, which is the device protocol's
``actuate(force_n)`` (docs/devices.md §Convention), so forces pass through unchanged; a stand-in
with that physics pins it (``tests/devices/test_forcedimension.py``).

Run it with ``hapnet operator --device forcedimension --max-force-n 12`` (set the limit to the
device's rating: an omega.3 gives 12 N continuously).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.errors import ConfigError

AXES = 3


class ForceDimensionDevice:
    """``measure() -> (position_m, velocity_m_per_s)`` and ``actuate(force_n)`` over ``dhd``."""

    def __init__(self, dhd: Any, dof: int) -> None:
        if not 1 <= dof <= AXES:
            raise ConfigError("dof", dof, f"1 to {AXES} for a Force Dimension device")
        self.dhd = dhd
        self.dof = dof
        self.device_id = dhd.open()
        if self.device_id == -1:
            raise OSError(f"no Force Dimension device: {dhd.errorGetLastStr()}")
        enable = getattr(dhd, "enableForce", None)
        if callable(enable):
            enable(True, ID=self.device_id)
        self._position = [0.0] * AXES
        self._velocity = [0.0] * AXES
        self._force = [0.0] * AXES

    def _check(self, status: int, operation: str) -> None:
        if status == -1:
            raise OSError(f"dhd.{operation}: {self.dhd.errorGetLastStr()}")

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """Position and velocity of the end effector, in the device's frame."""
        self._check(self.dhd.getPosition(out=self._position, ID=self.device_id), "getPosition")
        self._check(
            self.dhd.getLinearVelocity(out=self._velocity, ID=self.device_id), "getLinearVelocity"
        )
        return (
            np.array(self._position[: self.dof], dtype=np.float64),
            np.array(self._velocity[: self.dof], dtype=np.float64),
        )

    def actuate(self, force_n: FloatArray) -> None:
        """Apply ``force_n`` to the end effector (on the hand) on the first ``dof`` axes, the
        rest zero."""
        self._force[: self.dof] = [float(v) for v in force_n]
        self._check(self.dhd.setForce(self._force, ID=self.device_id), "setForce")

    def close(self) -> None:
        """Zero force, then release the device."""
        self._force = [0.0] * AXES
        self.dhd.setForce(self._force, ID=self.device_id)
        self.dhd.close(self.device_id)


def open_device(dof: int, period_s: float) -> ForceDimensionDevice:
    """The ``hapnet.devices`` entry point ``forcedimension``: the first device found."""
    try:
        from forcedimension_core import dhd  # type: ignore[import-not-found]
    except ImportError as exc:
        raise ConfigError(
            "device",
            "forcedimension",
            "installed bindings: pip install 'hapnet[forcedimension]' and Force Dimension's SDK",
        ) from exc
    return ForceDimensionDevice(dhd, dof)
