"""The float tick kernel (hapnet.core.tick) equals the array codecs to the bit.

The daemons and ``hapnet.Link`` tick in floats; the batch paths (offline, the simulator, perceive,
recode) run arrays. Held equal here piece by piece under hypothesis (frames, energies, played
values, ledger, counters), and closed-loop in ``tests/sim/test_faithful.py`` (two endpoints on
the wire against the array simulator, trace for trace).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.codecs import Frame, HoldPolicy, get_codec
from hapnet.core.codecs.base import Decoder
from hapnet.core.energy import fit_hold as array_fit_hold
from hapnet.core.receive import TickWaveFilter, WaveFilter
from hapnet.core.tick import FLOAT_ENCODERS, HoldDecoder, fit_hold, tick_decoder, tick_encoder
from hapnet.errors import InputError
from tests.strategies import wave_signals

TS_S = 1e-3


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to the bit: same dtype, shape and bytes (so −0.0 is not 0.0)."""
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _same_frame(a: Frame, b: Frame) -> bool:
    return (
        a.first_sample == b.first_sample
        and _same(a.values, b.values)
        and _same(a.energy_in_j, b.energy_in_j)
        and _same(a.modes, b.modes)
    )


@given(
    st.floats(-1e6, 1e6),
    st.floats(0.0, 10.0),
    st.floats(0.0, 10.0),
    st.integers(1, 40),
    st.sampled_from([1e-3, 1e-4, 0.37]),
)
def test_fit_hold_is_the_array_fit_to_the_bit(
    value: float, spent_j: float, headroom_j: float, count: int, ts_s: float
) -> None:
    limit = spent_j + headroom_j
    p, after = fit_hold(value, spent_j, limit, count, ts_s)
    value_a, spent_a, limit_a = (np.array([v]) for v in (value, spent_j, limit))
    array_p, array_after = array_fit_hold(value_a, spent_a, limit_a, count, ts_s)
    assert _same(np.array([p]), array_p) and _same(np.array([after]), array_after)
    assert after <= limit and abs(p) <= abs(value)


@pytest.mark.parametrize("codec", sorted(FLOAT_ENCODERS))
@settings(max_examples=60, deadline=None)
@given(x=wave_signals(max_samples=300), k=st.integers(1, 25), split=st.integers(0, 300))
def test_a_float_encoder_sends_the_array_encoders_frames(
    codec: str, x: np.ndarray, k: int, split: int
) -> None:
    k = 1 if codec == "raw" else k
    spec = get_codec(codec)
    dof = x.shape[1]
    array = spec.make_encoder(k, (dof,), TS_S)
    batch = [e.frame for e in array.push(x)]  # the batch job: one chunk
    tick = tick_encoder(spec, k, dof, TS_S)
    split = min(split, x.shape[0])
    frames = [f for row in x[:split] if (f := tick.step(row)) is not None]
    frames += tick.run(x[split:])  # a skip's block, as the endpoint encodes one
    assert len(frames) == len(batch)
    assert all(_same_frame(a, b) for a, b in zip(frames, batch, strict=True))
    assert _same(np.array(tick.energy_in_j), array.energy_in_j)
    assert _same(np.array(tick.energy_out_j), array.energy_out_j)
    assert tick.samples_in == array.samples_in


def test_a_float_encoder_refuses_what_the_array_encoder_refuses() -> None:
    tick = tick_encoder(get_codec("eds"), 10, 2, TS_S)
    for bad in ([np.nan, 0.0], [0.0, 1e101], [0.0, np.inf]):
        with pytest.raises(InputError, match="sample"):
            tick.step(np.array(bad))
    with pytest.raises(InputError):
        tick.step(np.zeros(3))
    assert tick.samples_in == 0 and tick.energy_in_j == [0.0, 0.0], "nothing absorbed"


@st.composite
def _deliveries(draw: st.DrawFn) -> tuple[int, int, list[tuple[str, int, np.ndarray, np.ndarray]]]:
    """A decoder's script: frames in any order, lost, duplicated, late, with any energy claim
    (forged ones too), between plays, repeats (backward slips) and seeks (forward slips)."""
    k = draw(st.integers(1, 12))
    dof = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    scale = draw(st.sampled_from([1e-3, 1.0, 30.0, 1e5]))
    ops: list[tuple[str, int, np.ndarray, np.ndarray]] = []
    for _ in range(draw(st.integers(1, 120))):
        kind = draw(st.sampled_from(["frame", "frame", "play", "play", "play", "repeat", "seek"]))
        index = draw(st.integers(0, 40))
        values = rng.standard_normal((1, dof)) * scale
        energy = (
            np.abs(rng.standard_normal(dof))
            * scale
            * scale
            * TS_S
            * draw(st.sampled_from([0.0, 0.5, 1.0, 20.0]))
        )
        ops.append((kind, index, values, energy))
    return k, dof, ops


@pytest.mark.parametrize("policy", list(HoldPolicy))
@settings(max_examples=80, deadline=None)
@given(script=_deliveries())
def test_the_hold_decoder_plays_the_array_decoders_samples(
    policy: HoldPolicy, script: tuple[int, int, list[tuple[str, int, np.ndarray, np.ndarray]]]
) -> None:
    k, dof, ops = script
    array = Decoder(k, (dof,), TS_S, policy=policy)
    tick = HoldDecoder(k, dof, TS_S, policy)
    modes = np.zeros(dof, dtype=np.uint8)
    for kind, index, values, energy in ops:
        if kind == "frame":
            frame = Frame(index * k, values, energy, modes)
            assert tick.receive(frame) == array.receive(frame)
        elif kind == "seek":
            target = array.next_sample + index % (2 * k + 1)
            tick.seek(target)
            array.seek(target)
        else:
            mine = tick.repeat() if kind == "repeat" else tick.play()
            theirs = array.repeat() if kind == "repeat" else array.play(1)
            assert _same(np.array(mine.values), theirs.values[0])
            assert mine.enforced == int(theirs.enforced[0].sum())
            assert mine.held == bool(theirs.held[0])
        assert tick.next_sample == array.next_sample
        assert tick.frames_buffered == array.frames_buffered
        assert _same(np.array(tick.ledger.credit_j), array.ledger.credit_j)
        assert _same(np.array(tick.ledger.debit_j), array.ledger.debit_j)
        assert min(tick.ledger.available_j) >= 0.0
    assert tick.stats == array.stats


def test_a_hold_decoder_refuses_a_frame_that_does_not_fit() -> None:
    decoder = HoldDecoder(10, 2, TS_S)
    modes = np.zeros(2, dtype=np.uint8)
    with pytest.raises(InputError, match="does not fit"):
        decoder.receive(Frame(5, np.zeros((1, 2)), np.zeros(2), modes))
    with pytest.raises(InputError, match="does not fit"):
        decoder.receive(Frame(10, np.zeros((1, 3)), np.zeros(3), np.zeros(3, dtype=np.uint8)))
    assert decoder.ledger.credit_j == [0.0, 0.0], "no claim credited from a refused frame"


def test_only_the_one_value_codecs_decode_in_floats() -> None:
    kinds = {name: type(tick_decoder(get_codec(name), 10, 1, TS_S, HoldPolicy.HOLD)).__name__
             for name in ("ids", "eds", "db", "edsev", "edslin")}  # fmt: skip
    assert kinds == {
        "ids": "HoldDecoder",
        "eds": "HoldDecoder",
        "db": "ArrayDecoder",
        "edsev": "ArrayDecoder",
        "edslin": "ArrayDecoder",
    }


@settings(max_examples=60, deadline=None)
@given(x=wave_signals(max_samples=200), cutoff_hz=st.sampled_from([0.0, 5.0, 100.0, 499.0, 500.0]))
def test_the_float_wave_filter_is_the_array_filter(x: np.ndarray, cutoff_hz: float) -> None:
    dof = x.shape[1]
    array, tick = WaveFilter(cutoff_hz, TS_S, (dof,)), TickWaveFilter(cutoff_hz, TS_S, dof)
    for row in x:
        assert _same(np.array(tick(row.tolist())), array(row))
