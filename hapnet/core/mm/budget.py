"""The byte budget of an ``mm`` path (DESIGN.md §10): raw's bytes per second divided by ``k``.

Raw sends one datagram per tick. A budgeted path may send, by tick ``n``, no more bytes than
raw's datagrams for ticks ``0 … n`` would take, divided by ``k``: a byte token bucket that starts
empty, refills each tick by a ``1/k`` share of raw's datagram for that tick, and holds at most
``burst_datagrams`` of this path's datagrams. So for every prefix of the session the bytes CR is
at least ``k``, and any window of ``W`` ticks carries at most ``burst + W·rate`` bytes: the
edsev codec's guarantee, counted in bytes with headers instead of in frames.

Sizes are the wire's own (``hapnet.wire.datagram_bytes``: IPv4 and UDP headers included,
timestamps at their widest); they are passed in as functions of the sample index, because
msgpack writes the index in one of five widths and raw's datagrams grow with it as ours do.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.errors import ConfigError

BURST_DATAGRAMS = 3
"""Bucket depth in this path's datagrams: room for a contact's first model updates in quick
succession (an onset and two refinements) after a quiet spell."""

SizeOf = Callable[[int], int]
"""Bytes on the wire of a datagram whose first sample is the argument."""


@dataclass(frozen=True, slots=True)
class Budget:
    """What one path may send: ``raw_bytes(n)/k`` per tick, ``burst_datagrams`` deep."""

    k: int
    raw_bytes: SizeOf
    """Raw's datagram for sample ``n`` (the reference: one per tick)."""
    path_bytes: SizeOf
    """This path's datagram for sample ``n``."""
    burst_datagrams: int = BURST_DATAGRAMS

    def __post_init__(self) -> None:
        if isinstance(self.k, bool) or not 1 <= int(self.k) <= 1_000_000:
            raise ConfigError("k", self.k, "an integer from 1 to 1000000 (the byte budget raw/k)")
        if not 1 <= self.burst_datagrams <= 1000:
            raise ConfigError("burst_datagrams", self.burst_datagrams, "1 to 1000")

    def rate_bytes(self, sample: int) -> float:
        """The tokens tick ``sample`` adds: a ``1/k`` share of raw's datagram for it."""
        return self.raw_bytes(sample) / self.k


class ByteBucket:
    """Byte tokens, one bucket per group of channels (``shape``): refilled each tick, spent by
    each datagram. Starts empty, so every prefix stays within the budget."""

    def __init__(self, budget: Budget, shape: tuple[int, ...]) -> None:
        self.budget = budget
        self.tokens: FloatArray = np.zeros(shape)

    def refill(self, sample: int) -> float:
        """Tick ``sample`` passes; returns this tick's datagram cost."""
        rate = self.budget.rate_bytes(sample)
        cost = float(self.budget.path_bytes(sample))
        np.minimum(self.tokens + rate, self.budget.burst_datagrams * cost, out=self.tokens)
        return cost

    def can_send(self, cost: float) -> FloatArray:
        """Per bucket, whether a datagram of ``cost`` bytes fits now (as 0/1 floats)."""
        return (self.tokens >= cost).astype(np.float64)

    def spend(self, cost: float, where: FloatArray) -> None:
        """Spend ``cost`` in the buckets where ``where`` is 1."""
        self.tokens -= cost * where
