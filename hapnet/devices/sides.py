"""A measured device as its side's port: one builder for the daemons and ``hapnet.Link``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hapnet.devices.mm import MmOperatorPort, MmTeleoperatorPort
from hapnet.devices.port import OperatorPort, PortLimits, teleoperator_port
from hapnet.endpoint import WavePort
from hapnet.errors import ConfigError


def measured_side(
    device: Any,
    *,
    role: str,
    model_mediated: bool,
    b_n_s_per_m: float,
    dof: int,
    limits: PortLimits,
    clock_ns: Callable[[], int],
    ts_s: float,
) -> WavePort:
    """``device`` behind the port of ``role``: mm's sides for a model-mediated link, else the
    wave ports (the teleoperator's in impedance mode if the device declares an ``impedance``).
    mm's teleoperator commands a velocity, so an impedance device there is a ConfigError, as is
    a device that declares itself for the other side (``side = "teleoperator"``)."""
    side = getattr(device, "side", role)
    if side != role:
        raise ConfigError("device", f"a device for the {side}", f"a device for the {role}")
    if model_mediated:
        if role == "operator":
            return MmOperatorPort(device, dof, ts_s, limits, clock_ns)
        if getattr(device, "impedance", None) is not None:
            raise ConfigError(
                "device", "impedance", "a velocity-commanded robot for codec mm (no impedance)"
            )
        return MmTeleoperatorPort(device, dof, ts_s, limits, clock_ns)
    if role == "operator":
        return OperatorPort(device, b_n_s_per_m, dof, limits, clock_ns, ts_s=ts_s)
    return teleoperator_port(device, b_n_s_per_m, dof, limits, clock_ns, ts_s=ts_s)
