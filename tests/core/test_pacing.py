"""The overload policy on a virtual clock: never a queue, never more than two periods behind,
and the sample timeline kept (every deadline that passed is run or skipped, exactly once)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hapnet.core.pacing import Pacer, TickPlan

MS = 1_000_000


def test_on_time_runs_one_tick_and_early_runs_none() -> None:
    pacer = Pacer(10 * MS, MS)
    assert pacer.plan(10 * MS - 1) == TickPlan(0, 0, 0, -1)
    assert pacer.plan(10 * MS + 300_000) == TickPlan(0, 1, 0, 300_000)
    assert pacer.plan(11 * MS + 999_999) == TickPlan(0, 1, 1, 999_999)
    assert pacer.overruns == 0 and pacer.next_deadline_ns == 12 * MS


def test_a_short_stall_is_caught_up_and_a_long_one_skipped() -> None:
    pacer = Pacer(0, MS)
    assert pacer.plan(0).run == 1
    caught = pacer.plan(2 * MS + 500_000)  # ticks 1 and 2 are due
    assert (caught.skip, caught.run, caught.first_tick, caught.overrun) == (0, 2, 1, True)
    skipped = pacer.plan(50 * MS + 1)  # ticks 3 to 50 due: run only the newest
    assert (skipped.skip, skipped.run, skipped.first_tick) == (47, 1, 3)
    assert skipped.late_ns == 47 * MS + 1
    assert (pacer.overruns, pacer.caught_up, pacer.skipped) == (2, 1, 47)
    assert pacer.next_tick == 51


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError):
        Pacer(0, 0)
    with pytest.raises(ValueError):
        Pacer(0, MS, max_behind=0)


@given(
    st.lists(st.integers(min_value=0, max_value=40 * MS), min_size=1, max_size=60),
    st.integers(min_value=1, max_value=4),
)
def test_every_deadline_is_run_or_skipped_once_and_never_queued(
    gaps_ns: list[int], max_behind: int
) -> None:
    pacer = Pacer(5 * MS, MS, max_behind)
    now = 5 * MS
    handled: list[int] = []
    skipped = caught_up = 0
    for gap in gaps_ns:
        now += gap
        plan = pacer.plan(now)
        due = max(0, (now - 5 * MS) // MS + 1) - plan.first_tick
        assert plan.skip + plan.run == due  # everything due now, nothing more
        assert plan.run <= max_behind  # never more than max_behind ticks back to back
        assert plan.run >= 1 or due == 0
        handled += range(plan.first_tick, plan.first_tick + plan.skip + plan.run)
        skipped += plan.skip
        caught_up += plan.run - 1 if plan.run else 0
        # After the plan nothing is due: the loop is never behind by a queue.
        assert pacer.next_deadline_ns > now
        if plan.run:  # the ticks run are the newest due
            assert pacer.deadline_ns(pacer.next_tick - 1) <= now
    assert handled == list(range(pacer.next_tick))  # the timeline: each tick exactly once
    assert (pacer.skipped, pacer.caught_up) == (skipped, caught_up)
