"""Closed-loop simulation speed against real time (prints numbers; not a test).

python bench/bench_simulate.py [--seconds 30]
"""

from __future__ import annotations

import argparse
import platform
import time

from hapnet.sim.loop import SimConfig, simulate

CASES = [("raw", 1, "rigid"), ("ids", 10, "medium"), ("eds", 10, "medium"), ("eds", 10, "free")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated time per run")
    args = parser.parse_args()
    print(
        f"# {platform.machine()}, Python {platform.python_version()}; "
        f"{args.seconds:g} s of simulated time per run, 1 DoF, 1 kHz"
    )
    print(f"{'codec':>6} {'k':>3} {'env':>7} {'wall s':>8} {'x real time':>12}")
    for codec, k, env in CASES:
        start = time.perf_counter()
        simulate(SimConfig(codec=codec, k=k, env=env, seconds=args.seconds))
        wall = time.perf_counter() - start
        print(f"{codec:>6} {k:>3} {env:>7} {wall:>8.2f} {args.seconds / wall:>12.1f}")


if __name__ == "__main__":
    main()
