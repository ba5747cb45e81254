"""``replay --recode``'s byte count: sized per msgpack width of the first sample for raw, iDS and
eDS, equal to encoding and sizing every frame."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from hapnet.core.codecs import get_codec
from hapnet.record.reader import LogData
from hapnet.record.recode import recode, wire_bytes
from hapnet.wire import datagram_bytes


def encoded(codec: str, k: int, x: np.ndarray) -> int:
    spec = get_codec(codec)
    encoder = spec.make_encoder(k, x.shape[1:], 1e-3)
    return sum(datagram_bytes(e.frame, spec.wire_id, k) for e in encoder.push(x))


@pytest.mark.parametrize(
    ("codec", "k", "n", "dof"),
    [
        ("raw", 1, 300, 1),  # first samples cross 128 and 256
        ("raw", 1, 66_000, 1),  # and 65,536
        ("ids", 10, 3_000, 2),
        ("ids", 7, 999, 1),
        ("eds", 10, 3_001, 3),
        ("eds", 1, 400, 1),
        ("edsev", 10, 500, 1),  # not a batch codec: encoded frame by frame either way
    ],
)
def test_counted_bytes_equal_encoded_bytes(codec: str, k: int, n: int, dof: int) -> None:
    x = np.random.default_rng(n).standard_normal((n, dof))
    assert wire_bytes(codec, k, x, 1000.0) == encoded(codec, k, x)


def _log_of(x: np.ndarray, starts: list[int], sent: Callable[[int, int], bool]) -> LogData:
    """A log of eDS k = 5 over ``x``, a session established at each tick of ``starts`` (log
    time = tick ms), the frames ``sent(session, first_sample)`` in ``/hapnet/tx``."""
    log = LogData(path="mem", size_bytes=0, config={"codec": "eds", "k": 5, "fs_hz": 1000.0})
    for tick, wave in enumerate(x):
        log.signals.add(
            tick * 1_000_000, {"tick": tick, "wave_out": wave.tolist()}, ("tick", "wave_out")
        )
    spec = get_codec("eds")
    for session, (start, end) in enumerate(zip(starts, [*starts[1:], len(x)], strict=True)):
        log.events.append(
            {"kind": "SessionEstablished", "tick": start, "time_ns": start * 1_000_000}
        )
        encoder = spec.make_encoder(5, x.shape[1:], 1e-3)
        for tick in range(start, end):  # sample by sample: a frame is logged at its tick
            for emission in encoder.push(x[tick : tick + 1]):
                frame = emission.frame
                if sent(session, frame.first_sample):
                    message = {
                        "first_sample": frame.first_sample,
                        "values": np.ravel(frame.values).tolist(),
                    }
                    log.tx.add(tick * 1_000_000, message, ("first_sample", "values"))
    return log


def test_the_log_is_reproduced_frame_by_frame_across_sessions_and_stalls() -> None:
    x = np.random.default_rng(1).normal(size=(200, 1))
    result = recode(_log_of(x, [0, 100], lambda s, f: True), "ids", 5).reproduces_log
    assert (result.frames_logged, result.identical, result.unsent) == (40, 40, 0)
    # A stall sent only the newest of its frames: the rest are unsent, every sent one identical.
    stalled = _log_of(x, [0, 100], lambda s, f: not (s == 0 and 20 <= f < 40))
    result = recode(stalled, "ids", 5).reproduces_log
    assert (result.frames_logged, result.identical, result.unsent) == (36, 36, 4)
    # A frame the encoder would not send is no match, even at the same first sample.
    altered = _log_of(x, [0, 100], lambda s, f: True)
    altered.tx.values["values"][3] = [v + 1e-12 for v in altered.tx.values["values"][3]]
    assert recode(altered, "ids", 5).reproduces_log.identical == 39


def test_ticks_skipped_at_the_very_end_are_encoded_as_the_endpoint_did() -> None:
    """The overload policy skipped the run's last ticks: no ``/hapnet/signals`` for them, only
    the events' ``ticks_run``; the endpoint encoded a zero wave for each, and so does recode
    (CI once saw 598 recoded frames against the 599 of 2,995 ticks)."""
    x = np.random.default_rng(2).normal(size=(200, 1))
    log = _log_of(x[:197], [0], lambda s, f: True)
    assert recode(log, "ids", 5).samples == 197
    log.events.append({"kind": "Goodbye", "tick": 196, "time_ns": 199_000_000, "ticks_run": 200})
    result = recode(log, "ids", 5)
    assert result.samples == 200 and result.recoded.frames == 40
    assert result.reproduces_log.unsent == 1  # the frame the last skipped ticks completed
