"""What one 1 kHz tick of mm costs a daemon, against eDS: each side's device step, encoder push and
decoder play, for one DoF, timed over many ticks (no sockets; the cost the tick thread pays
beside the wire and the log).

``python bench/bench_mm_tick.py [--ticks 20000]`` prints µs of thread CPU per tick (both sides'
tick), median and p99 of batches of 100 ticks, per codec, with the load average.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from hapnet.sim.faithful import handshake, pair_for, run_pair
from hapnet.sim.loop import SimConfig


def per_tick_us(codec: str, k: int, ticks: int) -> tuple[float, float]:
    pair = pair_for(SimConfig(codec=codec, k=k, env="medium", seconds=1))
    handshake(pair)
    run_pair(pair, 500)  # sessions up, playout running
    batch, tick = 100, 500
    samples = []
    for _ in range(ticks // batch):
        start = time.thread_time_ns()
        run_pair(pair, batch, start_tick=tick)
        samples.append((time.thread_time_ns() - start) / batch / 1e3)
        tick += batch
    return float(np.median(samples)), float(np.percentile(samples, 99))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=20_000)
    args = parser.parse_args()
    print("both sides, one tick each, through two real endpoints (wire and AEAD included):")
    for codec, k in (("eds", 10), ("mm", 18), ("mm", 40)):
        median, p99 = per_tick_us(codec, k, args.ticks)
        print(
            f"  {codec:>4} k {k:>3}: {median:7.1f} µs of thread CPU per tick (median), "
            f"p99 {p99:7.1f} µs; load average {os.getloadavg()[0]:.2f}"
        )


if __name__ == "__main__":
    main()
