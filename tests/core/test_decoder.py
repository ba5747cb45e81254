"""The decoder's ledger keeps a path passive whatever the network does to its frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.codecs import HoldPolicy, ReceiveOutcome, get_codec
from hapnet.core.codecs.base import Frame
from tests.strategies import wave_signals

TS = 1e-3


def encode_all(codec: str, x: np.ndarray, k: int) -> list[tuple[int, Frame]]:
    encoder = get_codec(codec).make_encoder(k, x.shape[1:], TS)
    return [(e.step, e.frame) for e in encoder.push(x)]


@pytest.mark.parametrize("codec", ["raw", "ids", "eds", "db", "edsev", "edslin"])
@pytest.mark.parametrize("policy", list(HoldPolicy))
@settings(max_examples=80)
@given(data=st.data())
def test_passive_under_loss_duplication_reordering_and_delay(
    codec: str, policy: HoldPolicy, data: st.DataObject
) -> None:
    x = data.draw(wave_signals(max_samples=400, max_dof=2))
    k = 1 if codec == "raw" else data.draw(st.integers(1, 40))
    emissions = encode_all(codec, x, k)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    loss = data.draw(st.sampled_from([0.0, 0.1, 0.3, 0.7]))
    # Each surviving frame arrives after a random delay (reordering follows), maybe twice.
    arrivals: list[tuple[int, int, Frame]] = []
    for order, (step, frame) in enumerate(emissions):
        if rng.random() < loss:
            continue
        for _ in range(1 + int(rng.random() < 0.2)):
            arrivals.append((step + int(rng.integers(0, 3 * k + 3)), order, frame))
    arrivals.sort(key=lambda a: (a[0], a[1]))
    decoder = get_codec(codec).make_decoder(k, x.shape[1:], TS, policy)
    out = np.empty_like(x)
    e_in = np.cumsum(TS * x * x, axis=0)
    cursor = 0
    for n in range(x.shape[0]):
        while cursor < len(arrivals) and arrivals[cursor][0] <= n:
            decoder.receive(arrivals[cursor][2])
            cursor += 1
        out[n] = decoder.play(1).values[0]
        assert np.all(decoder.ledger.available_j >= 0)
    e_out = np.cumsum(TS * out * out, axis=0)
    assert np.all(e_out <= e_in * (1 + 1e-12) + 1e-300)


def test_duplicate_and_late_frames_change_nothing() -> None:
    x = np.random.default_rng(5).standard_normal((200, 1))
    emissions = encode_all("eds", x, 10)
    clean = get_codec("eds").make_decoder(10, (1,), TS)
    noisy = get_codec("eds").make_decoder(10, (1,), TS)
    outcomes = []
    for n in range(200):
        for step, frame in emissions:
            if step == n:
                clean.receive(frame)
                noisy.receive(frame)
                outcomes.append(noisy.receive(frame))
        a = clean.play(1).values
        b = noisy.play(1).values
        if n > 30:
            outcomes.append(noisy.receive(emissions[0][1]))
        assert np.array_equal(a, b)
    assert ReceiveOutcome.DUPLICATE in outcomes and ReceiveOutcome.LATE in outcomes
    assert noisy.stats.frames_late > 0 and noisy.stats.frames_duplicate > 0


def test_hold_is_ledger_checked_and_zero_policy_plays_zero() -> None:
    x = np.ones((40, 1))
    emissions = encode_all("eds", x, 10)
    hold = get_codec("eds").make_decoder(10, (1,), TS, HoldPolicy.HOLD)
    zero = get_codec("eds").make_decoder(10, (1,), TS, HoldPolicy.ZERO)
    for decoder in (hold, zero):
        decoder.receive(emissions[0][1])  # horizon 1 only; horizons 2, 3 are lost
        decoder.play(10)
    held = hold.play(30)
    zeroed = zero.play(30)
    assert held.held[10:].all() and zeroed.held[10:].all()
    assert np.all(zeroed.values[10:] == 0)
    # Holding 1.0 for ten more samples would spend energy never claimed: the ledger stops it.
    assert held.enforced.any()
    assert np.all(hold.ledger.available_j >= 0)


def event_frame(first: int, value: float, slope: float = 0.0) -> Frame:
    return Frame(first, np.array([[value], [slope]]), np.array([1e9]), np.zeros(1, np.uint8))


def test_event_decoder_continues_the_latest_frame_and_counts_it_as_extrapolated() -> None:
    decoder = get_codec("edslin").make_decoder(10, (1,), TS)  # horizon 20
    decoder.receive(event_frame(2, 1.0, 0.5))
    out = decoder.play(6).values[:, 0]
    np.testing.assert_array_equal(out, [0.0, 0.0, 1.0, 1.5, 2.0, 2.5])
    assert decoder.stats.samples_extrapolated == 3 and decoder.stats.samples_held == 2


def test_a_late_event_frame_takes_over_at_its_own_offset() -> None:
    decoder = get_codec("edslin").make_decoder(10, (1,), TS)
    decoder.receive(event_frame(0, 1.0))
    decoder.play(5)
    assert decoder.receive(event_frame(3, 2.0, 1.0)) is ReceiveOutcome.LATE
    # Samples 5, 6 continue the late frame from offset 2: 2 + 1·2, 2 + 1·3.
    np.testing.assert_array_equal(decoder.play(2).values[:, 0], [4.0, 5.0])
    # An older late frame does not replace a newer one.
    decoder.receive(event_frame(1, -7.0))
    assert decoder.play(1).values[0, 0] == 6.0


def test_event_decoder_needs_k_one() -> None:
    from hapnet.core.codecs.base import Decoder
    from hapnet.errors import ConfigError

    with pytest.raises(ConfigError, match="event decoder"):
        Decoder(5, (1,), TS, event=True)


def test_a_forward_slip_keeps_the_newest_skipped_event_frame() -> None:
    """Seeking past stored event frames continues the newest of them, not an older one."""
    decoder = get_codec("edslin").make_decoder(10, (1,), TS)
    decoder.receive(event_frame(0, 1.0))
    decoder.receive(event_frame(3, 2.0, 1.0))
    decoder.receive(event_frame(5, 9.0, 1.0))
    decoder.seek(5)  # frames 0 and 3 are passed over; 5 is still ahead
    assert decoder.play(1).values[0, 0] == 9.0
    decoder = get_codec("edslin").make_decoder(10, (1,), TS)
    decoder.receive(event_frame(0, 1.0))
    decoder.receive(event_frame(3, 2.0, 1.0))
    decoder.seek(6)
    assert decoder.play(1).values[0, 0] == 2.0 + 1.0 * 3


@pytest.mark.parametrize("codec", ["raw", "ids", "eds"])
@pytest.mark.parametrize("policy", [HoldPolicy.HOLD, HoldPolicy.ZERO])
@settings(max_examples=80)
@given(data=st.data())
def test_one_sample_at_a_time_plays_what_a_run_plays(
    codec: str, policy: HoldPolicy, data: st.DataObject
) -> None:
    """The one-sample fast path (the daemons' tick) against the run path, under loss, holds and
    a ledger that must scale samples down (claims below what the values would spend)."""
    k = 1 if codec == "raw" else data.draw(st.integers(1, 8))
    frames = data.draw(st.integers(1, 30))
    values = data.draw(st.lists(st.floats(-30, 30), min_size=frames, max_size=frames))
    claims = data.draw(st.lists(st.floats(0, 0.5), min_size=frames, max_size=frames))
    lost = data.draw(st.lists(st.booleans(), min_size=frames, max_size=frames))
    cuts = data.draw(st.lists(st.integers(2, 9), min_size=1, max_size=20))

    def decoder() -> object:
        d = get_codec(codec).make_decoder(k, (2,), 1e-3, policy)
        energy = 0.0
        for j in range(frames):
            energy += claims[j]
            if not lost[j]:
                value = np.array([[values[j], -values[j]]])
                d.receive(Frame(j * k, value, np.full(2, energy), np.zeros(2, np.uint8)))
        return d

    one, run = decoder(), decoder()
    total = frames * k
    singles = [one.play(1) for _ in range(total)]  # type: ignore[attr-defined]
    runs, done = [], 0
    for size in cuts * (total // 2 + 1):
        if done >= total:
            break
        size = min(size, total - done)
        runs.append(run.play(size))  # type: ignore[attr-defined]
        done += size
    for field in ("values", "enforced", "held"):
        a = np.concatenate([getattr(r, field) for r in singles])
        b = np.concatenate([getattr(r, field) for r in runs])
        assert np.array_equal(a, b), field
    assert np.array_equal(one.ledger.debit_j, run.ledger.debit_j)  # type: ignore[attr-defined]
    assert one.stats == run.stats  # type: ignore[attr-defined]
    assert (one.ledger.credit_j - one.ledger.debit_j >= 0).all()  # type: ignore[attr-defined]
