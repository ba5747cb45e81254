"""hapnet: passive, compressed haptic telepresence over real networks.

The curated public API (DESIGN.md §9 rule 12); deeper imports are internals. Each name is
imported on first use (PEP 562), so ``import hapnet`` (and the ``hapnet`` command's
``--version`` and ``--help``) load no numpy; ``hapnet.Link`` brings the shell (sockets, the log
writer) that the pure core must not load with the rest.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hapnet.core.codecs import (
        CodecSpec,
        Decoder,
        Encoder,
        Frame,
        FrameMode,
        HoldPolicy,
        codec_names,
        get_codec,
        register_codec,
    )
    from hapnet.core.energy import EnergyLedger
    from hapnet.core.offline import CodecPath, CodecRun, run_codec
    from hapnet.core.wave import (
        channel_power_w,
        from_waves,
        operator_force,
        operator_wave_out,
        teleop_velocity,
        teleop_wave_out,
        to_waves,
    )
    from hapnet.errors import ConfigError, HapnetError, InputError, SignalFileError, WireError
    from hapnet.link import Link

__version__ = "0.1.0"

_HOMES = {
    "hapnet.core.codecs": (
        "CodecSpec",
        "Decoder",
        "Encoder",
        "Frame",
        "FrameMode",
        "HoldPolicy",
        "codec_names",
        "get_codec",
        "register_codec",
    ),
    "hapnet.core.energy": ("EnergyLedger",),
    "hapnet.core.offline": ("CodecPath", "CodecRun", "run_codec"),
    "hapnet.core.wave": (
        "channel_power_w",
        "from_waves",
        "operator_force",
        "operator_wave_out",
        "teleop_velocity",
        "teleop_wave_out",
        "to_waves",
    ),
    "hapnet.errors": ("ConfigError", "HapnetError", "InputError", "SignalFileError", "WireError"),
    "hapnet.link": ("Link",),
}
_HOME_OF = {name: module for module, names in _HOMES.items() for name in names}


def __getattr__(name: str) -> object:
    """A public name, imported from its module on first use (and kept)."""
    module = _HOME_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'hapnet' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "CodecPath",
    "CodecRun",
    "CodecSpec",
    "ConfigError",
    "Decoder",
    "Encoder",
    "EnergyLedger",
    "Frame",
    "FrameMode",
    "HapnetError",
    "HoldPolicy",
    "InputError",
    "Link",
    "SignalFileError",
    "WireError",
    "__version__",
    "channel_power_w",
    "codec_names",
    "from_waves",
    "get_codec",
    "operator_force",
    "operator_wave_out",
    "register_codec",
    "run_codec",
    "teleop_velocity",
    "teleop_wave_out",
    "to_waves",
]
