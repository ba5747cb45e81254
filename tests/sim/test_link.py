"""The simulated link: seeded, conserving, capped, ordered unless told to reorder."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.errors import ConfigError
from hapnet.sim.link import Link, LinkConfig

MS = 1_000_000


def run_link(
    config: LinkConfig, seed: int, count: int, period_ns: int, size: int
) -> tuple[Link[int], list[tuple[int, int]]]:
    link: Link[int] = Link(config, seed=seed)
    arrivals: list[tuple[int, int]] = []
    for i in range(count):
        now = i * period_ns
        link.send(now, i, size)
        arrivals += [(now, item) for item in link.deliver(now)]
    arrivals += [(10**15, item) for item in link.deliver(10**15)]
    return link, arrivals


configs = st.builds(
    LinkConfig,
    delay_ns=st.integers(0, 50 * MS),
    jitter_ns=st.integers(0, 20 * MS),
    jitter_distribution=st.sampled_from(["uniform", "normal"]),
    loss=st.floats(0, 0.5),
    loss_burst=st.sampled_from([1.0, 3.0]),
    duplicate=st.floats(0, 0.3),
    reorder=st.floats(0, 0.3),
    rate_bps=st.sampled_from([0.0, 50e3, 200e3, 1e6]),
    queue_limit_bytes=st.integers(100, 20_000),
)


@settings(max_examples=100)
@given(config=configs, seed=st.integers(0, 1000))
def test_counts_are_conserved_and_runs_reproducible(config: LinkConfig, seed: int) -> None:
    link, arrivals = run_link(config, seed, 400, MS, 100)
    s = link.stats
    assert s.sent == 400
    assert s.delivered == len(arrivals) == s.sent - s.lost - s.overflowed + s.duplicated
    _, again = run_link(config, seed, 400, MS, 100)
    assert again == arrivals


@settings(max_examples=60)
@given(delay=st.integers(0, 30 * MS), jitter=st.integers(0, 20 * MS), seed=st.integers(0, 99))
def test_fifo_keeps_order_and_never_arrives_early(delay: int, jitter: int, seed: int) -> None:
    _, arrivals = run_link(LinkConfig(delay_ns=delay, jitter_ns=jitter), seed, 300, MS, 80)
    items = [item for _, item in arrivals]
    assert items == sorted(items) == list(range(300))
    assert all(at >= item * MS + delay for at, item in arrivals)


def test_reordering_happens_when_asked() -> None:
    _, arrivals = run_link(LinkConfig(reorder=0.2, reorder_ns=5 * MS), 3, 300, MS, 80)
    items = [item for _, item in arrivals]
    assert items != sorted(items)


@pytest.mark.parametrize("rate_bps", [100e3, 200e3, 800e3])
def test_bandwidth_cap_holds_in_every_window(rate_bps: float) -> None:
    size = 100
    link: Link[int] = Link(LinkConfig(rate_bps=rate_bps, queue_limit_bytes=2000), seed=0)
    times: list[int] = []
    for i in range(4000):  # 1 kHz of 100-byte datagrams for 3 s (800 kbit/s), then drain
        now = i * MS
        if i < 3000:
            link.send(now, i, size)
        times += [now] * len(link.deliver(now))
    assert link.next_arrival_ns() is None
    arrived = np.array(times)
    window_ns = 100 * MS
    allowed = rate_bps * window_ns / 1e9 / 8 + 2 * size  # one datagram of slack at each edge
    for start in range(0, 4000 * MS, 10 * MS):
        in_window = np.count_nonzero((arrived >= start) & (arrived < start + window_ns))
        assert in_window * size <= allowed
    if rate_bps < 800e3:
        assert link.stats.overflowed > 0


def test_loss_rate_is_near_its_probability() -> None:
    link, _ = run_link(LinkConfig(loss=0.2), 7, 20_000, MS, 50)
    assert abs(link.stats.lost / 20_000 - 0.2) < 0.02


@pytest.mark.parametrize(("loss", "burst"), [(0.05, 4.0), (0.2, 10.0), (0.01, 2.0)])
def test_bursty_loss_has_the_asked_rate_and_burst_length(loss: float, burst: float) -> None:
    link = Link[int](LinkConfig(loss=loss, loss_burst=burst), seed=3)
    lost = []
    for i in range(100_000):
        before = link.stats.lost
        link.send(i * MS, i, 100)
        lost.append(link.stats.lost > before)
    runs = [len(r) for r in "".join("x" if x else "." for x in lost).split(".") if r]
    assert abs(sum(lost) / len(lost) - loss) < 0.25 * loss
    assert abs(sum(runs) / len(runs) - burst) < 0.25 * burst


@pytest.mark.parametrize("distribution", ["uniform", "normal"])
def test_jitter_stays_in_its_range_and_centres_on_half(distribution: str) -> None:
    config = LinkConfig(delay_ns=10 * MS, jitter_ns=8 * MS, jitter_distribution=distribution)
    link = Link[int](config, seed=1)
    draws = [link._jitter_ns() for _ in range(20_000)]
    assert min(draws) >= 0 and max(draws) <= 8 * MS
    assert abs(sum(draws) / len(draws) - 4 * MS) < 0.05 * MS


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"loss": 1.5}, "link.loss"),
        ({"delay_ns": -1}, "link.delay_ns"),
        ({"rate_bps": -5.0}, "link.rate_bps"),
        ({"jitter_distribution": "pareto"}, "link.jitter_distribution"),
        ({"loss_burst": 0.5}, "link.loss_burst"),
        ({"loss": 1.0, "loss_burst": 3.0}, "link.loss"),
    ],
)
def test_bad_link_config_names_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{field} = "):
        LinkConfig(**kwargs)  # type: ignore[arg-type]
