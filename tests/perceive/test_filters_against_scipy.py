"""The cue filters are textbook Butterworth sections: checked against SciPy's design and filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hapnet.perceive import cues

TS_S = 1e-3


@pytest.mark.parametrize(("kind", "cutoff_hz"), [("low", 30.0), ("low", 400.0), ("high", 60.0)])
def test_the_biquad_is_scipys_second_order_butterworth(kind: str, cutoff_hz: float) -> None:
    b, a = signal.butter(
        2, cutoff_hz, btype="lowpass" if kind == "low" else "highpass", fs=1 / TS_S
    )
    b0, b1, b2, a1, a2 = cues._biquad(kind, cutoff_hz, TS_S)
    np.testing.assert_allclose([b0, b1, b2], b, rtol=1e-12)
    np.testing.assert_allclose([1.0, a1, a2], a, rtol=1e-12, atol=1e-15)


def test_the_filter_is_lfilter_started_at_rest_on_the_first_sample() -> None:
    x = np.random.default_rng(0).normal(0.0, 1.0, (2000, 3)) + 5.0
    coefficients = cues._biquad("low", 30.0, TS_S)
    b0, b1, b2, a1, a2 = coefficients
    b, a = np.array([b0, b1, b2]), np.array([1.0, a1, a2])
    zi = signal.lfilter_zi(b, a)[:, np.newaxis] * x[0]
    expected, _ = signal.lfilter(b, a, x, axis=0, zi=zi)
    np.testing.assert_allclose(cues._filter(x, coefficients), expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "shape", [(500,), (400, 1), (300, 7), (200, 3, 2), (300, 40), (100, 3, 12)]
)
@pytest.mark.parametrize(("kind", "cutoff_hz"), [("low", 30.0), ("high", 60.0)])
def test_the_filter_in_floats_is_the_row_filter_to_the_bit(
    shape: tuple[int, ...], kind: str, cutoff_hz: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Few channels run in Python floats, many in numpy rows: both ways give the same bits at
    any shape (each forced here in turn), and lfilter's result."""
    x = np.random.default_rng(len(shape)).normal(0.0, 1.0, shape)
    if x.ndim > 1:
        x = x * 10.0 ** (np.arange(shape[-1]) % 8)  # channels of different scales
    coefficients = cues._biquad(kind, cutoff_hz, TS_S)
    got = {}
    for name, rows_from in (("floats", 1 << 30), ("rows", 1)):
        monkeypatch.setattr(cues, "ROWS_FROM_CHANNELS", rows_from)
        got[name] = cues._filter(x, coefficients)
        assert got[name].shape == x.shape and got[name].dtype == np.float64
    assert np.array_equal(got["floats"], got["rows"])
    b0, b1, b2, a1, a2 = coefficients
    b, a = np.array([b0, b1, b2]), np.array([1.0, a1, a2])
    zi = signal.lfilter_zi(b, a).reshape(2, *([1] * x.ndim))[:, 0] * x[0]
    expected, _ = signal.lfilter(b, a, x, axis=0, zi=zi)
    np.testing.assert_allclose(got["rows"], expected, rtol=1e-9, atol=1e-9 * np.abs(x).max())
