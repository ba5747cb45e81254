"""Codec properties: passivity at every prefix, chunk invariance, the paper's cases, bad input.

Why these example counts are enough: passivity is enforced per horizon by construction
(criterion 15 checked in the decoder's arithmetic), so a leak can only come from a boundary event -
the first frame, a frame straddling a chunk edge, a burst after silence, a sign change, a level the
energy cannot pay for, underflow or huge exponents. The strategies generate each of these
directly rather than waiting for random noise to stumble on them, and every example checks every
prefix of every DoF (hundreds of checks each). 300 examples per codec therefore cover each
family × scale × k-range cell several times; the ``explore`` profile runs 2000 with fresh seeds.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.codecs import CodecSpec, FrameMode, codec_names, get_codec, register_codec
from hapnet.core.codecs.eds import EdsEncoder
from hapnet.core.offline import CodecPath, run_codec
from hapnet.errors import ConfigError, InputError
from tests.core.reference import eds_reference, ids_reference
from tests.strategies import wave_signals

TS = 1e-3
REL = 1e-12


def prefix_energy(x: np.ndarray) -> np.ndarray:
    """Independent of hapnet: cumulative Ts·x² by numpy's cumsum."""
    return np.cumsum(TS * x * x, axis=0)


def assert_passive_every_prefix(x: np.ndarray, y: np.ndarray) -> None:
    e_in = prefix_energy(x)
    e_out = prefix_energy(y)
    slack = REL * e_in + 1e-300
    worst = np.max(e_out - e_in - slack)
    assert worst <= 0, f"output energy exceeds input energy by {worst} J"


def ratios_for(codec: str) -> st.SearchStrategy[int]:
    return st.just(1) if codec == "raw" else st.integers(1, 200)


@pytest.mark.parametrize("codec", ["raw", "ids", "eds"])
@settings(max_examples=300)
@given(data=st.data())
def test_passive_at_every_prefix(codec: str, data: st.DataObject) -> None:
    x = data.draw(wave_signals())
    k = data.draw(ratios_for(codec))
    run = run_codec(codec, x, k)
    assert run.output.shape == x.shape
    assert_passive_every_prefix(x, run.output)
    # The codec itself is passive in the decoder's arithmetic: the ledger never had to step in.
    assert run.samples_enforced == 0
    assert np.all(run.margin_j >= 0)


@pytest.mark.parametrize("codec", ["raw", "ids", "eds"])
@settings(max_examples=150)
@given(data=st.data())
def test_streaming_chunked_and_batch_are_identical(codec: str, data: st.DataObject) -> None:
    x = data.draw(wave_signals(max_samples=400))
    k = data.draw(ratios_for(codec))
    batch = run_codec(codec, x, k).output
    cuts = sorted(data.draw(st.lists(st.integers(0, x.shape[0]), max_size=12)))
    chunked_path = CodecPath(codec, k, x.shape[1:], TS)
    pieces = [chunked_path.push(part) for part in np.split(x, cuts)]
    streaming_path = CodecPath(codec, k, x.shape[1:], TS)
    streamed = np.stack([streaming_path.push(row[np.newaxis])[0] for row in x])
    assert np.array_equal(np.concatenate(pieces), batch)
    assert np.array_equal(streamed, batch)
    assert chunked_path.frames_sent == streaming_path.frames_sent


@pytest.mark.parametrize("codec", ["ids", "eds"])
@settings(max_examples=100)
@given(data=st.data())
def test_dofs_are_independent_codecs(codec: str, data: st.DataObject) -> None:
    x = data.draw(wave_signals(max_samples=300, max_dof=4))
    k = data.draw(st.integers(1, 50))
    together = run_codec(codec, x, k).output
    for d in range(x.shape[1]):
        alone = run_codec(codec, x[:, d], k).output[:, 0]
        assert np.array_equal(together[:, d], alone)


@settings(max_examples=200)
@given(x=wave_signals(max_samples=500, max_dof=1), k=st.integers(1, 60))
def test_ids_matches_reference(x: np.ndarray, k: int) -> None:
    expected = np.array(ids_reference(list(x[:, 0]), k))
    got = run_codec("ids", x, k).output[:, 0]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-300)


@settings(max_examples=200)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 600),
    k=st.integers(1, 60),
    family=st.sampled_from(["gaussian", "sine", "bursts"]),
)
def test_eds_matches_reference(seed: int, n: int, k: int, family: str) -> None:
    # Continuous random families: exact ties k·Ts·c² = A (where float rounding may pick either
    # mode) have probability zero, so the mode sequence must agree exactly.
    from tests.strategies import _family

    x = _family(family, np.random.default_rng(seed), n, 1)
    expected, expected_modes = eds_reference(list(x[:, 0]), k, TS)
    path = CodecPath("eds", k, (1,), TS)
    got = path.push(x)[:, 0]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    counts = path.mode_counts
    assert int(counts[FrameMode.ELS][0]) == expected_modes.count("els")
    assert int(counts[FrameMode.PASSIVATED][0]) == expected_modes.count("passivated")


# --- the paper's simulated cases (Fig. 7 and 8: k = 100 at fs = 1 kHz) -------------------------

FIG_K = 100
FIG_T = np.arange(2000) / 1000.0
FIG_WAVE = np.sin(2 * np.pi * 2.0 * FIG_T)


@pytest.mark.parametrize("codec", ["ids", "eds"])
def test_fig7_fig8_cr_is_exactly_k(codec: str) -> None:
    run = run_codec(codec, FIG_WAVE, FIG_K)
    assert run.frames == len(FIG_WAVE) // FIG_K
    assert run.compression_ratio == FIG_K
    assert get_codec(codec).compression_ratio(FIG_K) == FIG_K


def test_fig7_ids_outputs_frame_mean_one_frame_late() -> None:
    y = run_codec("ids", FIG_WAVE, FIG_K).output[:, 0]
    assert np.all(y[:FIG_K] == 0.0)
    frames = FIG_WAVE.reshape(-1, FIG_K)
    for j in range(frames.shape[0] - 1):
        played = y[(j + 1) * FIG_K : (j + 2) * FIG_K]
        np.testing.assert_allclose(played, frames[j].mean(), rtol=1e-12)


def test_fig8_eds_extrapolates_last_sample_or_passivates() -> None:
    x = FIG_WAVE
    path = CodecPath("eds", FIG_K, (1,), TS)
    y = path.push(x[:, np.newaxis])[:, 0]
    assert np.all(y[:FIG_K] == 0.0)
    e_in = prefix_energy(x)
    e_out = prefix_energy(y)
    seen = set()
    for j in range(1, len(x) // FIG_K):
        value = y[j * FIG_K]
        assert np.all(y[j * FIG_K : (j + 1) * FIG_K] == value)
        last = x[j * FIG_K - 1]
        available = e_in[j * FIG_K - 1] - e_out[j * FIG_K - 1]
        if value == last:
            seen.add("els")
            assert FIG_K * TS * last * last <= available * (1 + 1e-12)
        else:
            seen.add("passivated")
            # > up to rounding: this sinusoid meets k·Ts·c² = A to 16 digits at one horizon.
            assert FIG_K * TS * last * last > available * (1 - 1e-12)
            assert np.sign(value) == np.sign(last) and abs(value) < abs(last)
            # Active passivation spends exactly the energy available (eq. 20, second case).
            np.testing.assert_allclose(FIG_K * TS * value * value, available, rtol=1e-9)
    assert seen == {"els", "passivated"}, "both eDS modes occur on a sinusoid"
    assert int(path.mode_counts[FrameMode.ELS][0]) > 0
    assert int(path.mode_counts[FrameMode.PASSIVATED][0]) > 0


def test_raw_is_identity() -> None:
    x = np.random.default_rng(1).standard_normal((500, 2))
    run = run_codec("raw", x, 1)
    assert np.array_equal(run.output, x)
    assert np.all(run.margin_j == 0.0)


def test_eds_k1_is_one_sample_delay() -> None:
    x = np.random.default_rng(2).standard_normal(300)
    y = run_codec("eds", x, 1).output[:, 0]
    assert y[0] == 0.0
    assert np.array_equal(y[1:], x[:-1])


# --- bad parameters --------------------------------------------------------------------------


@pytest.mark.parametrize("k", [0, -1, -100])
@pytest.mark.parametrize("codec", ["ids", "eds"])
def test_k_below_one_is_rejected_with_its_value(codec: str, k: int) -> None:
    with pytest.raises(ConfigError, match=rf"k = {k} .*1 to 1000000"):
        run_codec(codec, np.zeros(10), k)


@pytest.mark.parametrize("k", [2.5, "3", True])
def test_non_integer_k_is_rejected(k: object) -> None:
    with pytest.raises(ConfigError, match="k = "):
        run_codec("eds", np.zeros(10), k)  # type: ignore[arg-type]


def test_raw_needs_k_one() -> None:
    with pytest.raises(ConfigError, match=r"k = 4 .*raw"):
        run_codec("raw", np.zeros(10), 4)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("codec", ["raw", "ids", "eds"])
def test_non_finite_input_is_rejected_with_its_position(codec: str, bad: float) -> None:
    x = np.zeros((20, 2))
    x[7, 1] = bad
    k = 1 if codec == "raw" else 5
    with pytest.raises(InputError, match=r"sample \(7, 1\) is (nan|inf|-inf)"):
        run_codec(codec, x, k)


def test_huge_input_is_rejected_before_energy_overflows() -> None:
    with pytest.raises(InputError, match=r"allowed \|x\| <= 1e\+100"):
        run_codec("eds", np.array([1.0, 1e200]), 1)


def test_mismatched_dof_is_rejected_with_both_shapes() -> None:
    encoder = EdsEncoder(10, (3,), TS)
    encoder.push(np.zeros((5, 3)))
    with pytest.raises(InputError, match=r"shape \(5, 2\); expected \(n, 3\)"):
        encoder.push(np.zeros((5, 2)))


@pytest.mark.parametrize("fs", [0.0, -1000.0, float("nan")])
def test_bad_sample_rate_is_rejected(fs: float) -> None:
    with pytest.raises(ConfigError, match=r"fs_hz = .*1 Hz to 1 GHz"):
        run_codec("eds", np.zeros(10), 2, fs_hz=fs)


def test_scalar_input_is_an_input_error() -> None:
    with pytest.raises(InputError, match=r"got shape \(\)"):
        run_codec("eds", np.float64(1.0), 2)


def test_unknown_codec_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match=r"codec = 'zstd'.*raw, ids, eds"):
        get_codec("zstd")


# --- the registry ------------------------------------------------------------------------------


def test_a_new_codec_is_one_registration() -> None:
    from hapnet.core.codecs import _REGISTRY
    from hapnet.core.codecs.ids import IdsEncoder

    spec = CodecSpec("ids_copy", "test", lambda k, ch, ts: IdsEncoder(k, ch, ts))
    register_codec(spec)
    try:
        assert "ids_copy" in codec_names()
        x = np.random.default_rng(3).standard_normal(100)
        assert np.array_equal(run_codec("ids_copy", x, 7).output, run_codec("ids", x, 7).output)
        with pytest.raises(ValueError, match="already registered"):
            register_codec(spec)
    finally:
        del _REGISTRY["ids_copy"]
