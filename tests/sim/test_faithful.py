"""The fast simulator runs the daemons' receive core: it equals two real endpoints on the wire.

``hapnet.sim.faithful`` runs the session (Noise handshake, AEAD, replay window) and the wire
format between two real Endpoints; ``hapnet.sim.loop`` runs the same receive core on frames. Held
equal: every trace to the bit, every path counter but the bytes, on an ideal link and on one that
jitters beyond the margin and loses (so late frames, holds and losses are exercised, not assumed).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hapnet.sim.faithful import simulate_faithful
from hapnet.sim.loop import SimConfig, SimRun, Traces, simulate

CASES = {
    "eds ideal": SimConfig(codec="eds", k=10, seconds=2.0, delay_ms=5.0),
    "raw ideal rigid": SimConfig(codec="raw", k=1, seconds=2.0, env="rigid"),
    "ids jitter and loss": SimConfig(
        codec="ids", k=10, seconds=2.0, delay_ms=20.0, jitter_ms=8.0, loss=0.05, seed=3,
        margin_ms=3.0,
    ),
    "raw wave filter medium": SimConfig(
        codec="raw", k=1, seconds=2.0, delay_ms=3.0, env="medium", wave_filter_hz=100.0,
    ),
    "eds jitter and loss soft": SimConfig(
        codec="eds", k=12, seconds=2.0, delay_ms=2.0, jitter_ms=6.0, loss=0.1, seed=1,
        margin_ms=2.0, env="soft",
    ),
    # Both simulators build their sides in hapnet.sim.sides: the device protocol's adapters.
    "eds sim-measured": SimConfig(codec="eds", k=10, seconds=1.0, device="sim-measured"),
    "ids sim-impedance jitter": SimConfig(
        codec="ids", k=10, seconds=1.0, delay_ms=4.0, jitter_ms=3.0, loss=0.05, margin_ms=1.0,
        seed=2, device="sim-impedance", env="rigid",
    ),
    "mm ideal": SimConfig(codec="mm", k=18, seconds=2.0, delay_ms=5.0),
}  # fmt: skip


def _counters(run: SimRun, path: str) -> dict[str, object]:
    report = dataclasses.asdict(getattr(run, path))
    del report["bytes_sent"]  # real sizes there, their upper bound here (below)
    return report


@pytest.mark.parametrize("name", list(CASES))
def test_fast_and_faithful_give_the_same_run(name: str) -> None:
    config = CASES[name]
    fast, faithful = simulate(config), simulate_faithful(config)
    for field in dataclasses.fields(Traces):
        a, b = getattr(fast.traces, field.name), getattr(faithful.traces, field.name)
        assert np.array_equal(a, b), f"{field.name} differs"
    for path in ("command", "reflection"):
        assert _counters(fast, path) == _counters(faithful, path), path
        # The fast simulator sizes datagrams with their timestamps at their widest.
        assert getattr(faithful, path).bytes_sent <= getattr(fast, path).bytes_sent
    if config.jitter_ms > 0:  # the impaired cases exercise what they claim to
        assert fast.command.late > 0 and fast.command.lost > 0
        assert fast.command.held_samples > 0
    assert fast.passive and faithful.passive


def test_faithful_counts_the_real_datagrams() -> None:
    run = simulate_faithful(CASES["eds ideal"])
    # One sealed DATA datagram per k samples on each path, 28 bytes of IPv4 and UDP each.
    assert run.command.frames == 2000 // 10
    assert run.command.bytes_sent > 28 * run.command.frames
