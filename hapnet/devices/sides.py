"""A measured device as its side's port: one builder for the daemons and ``hapnet.Link``.

What port a side needs depends on what its link's paths carry, which the codec registry says
(:attr:`~hapnet.core.codecs.CodecSpec.path`): a wave path's ports do the scattering
(:mod:`hapnet.devices.port`), an mm path's render and estimate (:mod:`hapnet.devices.mm`).
:data:`SIDES` holds one builder per kind, so no caller asks which codec it runs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hapnet.devices.mm import MmOperatorPort, MmTeleoperatorPort
from hapnet.devices.port import OperatorPort, PortLimits, teleoperator_port
from hapnet.endpoint import WavePort
from hapnet.errors import ConfigError

Builder = Callable[[Any, str, float, int, PortLimits, Callable[[], int], float], WavePort]
"""``(device, role, b_n_s_per_m, dof, limits, clock_ns, ts_s)`` to the side's port."""


def _wave_side(
    device: Any,
    role: str,
    b_n_s_per_m: float,
    dof: int,
    limits: PortLimits,
    clock_ns: Callable[[], int],
    ts_s: float,
) -> WavePort:
    """The wave ports: the teleoperator's in impedance mode if the device declares one."""
    if role == "operator":
        return OperatorPort(device, b_n_s_per_m, dof, limits, clock_ns, ts_s=ts_s)
    return teleoperator_port(device, b_n_s_per_m, dof, limits, clock_ns, ts_s=ts_s)


def _mm_side(
    device: Any,
    role: str,
    b_n_s_per_m: float,
    dof: int,
    limits: PortLimits,
    clock_ns: Callable[[], int],
    ts_s: float,
) -> WavePort:
    """mm's sides; its teleoperator commands a velocity, so an impedance device there is a
    ConfigError."""
    if role == "operator":
        return MmOperatorPort(device, dof, ts_s, limits, clock_ns)
    if getattr(device, "impedance", None) is not None:
        raise ConfigError(
            "device", "impedance", "a velocity-commanded robot for codec mm (no impedance)"
        )
    return MmTeleoperatorPort(device, dof, ts_s, limits, clock_ns)


SIDES: dict[str, Builder] = {"wave": _wave_side, "mm": _mm_side}
"""The side's port builder per path kind (the registry's ``CodecSpec.path``)."""

SIMULATED_AS_WAVE_PORT = frozenset({"wave"})
"""The path kinds whose simulated plant is stepped as a wave port itself (``--device sim``:
the HSI's velocity solved implicitly with the wave, DESIGN.md §5). On an mm path a rendered
model is always measured, then actuated, so ``sim`` is ``sim-measured`` there."""


def measured_side(
    device: Any,
    *,
    role: str,
    path: str,
    b_n_s_per_m: float,
    dof: int,
    limits: PortLimits,
    clock_ns: Callable[[], int],
    ts_s: float,
) -> WavePort:
    """``device`` behind the port of ``role`` for a link whose paths are of kind ``path``
    (:data:`SIDES`). A device that declares itself for the other side
    (``side = "teleoperator"``) is a ConfigError."""
    side = getattr(device, "side", role)
    if side != role:
        raise ConfigError("device", f"a device for the {side}", f"a device for the {role}")
    return SIDES[path](device, role, b_n_s_per_m, dof, limits, clock_ns, ts_s)
