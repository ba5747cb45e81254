"""Straightforward, per-sample reference implementations written from DESIGN.md §2's text.

They use plain Python floats and the criterion exactly as worded (``k·Ts·c² ≤ A``); they share no
code with hapnet, so agreement is evidence and not an echo.
"""

from __future__ import annotations

import math
from fractions import Fraction


def ids_reference(x: list[float], k: int) -> list[float]:
    """iDS: frame j's mean is output for samples (j+1)k … (j+1)k+k−1; zeros before."""
    y = [0.0] * len(x)
    for j in range(len(x) // k):
        mean = sum(x[j * k : (j + 1) * k]) / k
        for n in range((j + 1) * k, min(len(x), (j + 2) * k)):
            y[n] = mean
    return y


def eds_reference(x: list[float], k: int, ts: float) -> tuple[list[float], list[str]]:
    """eDS: horizon j from inputs 0 … jk−1; ELS if k·Ts·c² ≤ A, else sign(c)·√(A/(k·Ts)).

    Energies and the criterion are exact rationals, so a tie (which eDS at k = 1 meets at every
    horizon: A is then exactly the last sample's energy) is decided as the criterion is worded.
    """
    y = [0.0] * len(x)
    modes: list[str] = []
    t = Fraction(ts)
    e_out = Fraction(0)
    e_in = Fraction(0)
    for j in range(1, len(x) // k + 1):
        # Exact rationals: adding this horizon's k inputs equals summing all j·k afresh.
        e_in += t * sum((Fraction(v) ** 2 for v in x[(j - 1) * k : j * k]), Fraction(0))
        c = x[j * k - 1]
        available = e_in - e_out
        if k * t * Fraction(c) ** 2 <= available:
            p, mode = c, "els"
        else:
            p = math.copysign(math.sqrt(max(float(available), 0.0) / (k * ts)), c)
            while k * t * Fraction(p) ** 2 > available:  # round toward zero, never up
                p = math.nextafter(p, 0.0)
            mode = "passivated"
        modes.append(mode)
        e_out += k * t * Fraction(p) ** 2
        for n in range(j * k, min(len(x), (j + 1) * k)):
            y[n] = p
    return y, modes
