"""Tick pacing under overload (pure): which deadlines to run now, and which to skip.

Tick ``n`` is due at ``t0 + n·period`` (absolute deadlines: lateness never accumulates into drift).
The first version posted one callback per deadline whatever the loop did, so a stalled daemon
queued seconds of ticks and ran them late, one after another: the peer saw frames seconds late,
RTT p99 7.5 s, and SIGTERM waited behind the queue. The policy here is never a queue:

- on time (the newest due deadline is the only one): run it;
- up to ``max_behind`` deadlines due (a tick that started more than a period late): run them back
  to back, *catching up*, so a short stall costs no sample;
- more due: *skip* all but the newest and run that one. The loop is then never more than
  ``max_behind`` periods behind.

Either way the sample timeline is kept: a skipped tick still advances the tick counter (the
endpoint's :meth:`~hapnet.endpoint.Endpoint.skip` sends a zero wave, no energy, for it), because a
daemon that merely ran fewer ticks would look to its peer like a clock running slow, a drift its
jitter buffer would take seconds to slip away. Each plan that catches up or skips is an overrun,
counted and reported by the endpoint as a ``TickOverrun`` event.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_BEHIND_TICKS = 2
"""Deadlines that may be caught up back to back: two periods, the issue's bound. Catching up a
longer stall would run the loop faster than real time for many periods (at ~0.1 ms per tick,
a 50 ms stall takes 5 ms to catch up, during which nothing is on time); skipping loses the
stall's samples once, which the peer's decoder covers as it covers loss (held, ledger-checked)."""


@dataclass(frozen=True, slots=True)
class TickPlan:
    """What to do at one wake-up."""

    skip: int
    """Ticks to skip first (their samples advance without running the device)."""
    run: int
    """Ticks to run now, back to back (0: the next deadline has not come; 1: on time)."""
    first_tick: int
    """The index of the first tick skipped or run."""
    late_ns: int
    """How late the oldest due deadline is (negative: time left before the next one)."""

    @property
    def overrun(self) -> bool:
        """More than one deadline was due: the loop had fallen a period or more behind."""
        return self.skip + self.run > 1


class Pacer:
    """Absolute deadlines from ``t0_ns`` and the overrun policy (no clock of its own)."""

    def __init__(self, t0_ns: int, period_ns: int, max_behind: int = MAX_BEHIND_TICKS) -> None:
        if period_ns <= 0 or max_behind < 1:
            raise ValueError("period_ns must be > 0 and max_behind >= 1")
        self.t0_ns = t0_ns
        self.period_ns = period_ns
        self.max_behind = max_behind
        self.next_tick = 0
        """The next tick to run or skip."""
        self.overruns = 0
        """Plans that found more than one deadline due."""
        self.caught_up = 0
        """Ticks run late, back to back, to catch up."""
        self.skipped = 0
        """Ticks skipped."""

    def deadline_ns(self, tick: int) -> int:
        """When ``tick`` is due."""
        return self.t0_ns + tick * self.period_ns

    @property
    def next_deadline_ns(self) -> int:
        """When the next tick is due."""
        return self.deadline_ns(self.next_tick)

    def plan(self, now_ns: int) -> TickPlan:
        """What to run at ``now_ns``; advances past every tick it returns (run or skipped)."""
        first = self.next_tick
        late = now_ns - self.deadline_ns(first)
        if late < 0:
            return TickPlan(0, 0, first, late)
        due = late // self.period_ns + 1
        if due <= self.max_behind:
            skip, run = 0, due
        else:
            skip, run = due - 1, 1
        if due > 1:
            self.overruns += 1
            self.skipped += skip
            self.caught_up += run - 1
        self.next_tick = first + due
        return TickPlan(skip, run, first, late)
