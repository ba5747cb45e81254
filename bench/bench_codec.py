"""Batch codec throughput in samples/s (prints numbers; not a test).

Runs each codec over a long seeded signal with ``run_codec`` (encoder, ideal channel, ledger-checked
decoder, energy accounting) and reports the best of several repeats, so the figure is the
machine's capability rather than a scheduling accident.

    python bench/bench_codec.py [--seconds 60] [--dof 1] [--repeat 5]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from hapnet.core.offline import run_codec

CASES = [("raw", 1), ("ids", 1), ("ids", 10), ("ids", 100), ("eds", 1), ("eds", 10), ("eds", 100)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=60.0, help="signal length at 1 kHz")
    parser.add_argument("--dof", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    n = int(args.seconds * 1000)
    x = np.random.default_rng(0).standard_normal((n, args.dof))
    print(
        f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}; {n} samples × {args.dof} DoF, best of {args.repeat}"
    )
    print(f"{'codec':>6} {'k':>4} {'samples/s':>12} {'x real time':>12}")
    for codec, k in CASES:
        best = float("inf")
        for _ in range(args.repeat):
            start = time.perf_counter()
            run_codec(codec, x, k)
            best = min(best, time.perf_counter() - start)
        rate = n / best
        print(f"{codec:>6} {k:>4} {rate:>12.3g} {rate / 1000:>12.1f}")


if __name__ == "__main__":
    main()
