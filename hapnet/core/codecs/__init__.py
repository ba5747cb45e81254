"""The codec registry (DESIGN.md §9 rule 10): a new codec is one module and one registration here.

>>> from hapnet.core.codecs import get_codec
>>> get_codec("eds").compression_ratio(10)
10.0
"""

from __future__ import annotations

from collections.abc import Callable

from hapnet.core.codecs.base import (
    CodecSpec,
    Decoder,
    Emission,
    Encoder,
    Frame,
    FrameMode,
    HoldPolicy,
    PlayResult,
    ReceiveOutcome,
)
from hapnet.core.codecs.eds import EdsEncoder
from hapnet.core.codecs.event import (
    DeadbandEncoder,
    PassiveDeadbandEncoder,
    TriggeredEncoder,
    linear_decoder,
)
from hapnet.core.codecs.ids import IdsEncoder
from hapnet.core.codecs.raw import RawEncoder
from hapnet.errors import ConfigError

__all__ = [
    "CodecSpec",
    "Decoder",
    "Emission",
    "Encoder",
    "Frame",
    "FrameMode",
    "HoldPolicy",
    "PlayResult",
    "ReceiveOutcome",
    "codec_by_wire_id",
    "codec_names",
    "get_codec",
    "register_codec",
]

_REGISTRY: dict[str, CodecSpec] = {}
_BY_WIRE_ID: dict[int, CodecSpec] = {}


def register_codec(spec: CodecSpec) -> CodecSpec:
    """Add a codec to the registry under ``spec.name``; names are unique."""
    if spec.name in _REGISTRY:
        raise ValueError(f"codec {spec.name!r} is already registered")
    if spec.wire_id >= 0 and any(s.wire_id == spec.wire_id for s in _REGISTRY.values()):
        raise ValueError(f"wire id {spec.wire_id} is already taken")
    _REGISTRY[spec.name] = spec
    if spec.wire_id >= 0:
        _BY_WIRE_ID[spec.wire_id] = spec
    return spec


def get_codec(name: str) -> CodecSpec:
    """The registered codec called ``name``, or ConfigError listing the known ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigError("codec", name, "one of " + ", ".join(codec_names())) from None


def codec_by_wire_id(wire_id: int) -> CodecSpec | None:
    """The codec with this wire number, or None (a dict lookup: once per datagram)."""
    return _BY_WIRE_ID.get(wire_id)


def codec_names() -> list[str]:
    """Registered codec names, in registration order."""
    return list(_REGISTRY)


def _builder(cls: type[Encoder]) -> Callable[[int, tuple[int, ...], float], Encoder]:
    return lambda k, channels, ts_s: cls(k, channels, ts_s)


register_codec(
    CodecSpec("raw", "every sample sent (CR 1:1)", _builder(RawEncoder), wire_id=0, default_k=1)
)
register_codec(
    CodecSpec(
        "ids",
        "passive interpolative downsampling: frame mean, one frame late (eq. 18)",
        _builder(IdsEncoder),
        modes=(FrameMode.MEAN,),
        wire_id=1,
    )
)
register_codec(
    CodecSpec(
        "eds",
        "passive extrapolative downsampling: last sample or passivated (eq. 20)",
        _builder(EdsEncoder),
        modes=(FrameMode.ELS, FrameMode.PASSIVATED),
        wire_id=2,
    )
)
register_codec(
    CodecSpec(
        "db",
        "wave-domain perceptual deadband, hold last (k = threshold in %; no rate bound)",
        _builder(DeadbandEncoder),
        modes=(FrameMode.DEADBAND, FrameMode.HORIZON),
        wire_id=3,
        event=True,
        budgeted=False,
    )
)
register_codec(
    CodecSpec(
        "dbp",
        "passive deadband: db's trigger, the band's inner edge held, a frame when the ledger "
        "could not pay the hold (k = threshold in %; no rate bound)",
        _builder(PassiveDeadbandEncoder),
        modes=(FrameMode.DEADBAND, FrameMode.HORIZON, FrameMode.EVENT),
        wire_id=7,
        event=True,
        budgeted=False,
    )
)
register_codec(
    CodecSpec(
        "edsev",
        "event-triggered eDS: early on departures, token bucket 1/k + burst (beyond the paper)",
        _builder(TriggeredEncoder),
        modes=(FrameMode.EVENT, FrameMode.HORIZON, FrameMode.PASSIVATED),
        wire_id=4,
        event=True,
    )
)
register_codec(
    CodecSpec(
        "edslin",
        "event-triggered eDS with a value + slope predictor, 2 values per frame",
        lambda k, channels, ts_s: TriggeredEncoder(k, channels, ts_s, linear=True),
        values_per_frame=2,
        modes=(FrameMode.EVENT, FrameMode.HORIZON, FrameMode.PASSIVATED),
        wire_id=5,
        event=True,
        decoder_factory=linear_decoder,
    )
)


def _closed_loop_only(k: int, channels: tuple[int, ...], ts_s: float) -> Encoder:
    raise ConfigError(
        "codec",
        "mm",
        "a wave codec: mm is a closed-loop link mode (it sends a model the teleoperator "
        "estimates, not a signal), so it runs in simulate, perceive and the daemons only",
        problem="does not apply here",
    )


register_codec(
    CodecSpec(
        "mm",
        "model-mediated: position one way, an estimated contact model back, byte budget raw/k",
        _closed_loop_only,
        values_per_frame=3,
        modes=(FrameMode.STATE, FrameMode.MODEL, FrameMode.REFRESH),
        wire_id=6,
        event=True,
        frame_widths=(2, 3),
        path="mm",
    )
)
