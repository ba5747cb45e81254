"""A pure, seeded model of one direction of a network path (integer nanoseconds throughout).

Per datagram, in this order:

1. **loss**: dropped with probability ``loss``: independent (Bernoulli) when ``loss_burst`` is 1,
   else bursty by the Gilbert model, a two-state chain whose bad state loses everything, with the
   long-run rate ``loss`` and mean burst length ``loss_burst`` datagrams (good→bad with
   probability ``loss/(loss_burst·(1−loss))``, bad→good with ``1/loss_burst``);
2. **bandwidth cap**: if ``rate_bps > 0`` the datagram is serialized at that rate behind the ones
   already queued; if the queue already holds ``queue_limit_bytes`` it is tail-dropped (counted as
   an overflow, as a router's drop-tail queue would);
3. **delay**: it arrives ``delay_ns`` plus a jitter draw after it leaves the queue; jitter lies in
   ``[0, jitter_ns]``: ``uniform``, or ``normal`` centred at ``jitter_ns/2`` with σ =
   ``jitter_ns/6``, clipped to the range (so "D ± J" is ``delay D−J``, ``jitter 2J``);
4. **reordering**: with probability ``reorder`` it is held an extra ``reorder_ns`` (later ones
   overtake it); without that, and with ``fifo`` (the default), arrivals keep the send order;
5. **duplication**: with probability ``duplicate`` a second copy follows with its own jitter.

Randomness comes from a ``numpy.random.Generator`` seeded at construction, so a run is exactly
reproducible. :meth:`Link.send` takes the send time; :meth:`Link.deliver` returns what has arrived
by a given time, in arrival order.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

from hapnet.errors import ConfigError

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """Impairments of one direction."""

    delay_ns: int = 0
    """Constant one-way delay."""
    jitter_ns: int = 0
    """Jitter range: every draw lies in ``[0, jitter_ns]``."""
    jitter_distribution: str = "uniform"
    """``uniform`` or ``normal``."""
    loss: float = 0.0
    """Probability of losing a datagram (the long-run rate)."""
    loss_burst: float = 1.0
    """Mean length of a loss burst in datagrams (1: independent losses)."""
    duplicate: float = 0.0
    """Probability of delivering a datagram twice."""
    reorder: float = 0.0
    """Probability of holding a datagram back by ``reorder_ns`` so later ones overtake it."""
    reorder_ns: int = 5_000_000
    rate_bps: float = 0.0
    """Bandwidth cap in bits per second (0: none)."""
    queue_limit_bytes: int = 64_000
    """Bytes the cap's queue holds before it tail-drops."""
    fifo: bool = True
    """Keep send order apart from deliberate reordering (jitter alone does not reorder)."""

    def __post_init__(self) -> None:
        for name in ("delay_ns", "jitter_ns", "reorder_ns"):
            value = getattr(self, name)
            if not 0 <= value <= 60_000_000_000:
                raise ConfigError(f"link.{name}", value, "0 to 60 s in ns")
        for name in ("loss", "duplicate", "reorder"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ConfigError(f"link.{name}", value, "a probability from 0 to 1")
        if not (math.isfinite(self.loss_burst) and 1.0 <= self.loss_burst <= 1e6):
            raise ConfigError("link.loss_burst", self.loss_burst, "1 (independent) to 1e6")
        if self.loss_burst > 1 and self.loss >= 1:
            raise ConfigError("link.loss", self.loss, "below 1 when losses are bursty")
        if self.jitter_distribution not in ("uniform", "normal"):
            raise ConfigError(
                "link.jitter_distribution", self.jitter_distribution, "uniform or normal"
            )
        if not (math.isfinite(self.rate_bps) and self.rate_bps >= 0):
            raise ConfigError("link.rate_bps", self.rate_bps, ">= 0 bits/s (0: no cap)")
        if not 0 < self.queue_limit_bytes <= 1 << 30:
            raise ConfigError("link.queue_limit_bytes", self.queue_limit_bytes, "1 to 2**30")


@dataclass(slots=True)
class LinkStats:
    """Counters of one direction."""

    sent: int = 0
    delivered: int = 0
    lost: int = 0
    overflowed: int = 0
    duplicated: int = 0
    reordered: int = 0
    bytes_sent: int = 0
    bytes_delivered: int = 0


@dataclass(slots=True)
class Link(Generic[T]):
    """One direction of a simulated path carrying items of type ``T``."""

    config: LinkConfig
    seed: int = 0
    stats: LinkStats = field(default_factory=LinkStats)
    _rng: np.random.Generator = field(init=False)
    _queue_free_ns: int = field(init=False, default=0)
    _queued: list[tuple[int, int]] = field(init=False)
    _in_flight: list[tuple[int, int, T, int]] = field(init=False)
    _last_arrival_ns: int = field(init=False, default=0)
    _order: int = field(init=False, default=0)
    _in_burst: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._queued = []
        self._in_flight = []

    def _jitter_ns(self) -> int:
        c = self.config
        if c.jitter_ns == 0:
            return 0
        if c.jitter_distribution == "uniform":
            return int(self._rng.integers(0, c.jitter_ns + 1))
        draw = self._rng.normal(c.jitter_ns / 2.0, c.jitter_ns / 6.0)
        return int(min(c.jitter_ns, max(0, round(draw))))

    def _lost(self) -> bool:
        c = self.config
        if not c.loss:
            return False
        if c.loss_burst == 1:
            return bool(self._rng.random() < c.loss)
        if self._in_burst:
            self._in_burst = bool(self._rng.random() >= 1.0 / c.loss_burst)
        else:
            self._in_burst = bool(self._rng.random() < c.loss / (c.loss_burst * (1.0 - c.loss)))
        return self._in_burst

    def _queue_departure_ns(self, now_ns: int, size_bytes: int) -> int | None:
        """When the datagram leaves the cap's queue, or None if the queue is full."""
        rate = self.config.rate_bps
        if rate == 0:
            return now_ns
        # Forget datagrams that have left the queue by now.
        self._queued = [(end, size) for end, size in self._queued if end > now_ns]
        backlog = sum(size for _, size in self._queued)
        if backlog + size_bytes > self.config.queue_limit_bytes:
            return None
        start = max(now_ns, self._queue_free_ns)
        end = start + math.ceil(size_bytes * 8 * 1e9 / rate)
        self._queue_free_ns = end
        self._queued.append((end, size_bytes))
        return end

    def send(self, now_ns: int, item: T, size_bytes: int) -> None:
        """Offer ``item`` (``size_bytes`` on the wire) to the link at ``now_ns``."""
        c = self.config
        self.stats.sent += 1
        self.stats.bytes_sent += size_bytes
        if self._lost():
            self.stats.lost += 1
            return
        departure = self._queue_departure_ns(now_ns, size_bytes)
        if departure is None:
            self.stats.overflowed += 1
            return
        copies = 2 if c.duplicate and self._rng.random() < c.duplicate else 1
        self.stats.duplicated += copies - 1
        for _ in range(copies):
            arrival = departure + c.delay_ns + self._jitter_ns()
            if c.reorder and self._rng.random() < c.reorder:
                arrival += c.reorder_ns
                self.stats.reordered += 1
            elif c.fifo:
                arrival = max(arrival, self._last_arrival_ns)
                self._last_arrival_ns = arrival
            self._order += 1
            heapq.heappush(self._in_flight, (arrival, self._order, item, size_bytes))

    def deliver(self, now_ns: int) -> list[T]:
        """Everything that has arrived by ``now_ns``, in arrival order."""
        out: list[T] = []
        while self._in_flight and self._in_flight[0][0] <= now_ns:
            _, _, item, size = heapq.heappop(self._in_flight)
            self.stats.delivered += 1
            self.stats.bytes_delivered += size
            out.append(item)
        return out

    def next_arrival_ns(self) -> int | None:
        """When the next datagram arrives, if any is in flight (a timer for event loops)."""
        return self._in_flight[0][0] if self._in_flight else None
