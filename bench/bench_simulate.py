"""Closed-loop simulation speed against real time, the fast simulator beside the faithful one
(two real endpoints, handshake, AEAD and wire); prints numbers, not a test. Each figure is the
thread CPU time of the best of ``--repeat`` runs (this process's own work: the machine's other
load only ever adds wall time), with the load average as the row was printed.

python bench/bench_simulate.py [--seconds 30] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from hapnet.sim.faithful import simulate_faithful
from hapnet.sim.loop import SimConfig, simulate

CASES = [("raw", 1, "rigid"), ("ids", 10, "medium"), ("eds", 10, "medium"), ("eds", 10, "free")]


def best_cpu_s(run: object, config: SimConfig, repeat: int) -> float:
    """The thread CPU time of the fastest of ``repeat`` runs (the machine's noise only ever
    adds)."""
    best = float("inf")
    for _ in range(repeat):
        start = time.thread_time()
        run(config)  # type: ignore[operator]
        best = min(best, time.thread_time() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated time per run")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case; the best is kept")
    args = parser.parse_args()
    print(
        f"# {platform.machine()}, Python {platform.python_version()}; "
        f"{args.seconds:g} s of simulated time per run, 1 DoF, 1 kHz, best of {args.repeat}; "
        "s: thread CPU per run"
    )
    print(
        f"{'codec':>6} {'k':>3} {'env':>7} {'fast s':>8} {'x real':>7} "
        f"{'faithful s':>11} {'x real':>7} {'ratio':>6} {'load':>5}"
    )
    for codec, k, env in CASES:
        config = SimConfig(codec=codec, k=k, env=env, seconds=args.seconds)
        fast = best_cpu_s(simulate, config, args.repeat)
        faithful = best_cpu_s(simulate_faithful, config, args.repeat)
        print(
            f"{codec:>6} {k:>3} {env:>7} {fast:>8.2f} {args.seconds / fast:>7.1f} "
            f"{faithful:>11.2f} {args.seconds / faithful:>7.1f} {faithful / fast:>6.2f} "
            f"{os.getloadavg()[0]:>5.2f}"
        )


if __name__ == "__main__":
    main()
