"""Hypothesis strategies for wave signals that hit the codecs' edge cases on purpose.

Each family targets a way a codec could leak energy: bursts after silence (credit exhausted,
then a big last sample), steps (ELS holds a level the energy cannot pay for), alternating signs
(frame means near zero, sign of the passivated value), and tiny or huge magnitudes (underflow of
``Ts·x²`` and large exponents). Bulk values come from a seeded numpy generator so long signals are
cheap; hypothesis chooses the family, shape, scale and seed, and shrinks those.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

FAMILIES = ("gaussian", "bursts", "steps", "alternating", "sine", "constant")
SCALES = (1e-150, 1e-8, 1e-3, 1.0, 37.0, 1e6, 1e40)


def _family(kind: str, rng: np.random.Generator, n: int, dof: int) -> np.ndarray:
    if kind == "gaussian":
        return rng.standard_normal((n, dof))
    if kind == "bursts":
        x = np.zeros((n, dof))
        for _ in range(rng.integers(1, 6)):
            start = rng.integers(0, n)
            width = rng.integers(1, max(2, n // 4))
            x[start : start + width] = rng.standard_normal((1, dof)) * rng.uniform(0.5, 20)
        return x
    if kind == "steps":
        levels = rng.standard_normal((rng.integers(1, 8), dof)) * 3
        edges = np.sort(rng.integers(0, n, size=levels.shape[0] - 1))
        return np.repeat(levels, np.diff(np.concatenate([[0], edges, [n]])), axis=0)
    if kind == "alternating":
        signs = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)[:, np.newaxis]
        return signs * rng.uniform(0.1, 2.0, (n, dof))
    if kind == "sine":
        t = np.arange(n)[:, np.newaxis] / 1000.0
        return np.sin(2 * np.pi * rng.uniform(0.1, 80.0, dof) * t + rng.uniform(0, 6.3, dof))
    return np.full((n, dof), rng.uniform(-5, 5))


@st.composite
def wave_signals(draw: st.DrawFn, max_samples: int = 800, max_dof: int = 3) -> np.ndarray:
    """Signals ``(n, dof)`` from one of the families above, at one of several scales."""
    if draw(st.booleans()):
        n = draw(st.integers(1, 60))
        dof = draw(st.integers(1, max_dof))
        elements = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
        return draw(hnp.arrays(np.float64, (n, dof), elements=elements))
    n = draw(st.integers(1, max_samples))
    dof = draw(st.integers(1, max_dof))
    kind = draw(st.sampled_from(FAMILIES))
    scale = draw(st.sampled_from(SCALES))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    return np.asarray(_family(kind, rng, n, dof) * scale, dtype=np.float64)
