"""The receive core every driver shares: watchdog, then jitter buffer, decoder and ledger.

The daemons' :class:`~hapnet.endpoint.Endpoint`, the simulator's :class:`~hapnet.sim.loop.SimPath`
and the tests run these same objects, so a simulated path has the daemon's playout offset (the
warm-up's lowest transit plus the margin, :mod:`hapnet.core.jitter`), its late handling, drift
slips and safe state, not a model of them (DESIGN.md §4 and §7).

Per tick, in this order: the watchdog decides whether the device is in its safe state (no
authentic datagram within ``limit_ns``, or none yet); the jitter buffer plays this tick's sample
through the decoder's ledger, or nothing before playout has started, which is a zero wave; a
:class:`WaveFilter` low-passes what plays (``--wave-filter-hz``, :data:`WAVE_FILTER_HZ` by
default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hapnet.core.codecs import PlayResult
from hapnet.core.energy import FloatArray
from hapnet.core.jitter import JitterBuffer
from hapnet.errors import ConfigError

WAVE_FILTER_HZ = 100.0
"""The default cut-off of the passive wave filter, chosen from measurement
(``bench/bench_wave_filter.py``, docs/results.md): with none, the raw standard rings at 250 Hz
(the heavy HSI and the spring-contacted teleoperator each reflect almost all of the wave, a
quarter-wave resonator of two ticks' round trip), 0.031 N of force ripple in medium; at 100 Hz
that is 0.0008 N for +0.035 mm/N of raw compliance, where 400 Hz leaves 0.0010 N for +0.009 and
50 Hz costs +0.078 (Niemeyer & Slotine 2004 filter wave variables the same way)."""


@dataclass(slots=True)
class Watchdog:
    """Silence detector: the device is safe until the first authentic datagram, and again after
    ``limit_ns`` without one (DESIGN.md §7). Pure: the caller passes every time."""

    limit_ns: int
    safe: bool = field(init=False, default=True)
    trips: int = field(init=False, default=0)
    """Times it went from live to safe."""
    last_valid_ns: int | None = field(init=False, default=None)

    def feed(self, now_ns: int) -> None:
        """An authentic datagram arrived at ``now_ns`` (the peer is alive)."""
        self.last_valid_ns = now_ns

    def check(self, now_ns: int) -> int | None:
        """Update the state at ``now_ns``. Returns None when it is unchanged, 0 when it cleared,
        else the silence in ns that tripped it."""
        last = self.last_valid_ns
        alive = last is not None and now_ns - last <= self.limit_ns
        if alive and self.safe:
            self.safe = False
            return 0
        if not alive and not self.safe:
            self.safe = True
            self.trips += 1
            assert last is not None
            return now_ns - last
        return None


def filter_alpha(cutoff_hz: float, ts_s: float) -> float:
    """The wave filter's ``a = 1 − exp(−2π·f_c·Ts)`` (1: off), or ConfigError for a cut-off
    outside 0 to the Nyquist frequency."""
    if not (math.isfinite(cutoff_hz) and 0.0 <= cutoff_hz <= 0.5 / ts_s):
        raise ConfigError("wave_filter_hz", cutoff_hz, f"0 (off) to {0.5 / ts_s:g} Hz")
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * ts_s) if cutoff_hz else 1.0


class WaveFilter:
    """A passive first-order low-pass on a received wave (Niemeyer & Slotine, IJRR 2004: wave
    filtering keeps the wave channel passive), ``y[n] = y[n−1] + a·(x[n] − y[n−1])`` with
    ``a = 1 − exp(−2π·f_c·Ts)``.

    Passive at every prefix: ``y = h * x`` with ``h[k] = a·(1 − a)^k ≥ 0`` and ``Σ h ≤ 1``, so
    by Young's inequality on the causal, truncated sequences ``Σ_{n≤N} y² ≤ Σ_{n≤N} x²`` for every
    ``N`` (tested by hypothesis): the filter plays no more energy than the decoder's ledger let
    through, and the ledger still bounds the output. Why it is here: with raw's two-tick round
    trip, the heavy HSI and the spring-contacted TO each reflect almost all of the wave, a
    quarter-wave resonator at fs/4 that rings at 250 Hz (docs/findings.md); the filter damps it.
    ``cutoff_hz = 0`` is no filter (the output is the input, to the bit).
    """

    def __init__(self, cutoff_hz: float, ts_s: float, channels: tuple[int, ...]) -> None:
        self.cutoff_hz = cutoff_hz
        self.alpha = filter_alpha(cutoff_hz, ts_s)
        self._state = np.zeros(channels)
        self._step = np.zeros(channels)

    def __call__(self, wave: FloatArray) -> FloatArray:
        """The filtered wave of this tick (the input itself when off). On the 1 kHz path, so in
        place: ``state + a·(wave − state)`` with the same operations, one array allocated (the
        copy returned, which the caller may keep)."""
        if self.cutoff_hz == 0.0:
            return wave
        np.subtract(wave, self._state, out=self._step)
        self._step *= self.alpha
        self._state += self._step
        out: FloatArray = self._state.copy()
        return out


class TickWaveFilter:
    """:class:`WaveFilter` on a tick's floats (the daemons' path, :mod:`hapnet.core.tick`):
    ``y = y + (x − y)·a`` per channel, the array filter's operations in its order, so the two
    agree to the bit. With ``cutoff_hz = 0`` the output is the input itself, of any shape."""

    def __init__(self, cutoff_hz: float, ts_s: float, dof: int) -> None:
        self.alpha = filter_alpha(cutoff_hz, ts_s)
        self.off = cutoff_hz == 0.0
        self._state = [0.0] * dof

    def __call__(self, wave: list[float] | FloatArray) -> list[float] | FloatArray:
        """The filtered wave of this tick (a new list; the input itself when off)."""
        if self.off:
            return wave
        a = self.alpha
        self._state = [s + (x - s) * a for s, x in zip(self._state, wave, strict=True)]
        return self._state


def incoming_wave(
    jitter: JitterBuffer[PlayResult], tick: int, channels: tuple[int, ...]
) -> tuple[FloatArray, PlayResult | None]:
    """The wave local ``tick`` plays, and the decoder's result (None, and a zero wave of shape
    ``channels``, before playout has started)."""
    result = jitter.play(tick)
    if result is None:
        return np.zeros(channels), None
    values: FloatArray = result.values[0]
    return values, result
