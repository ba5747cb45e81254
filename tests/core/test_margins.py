"""The lowest margins taken only where they can fall equal the lowest over every tick, at every
prefix, for any sequence that keeps each one's premise (hapnet.core.margins)."""

from __future__ import annotations

import math
from collections.abc import Callable

from hypothesis import given
from hypothesis import strategies as st

from hapnet.core.margins import LowestAfterChanges, LowestBeforeChanges

STEP = st.floats(0.0, 1e3, allow_nan=False)
"""A non-negative step: what a sample adds to E_in, or a play to the debit."""
JUMP = st.floats(-1e3, 1e3, allow_nan=False)
"""What a change does to the margin: anything (a frame's E_out, a claim's credit)."""


def now(margin: list[float]) -> Callable[[], list[float]]:
    """The margin as the tracker asks for it."""
    return lambda: margin


@given(
    start=st.lists(JUMP, min_size=1, max_size=3),
    events=st.lists(st.tuples(st.booleans(), st.lists(STEP, min_size=3, max_size=3), JUMP)),
)
def test_a_margin_that_rises_between_changes(
    start: list[float], events: list[tuple[bool, list[float], float]]
) -> None:
    """E_in − E_out: each tick adds ≥ 0; a change (a frame) moves it anywhere."""
    dof = len(start)
    margin, lowest = list(start), [math.inf] * dof
    tracker = LowestAfterChanges(dof)
    for change, steps, jump in events:
        margin = [m + s for m, s in zip(margin, steps, strict=False)]
        if change:
            margin = [m + jump for m in margin]
            tracker.changed()
        tracker.observe(now(margin))
        lowest = [min(low, m) for low, m in zip(lowest, margin, strict=True)]
        assert tracker.lowest == lowest


@given(
    start=st.lists(JUMP, min_size=1, max_size=3),
    events=st.lists(
        st.tuples(st.sampled_from(["play", "idle", "claim"]), st.lists(STEP, min_size=3), JUMP)
    ),
    reads=st.sets(st.integers(0, 60)),
)
def test_a_margin_that_falls_between_changes(
    start: list[float], events: list[tuple[str, list[float], float]], reads: set[int]
) -> None:
    """credit − debit: each play takes ≥ 0 (counted); a tick that did not play is not counted;
    a claim moves it anywhere. Read at any points: reading takes it, and changes nothing."""
    dof = len(start)
    margin, lowest = list(start), [math.inf] * dof
    tracker = LowestBeforeChanges(dof)
    for n, (kind, steps, jump) in enumerate(events):
        if kind == "claim":
            tracker.changing(now(margin))
            margin = [m + jump for m in margin]
        elif kind == "play":
            margin = [m - s for m, s in zip(margin, steps, strict=False)]
            tracker.observed()
            lowest = [min(low, m) for low, m in zip(lowest, margin, strict=True)]
        if n in reads:
            assert tracker.lowest(now(margin)) == lowest
    assert tracker.lowest(now(margin)) == lowest
