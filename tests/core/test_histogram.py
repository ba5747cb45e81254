"""The constant-memory histogram: quantiles within one bin of the exact order statistic."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.histogram import BINS_PER_DECADE, LogHistogram

STEP = 10 ** (1 / BINS_PER_DECADE)
"""One bin's ratio: a quantile is within this factor of the exact one."""


@settings(max_examples=300)
@given(
    values=st.lists(
        st.one_of(st.integers(-5, 10**12), st.floats(0, 1e13, allow_nan=False)), min_size=1
    ),
    q=st.sampled_from([0.5, 0.9, 0.99, 1.0]),
)
def test_a_quantile_is_within_one_bin_of_the_exact_order_statistic(
    values: list[float], q: float
) -> None:
    hist = LogHistogram().add_all(values)
    exact = sorted(values)[max(1, math.ceil(q * len(values))) - 1]
    got = hist.quantile_ns(q)
    assert got is not None
    assert min(values) <= got <= max(values), "clamped to what was seen"
    if exact >= 1 and exact < 10**12:
        assert exact / STEP <= got <= exact * STEP
    assert hist.percentiles()["max"] == max(values), "the maximum is exact"


def test_memory_does_not_grow_with_the_run() -> None:
    hist = LogHistogram()
    size = len(hist.counts)
    for n in range(200_000):
        hist.add(n * 37 % 5_000_000)
    assert len(hist.counts) == size == 1201 and hist.count == 200_000


def test_empty_and_single_value() -> None:
    assert LogHistogram().percentiles() == {"p50": None, "p99": None, "max": None}
    assert LogHistogram().add_all([123_456]).percentiles(1e3) == {
        "p50": 123.456,
        "p99": 123.456,
        "max": 123.456,
    }
