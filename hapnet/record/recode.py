"""``hapnet replay --recode``: the logged input waves through another codec, offline (pure).

The input is ``/hapnet/signals`` ``wave_out``, the wave this side gave its encoder at every tick.
Re-encoding it with the logged codec must give exactly the frames the log says were sent (a check
of the log and of the encoder's determinism); the other codec then shows, on the same input, what
it would have cost and how far its reconstruction would have been from the input. Offline means an
ideal channel: no delay, loss or jitter, so the figures isolate the codec.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from hapnet.core.batch import BATCH_CODECS
from hapnet.core.codecs import Frame, get_codec
from hapnet.core.energy import FloatArray
from hapnet.core.offline import run_codec
from hapnet.errors import ConfigError
from hapnet.record.reader import LogData
from hapnet.wire import datagram_bytes


def parse_recode(text: str) -> tuple[str, int]:
    """``CODEC:k=K`` (or ``CODEC`` alone, for raw) to ``(codec, k)``."""
    name, _, rest = text.partition(":")
    k = 1
    if rest:
        key, _, value = rest.partition("=")
        if key.strip() != "k" or not value.strip().isdigit():
            raise ConfigError("recode", text, "CODEC:k=K, e.g. eds:k=20 or ids:k=5")
        k = int(value)
    get_codec(name)  # names the codecs on error
    return name, k


@dataclass(frozen=True, slots=True)
class RecodedPath:
    """One codec over the logged wave, offline (ideal channel)."""

    codec: str
    k: int
    cr: float
    frames: int
    bitrate_bps: Annotated[float, "IPv4 and UDP headers included, timestamps at their widest"]
    rms_error: Annotated[float, "decoder output against the input wave (sqrt W)"]
    max_abs_error: float
    min_margin_j: tuple[float, ...]
    energy_in_j: tuple[float, ...]
    energy_out_j: tuple[float, ...]
    samples_enforced: int


@dataclass(frozen=True, slots=True)
class Reproduction:
    """Whether re-encoding the logged wave with the logged codec gives the logged frames."""

    frames_logged: int
    frames_recomputed: int
    identical: int
    """Logged frames equal to the recomputed frame of the same session and first sample."""
    unsent: int
    """Recomputed frames the log lacks: after a stall longer than the watchdog only the newest
    frame is sent (``Endpoint.skip``)."""


@dataclass(frozen=True, slots=True)
class RecodeResult:
    """``hapnet replay --recode``: one log's outgoing wave through the logged codec and another."""

    path: str
    role: str
    samples: int
    logged: RecodedPath
    recoded: RecodedPath
    reproduces_log: Reproduction


_MSGPACK_INT_WIDTHS = np.array([128, 256, 1 << 16, 1 << 32], dtype=np.int64)
"""Where msgpack's encoding of a non-negative int grows (fixint, uint8, 16, 32, 64)."""


def wire_bytes(codec: str, k: int, x: FloatArray, fs_hz: float) -> int:
    """Bytes on the wire, headers included, of the frames ``codec`` sends for ``x``.

    For raw, iDS and eDS the frames start at known samples and a datagram's size depends only on
    how wide msgpack writes its first sample (everything else in it has a fixed width), so the
    sizes are counted per width, one datagram sized for each; any other codec is encoded frame by
    frame. ``tests/record/test_recode.py`` holds the two ways equal."""
    spec = get_codec(codec)
    n, channels = x.shape[0], x.shape[1:]
    if spec.name not in BATCH_CODECS:
        encoder = spec.make_encoder(k, channels, 1.0 / fs_hz)
        return sum(datagram_bytes(e.frame, spec.wire_id, k) for e in encoder.push(x))
    if spec.name == "raw":
        starts = np.arange(n, dtype=np.int64)
    else:
        # eDS sends horizons 1 … n//k, iDS frames 0 … n//k − 1 playing one frame later: either
        # way the frames start at k, 2k, … (n//k)·k.
        starts = (np.arange(n // k, dtype=np.int64) + 1) * k
    classes = np.searchsorted(_MSGPACK_INT_WIDTHS, starts, side="right")
    total = 0
    for width_class in np.unique(classes):
        members = starts[classes == width_class]
        values = np.zeros((spec.values_per_frame, *channels))
        frame = Frame(int(members[0]), values, np.zeros(channels), np.zeros(channels, np.uint8))
        total += int(members.size) * datagram_bytes(frame, spec.wire_id, k)
    return total


def _codec_result(codec: str, k: int, x: FloatArray, fs_hz: float) -> RecodedPath:
    run = run_codec(codec, x, k, fs_hz)
    wire = wire_bytes(codec, k, x, fs_hz)
    seconds = x.shape[0] / fs_hz
    error = run.output - x
    summary = run.summary()
    return RecodedPath(
        codec=codec,
        k=k,
        cr=run.compression_ratio,
        frames=run.frames,
        bitrate_bps=wire * 8 / seconds if seconds else 0.0,
        rms_error=float(np.sqrt(np.mean(error**2))) if error.size else 0.0,
        max_abs_error=float(np.abs(error).max()) if error.size else 0.0,
        min_margin_j=summary.min_margin_j,
        energy_in_j=summary.energy_in_j,
        energy_out_j=summary.energy_out_j,
        samples_enforced=run.samples_enforced,
    )


def session_starts(log: LogData) -> list[int]:
    """Ticks at which a session was established: the encoder starts afresh at each (the
    ``SessionEstablished`` events; a session that completes between ticks is stamped with the
    next tick, the first whose wave the new encoder takes)."""
    return [int(e["tick"]) for e in _established(log)]


def _established(log: LogData) -> list[dict[str, Any]]:
    return [e for e in log.events if e.get("kind") == "SessionEstablished"]


def _reproduces(log: LogData, x: FloatArray) -> Reproduction:
    """Re-encode with the logged codec, afresh from each session's start as the endpoint does,
    and compare each logged ``/hapnet/tx`` frame with the recomputed frame of the same session
    and first sample.

    Matched by key, not by position: after a stall longer than the watchdog the endpoint sends
    only the newest of the frames the stall completed (``Endpoint.skip``), so the log may lack
    frames the encoder made; those are counted as ``unsent``, and every frame that was sent must
    still be identical. A frame belongs to the last session established at or before its log
    time (a tick's records share its time)."""
    config = log.config
    spec = get_codec(str(config["codec"]))
    established = _established(log)
    starts = [int(e["tick"]) for e in established]
    recomputed: dict[tuple[int, int], list[float]] = {}
    for session, (start, end) in enumerate(zip(starts, [*starts[1:], x.shape[0]], strict=True)):
        encoder = spec.make_encoder(int(config["k"]), x.shape[1:], 1.0 / float(config["fs_hz"]))
        for emission in encoder.push(x[start:end]):
            key = (session, int(emission.frame.first_sample))
            recomputed[key] = np.ravel(emission.frame.values).tolist()
    established_ns = [int(e["time_ns"]) for e in established]
    tx = log.tx.values
    firsts = tx.get("first_sample", [])
    closing = tx.get("closing", [False] * len(firsts))
    logged = [  # the goodbye repeats the last frame: it is no frame of the signal
        ((bisect.bisect_right(established_ns, time_ns) - 1, int(first)), values)
        for time_ns, first, values, bye in zip(
            log.tx.time_ns, firsts, tx.get("values", []), closing, strict=True
        )
        if not bye
    ]
    same = sum(1 for key, values in logged if recomputed.get(key) == values)
    unsent = len(recomputed.keys() - {key for key, _ in logged})
    return Reproduction(len(logged), len(recomputed), same, unsent)


def encoder_input(log: LogData) -> FloatArray:
    """The wave this side's encoder took at every tick, indexed by tick.

    A tick the overload policy skipped (:mod:`hapnet.core.pacing`) has no ``/hapnet/signals``
    message; the endpoint encoded a zero wave for it (``Endpoint.skip``), and so does this, up
    to the run's last tick (skips at the very end included)."""
    values = log.signals.array("wave_out")
    if values.ndim != 2 or values.shape[0] == 0:
        raise ConfigError("recode", log.path, "a log with /hapnet/signals messages")
    ticks = log.signals.array("tick").astype(np.int64)
    x = np.zeros((log.ticks_run(log.signals), values.shape[1]))
    x[ticks] = values
    return x


def recode(log: LogData, codec: str, k: int) -> RecodeResult:
    """Both results side by side, and whether the logged codec reproduces the log."""
    signals = encoder_input(log)
    starts = session_starts(log)
    # What went on the wire: the waves from the first session on (none is sent before it).
    x = signals[starts[0] :] if starts else signals[:0]
    if x.shape[0] == 0:
        raise ConfigError("recode", log.path, "a log in which a session was established")
    fs_hz = float(log.config["fs_hz"])
    return RecodeResult(
        path=log.path,
        role=log.role,
        samples=int(x.shape[0]),
        logged=_codec_result(str(log.config["codec"]), int(log.config["k"]), x, fs_hz),
        recoded=_codec_result(codec, k, x, fs_hz),
        reproduces_log=_reproduces(log, signals),
    )
