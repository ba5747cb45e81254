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


def _filter_by_rows(x: np.ndarray, coefficients: tuple[float, ...]) -> np.ndarray:
    """The filter as first written: numpy on one row (all channels) per sample."""
    b0, b1, b2, a1, a2 = coefficients
    y = np.empty_like(x)
    x1 = x2 = x[0]
    gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
    y1 = y2 = x[0] * gain
    for i in range(x.shape[0]):
        yi = b0 * x[i] + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
        x2, x1, y2, y1 = x1, x[i], y1, yi
        y[i] = yi
    return y


@pytest.mark.parametrize("shape", [(500,), (400, 1), (300, 7), (200, 3, 2)])
@pytest.mark.parametrize(("kind", "cutoff_hz"), [("low", 30.0), ("high", 60.0)])
def test_the_filter_in_floats_is_the_row_filter_to_the_bit(
    shape: tuple[int, ...], kind: str, cutoff_hz: float
) -> None:
    x = np.random.default_rng(len(shape)).normal(0.0, 1.0, shape)
    if x.ndim > 1:
        x = x * 10.0 ** np.arange(shape[-1])  # channels of different scales
    coefficients = cues._biquad(kind, cutoff_hz, TS_S)
    got = cues._filter(x, coefficients)
    assert got.shape == x.shape and got.dtype == np.float64
    assert np.array_equal(got, _filter_by_rows(x, coefficients))
