"""The event codecs (issue 8): passive at every prefix, the cap never exceeded in any window,
streaming equal to batch, the deadband's rate and its lack of a bound."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.codecs import get_codec
from hapnet.core.codecs.base import FrameMode
from hapnet.core.codecs.event import BURST, KEEPALIVE_SAMPLES, linear_values
from hapnet.core.offline import CodecPath, run_codec
from tests.core.test_codecs import assert_passive_every_prefix
from tests.strategies import wave_signals

EVENT_CODECS = ["db", "dbp", "edsev", "edslin"]
BUDGETED = ["edsev", "edslin"]


@pytest.mark.parametrize("codec", EVENT_CODECS)
@settings(max_examples=200)
@given(data=st.data())
def test_passive_at_every_prefix(codec: str, data: st.DataObject) -> None:
    x = data.draw(wave_signals())
    k = data.draw(st.integers(1, 60))
    run = run_codec(codec, x, k)
    assert run.output.shape == x.shape
    assert_passive_every_prefix(x, run.output)
    assert np.all(run.margin_j >= 0)


def emission_steps(codec: str, x: np.ndarray, k: int) -> np.ndarray:
    encoder = get_codec(codec).make_encoder(k, x.shape[1:], 1e-3)
    return np.array([e.step for e in encoder.push(x)], dtype=np.int64)


def most_in_any_window(steps: np.ndarray, window: int) -> int:
    """The most emissions in any ``window`` consecutive samples (brute force: an oracle
    independent of ``hapnet.sim.loop.most_in_window``)."""
    return max((int(np.sum((steps >= s) & (steps < s + window))) for s in steps), default=0)


@pytest.mark.parametrize("codec", BUDGETED)
@settings(max_examples=200)
@given(data=st.data())
def test_the_cap_holds_in_every_window(codec: str, data: st.DataObject) -> None:
    x = data.draw(wave_signals(max_samples=1500))
    k = data.draw(st.integers(1, 50))
    steps = emission_steps(codec, x, k)
    assert np.all(np.diff(steps) >= 1)  # at most one frame per sample
    for window in {1, k, 3 * k, 100, x.shape[0]}:
        # A bucket that starts full: BURST tokens plus one per k samples.
        assert most_in_any_window(steps, window) <= BURST + window // k + (window % k > 0)


def test_the_cap_holds_against_the_worst_input() -> None:
    """White noise at full scale triggers every sample; the bucket lets 1 in k through."""
    x = np.random.default_rng(0).standard_normal((10_000, 2))
    k = 10
    steps = emission_steps("edsev", x, k)
    assert most_in_any_window(steps, 100) <= BURST + 10
    assert abs(steps.size - 10_000 / k) <= BURST + 1


@pytest.mark.parametrize("codec", EVENT_CODECS)
@settings(max_examples=100)
@given(data=st.data())
def test_streaming_chunked_and_batch_are_identical(codec: str, data: st.DataObject) -> None:
    x = data.draw(wave_signals(max_samples=400))
    k = data.draw(st.integers(1, 30))
    batch = run_codec(codec, x, k).output
    path = CodecPath(codec, k, x.shape[1:], 1e-3)
    cuts = sorted(data.draw(st.lists(st.integers(0, x.shape[0]), max_size=6)))
    pieces = [path.push(x[a:b]) for a, b in zip([0, *cuts], [*cuts, x.shape[0]], strict=True)]
    np.testing.assert_array_equal(np.concatenate(pieces), batch)


def test_deadband_sends_on_weber_departures_and_holds() -> None:
    x = np.array([1.0, 1.05, 1.09, 1.11, 1.11, 0.0, 0.0, 0.004])[:, np.newaxis]
    run = run_codec("db", x, 10)  # 10 % deadband
    # Sent: the first sample, 1.11 (> 10 % from 1.0), 0.0 (far below); 0.004 is under the floor.
    assert run.frames == 3
    y = run.output[:, 0]
    assert y[0] == 1.0 and y[3] == 1.11
    # Holding 1.0 at samples 1-2 needs energy no packet has claimed yet: the ledger cuts it. The
    # packet at 3 claims samples 0-3, which pays for 1.11 at 3 and 4 with energy to spare.
    assert y[1] == 0.0 and y[2] == 0.0 and y[4] == 1.11
    np.testing.assert_array_equal(y[5:], 0.0)
    assert run.samples_enforced == 2


@settings(max_examples=200)
@given(data=st.data())
def test_the_passive_deadband_plays_no_more_than_came_in_and_is_never_cut(
    data: st.DataObject,
) -> None:
    """dbp's hold is the band's inner edge: never larger than the sample it stands for, so the
    ledger, refilled whenever it could not pay the next held sample, never cuts one (every frame
    arrives here; a lost one's hold is cut as any codec's)."""
    x = data.draw(wave_signals())
    k = data.draw(st.integers(1, 60))
    run = run_codec("dbp", x, k)
    assert np.all(np.abs(run.output) <= np.abs(x))
    assert run.samples_enforced == 0


def test_the_passive_deadband_sends_the_band_edge_and_refills_its_ledger() -> None:
    x = np.array([1.0, 1.05, 1.09, 1.11, 1.11, 0.0, 0.0, 0.004])[:, np.newaxis]
    encoder = get_codec("dbp").make_encoder(10, (1,), 1e-3)  # 10 % deadband
    sent = [(e.step, float(e.frame.values[0, 0]), int(e.frame.modes[0])) for e in encoder.push(x)]
    # The first sample's inner edge, 0.9: its own claim pays it, and banks 1 − 0.81 of its
    # energy. Holding 0.9 at sample 1 would take 0.81 of it: the ledger could not pay, so a
    # frame goes (EVENT), and again at 2, 3 and 4, each sample's edge (1.05 → 0.945, ...), though
    # none left the band. 0.0 leaves it (DEADBAND); 0.004 is within the floor.
    assert [(step, mode) for step, _, mode in sent] == [
        (0, FrameMode.DEADBAND), (1, FrameMode.EVENT), (2, FrameMode.EVENT),
        (3, FrameMode.EVENT), (4, FrameMode.EVENT), (5, FrameMode.DEADBAND),
    ]  # fmt: skip
    assert [value for _, value, _ in sent] == pytest.approx([0.9, 0.945, 0.981, 0.999, 0.999, 0])
    run = run_codec("dbp", x, 10)
    assert run.samples_enforced == 0 and np.all(np.abs(run.output) <= np.abs(x))


def test_the_passive_deadbands_holds_grow_as_its_bank_fills() -> None:
    """A steady signal: each hold banks a fifth of its input (1 − 0.9²), so each hold can be
    longer than the last, until the band or the keep-alive sets the rate."""
    x = np.full((1200, 1), 1.0)
    encoder = get_codec("dbp").make_encoder(10, (1,), 1e-3)
    steps = np.array([e.step for e in encoder.push(x)])
    holds = np.diff(steps)
    assert np.all(np.diff(holds) >= 0) and holds[0] == 1
    # Within half a second the bank pays a whole keep-alive interval (100 samples).
    assert holds[-1] == KEEPALIVE_SAMPLES and steps[np.argmax(holds)] < 600
    assert steps.size < 40  # against 1,200 for a ledger that banked nothing


def test_deadband_has_no_rate_bound() -> None:
    """A signal that changes by more than the threshold every sample sends every sample."""
    x = np.where(np.arange(500) % 2 == 0, 1.0, -1.0)[:, np.newaxis]
    assert run_codec("db", x, 10).frames == 500
    assert get_codec("db").compression_ratio(10) == 1.0  # what it guarantees


def test_triggered_eds_on_a_step() -> None:
    k = 10
    x = np.full((600, 1), 0.5)
    x[300:] = 2.0  # a step: free space to a wall
    encoder = get_codec("edsev").make_encoder(k, (1,), 1e-3)
    emissions = encoder.push(x)
    steps = [e.step for e in emissions]
    assert steps[0] == 0  # the first sample, whatever it is: the peer hears us at once
    # The step is answered by the next frame the bucket allows (within k samples), not at the
    # end of a horizon. On a constant level criterion (15) allows a hold only as long as the energy
    # banked since the last frame lasts, so frames keep coming once per k samples (energy events)
    # and the bucket never fills: the finding behind docs/findings.md's reading.
    after = [s for s in steps if s >= 300]
    assert after[0] - 300 < k
    assert abs(len(steps) - 600 / k) <= BURST + 1
    run = run_codec("edsev", x, k)
    assert run.output[after[0] + 1 + k, 0] == pytest.approx(2.0)


@pytest.mark.parametrize(
    "x",
    [
        (0.6 - 0.001 * np.arange(400))[:, np.newaxis],  # a falling ramp
        np.sin(2 * np.pi * 2.0 * np.arange(1000) / 1000)[:, np.newaxis],  # a 2 Hz stroke
    ],
    ids=["ramp", "sine"],
)
def test_linear_predictor_follows_a_trend_with_fewer_frames(x: np.ndarray) -> None:
    k = 10
    run_lin = run_codec("edslin", x, k)
    run_hold = run_codec("edsev", x, k)
    assert run_lin.frames < run_hold.frames
    # Compared once both have received enough energy to stop passivating every frame.
    err_lin = np.abs(run_lin.output[200:] - x[200:]).max()
    err_hold = np.abs(run_hold.output[200:] - x[200:]).max()
    assert err_lin < 0.5 * err_hold


def test_linear_reconstruction_holds_after_the_horizon() -> None:
    from hapnet.core.codecs.base import Frame

    frame = Frame(0, np.array([[1.0], [0.5]]), np.zeros(1), np.zeros(1, dtype=np.uint8))
    values = linear_values(4)(frame, np.arange(7, dtype=np.int64))[:, 0]
    np.testing.assert_array_equal(values, [1.0, 1.5, 2.0, 2.5, 2.5, 2.5, 2.5])


def test_linear_counts_both_values_in_the_cr() -> None:
    assert get_codec("edslin").compression_ratio(20) == get_codec("eds").compression_ratio(10)


@pytest.mark.parametrize("codec", EVENT_CODECS)
def test_the_encoders_mirror_is_the_decoders_output_energy(codec: str) -> None:
    """What the endpoint reports as the send-side margin: E_in minus the ideal decoder's E_out."""
    x = np.random.default_rng(9).standard_normal((600, 2)) * 0.5
    encoder = get_codec(codec).make_encoder(10, (2,), 1e-3)
    encoder.push(x)
    run = run_codec(codec, x, 10)
    np.testing.assert_allclose(encoder.energy_out_j, run.energy_out_j[-1], rtol=1e-9)


@pytest.mark.parametrize("k", [1, 2, 5])
def test_the_slope_window_is_the_last_k_inputs(k: int) -> None:
    encoder = get_codec("edslin").make_encoder(k, (1,), 1e-3)
    x = np.arange(50, dtype=np.float64)[:, np.newaxis] * 0.01
    encoder.push(x)
    assert encoder._recent.shape[0] == k - 1  # type: ignore[attr-defined]
    if k > 1:
        np.testing.assert_array_equal(encoder._recent[:, 0], x[50 - (k - 1) :, 0])  # type: ignore[attr-defined]
