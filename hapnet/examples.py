"""Example wave signals for ``hapnet codec --example`` (pure, deterministic).

They stand in for a recorded wave so the codec can be tried with no data at hand.
"""

from __future__ import annotations

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.errors import ConfigError

EXAMPLES = {
    "sine": "2 Hz sinusoid of amplitude 1 √W, as in the paper's Fig. 7 and 8",
    "chirp": "sweep from 0.5 to 20 Hz, amplitude 1 √W",
    "contact": "free motion with three hard contacts: smooth strokes and sharp steps",
}


def example_signal(
    name: str, seconds: float = 2.0, fs_hz: float = 1000.0, dof: int = 1
) -> FloatArray:
    """The example ``name`` as ``(n, dof)`` samples; DoF ``d`` is phase-shifted by ``d/dof``."""
    if name not in EXAMPLES:
        raise ConfigError("example", name, "one of " + ", ".join(EXAMPLES))
    n = round(seconds * fs_hz)
    t = np.arange(n)[:, np.newaxis] / fs_hz + np.arange(dof)[np.newaxis, :] / max(dof, 1) * 0.25
    if name == "sine":
        return np.sin(2 * np.pi * 2.0 * t)
    if name == "chirp":
        f0, f1 = 0.5, 20.0
        rate = (f1 - f0) / max(seconds, 1e-9)
        return np.sin(2 * np.pi * (f0 * t + 0.5 * rate * t * t))
    stroke = 0.3 * np.sin(2 * np.pi * 1.0 * t)
    contact = ((t % 0.7) > 0.45).astype(np.float64) * 1.5
    return stroke + contact
