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
