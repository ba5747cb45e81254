"""What ``hapnet.Link`` costs a device SDK's servo callback: the warm-up (construct, ``open()``,
the first ``step()``) and each ``step()`` at 1 kHz, as thread CPU and wall time per call, beside
a C SCHED_FIFO loop sleeping to the same deadlines (bench/cref.py) and with the load average.

Both sides run in this process on 127.0.0.1 (the toy devices of docs/examples), stepped by one
stand-in servo thread to absolute deadlines, as docs/examples/servo_link.py does; the figures are
the operator's ``step()`` (one side's tick: receive, tick, send). Not a test.

python bench/bench_link.py [--seconds 10] [--codec eds] [--k 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # bench/ and docs/ as packages

from bench.cref import Reference, build, ratio
from docs.examples import spring_devices
from hapnet import Link
from hapnet.keys import LOOPBACK_KEY


def _us(values: list[int], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--codec", default="eds")
    parser.add_argument("--k", type=int, default=10)
    args = parser.parse_args()
    options = {"codec": args.codec, "k": args.k}
    period_ns = 1_000_000

    wall0, cpu0 = time.perf_counter_ns(), time.thread_time_ns()
    operator = Link("operator", spring_devices.hand(1, 1e-3), LOOPBACK_KEY, **options)
    teleoperator = Link("teleoperator", spring_devices.robot(1, 1e-3), LOOPBACK_KEY, **options)
    built_wall, built_cpu = time.perf_counter_ns() - wall0, time.thread_time_ns() - cpu0
    wall0, cpu0 = time.perf_counter_ns(), time.thread_time_ns()
    operator.open()
    teleoperator.open()
    open_wall, open_cpu = time.perf_counter_ns() - wall0, time.thread_time_ns() - cpu0
    assert teleoperator.service is not None
    operator.set_peer(teleoperator.service.listen)
    wall0, cpu0 = time.perf_counter_ns(), time.thread_time_ns()
    operator.step()
    first_wall, first_cpu = time.perf_counter_ns() - wall0, time.thread_time_ns() - cpu0
    teleoperator.step()

    step_cpu: list[int] = []
    step_wall: list[int] = []
    late: list[int] = []

    def servo() -> None:
        start = time.monotonic_ns() + period_ns
        for n in range(round(args.seconds * 1e9 / period_ns)):
            deadline = start + n * period_ns
            delay = deadline - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay / 1e9)
            now = time.monotonic_ns()
            late.append(now - deadline)
            c, w = time.thread_time_ns(), time.perf_counter_ns()
            operator.step(now)
            step_cpu.append(time.thread_time_ns() - c)
            step_wall.append(time.perf_counter_ns() - w)
            teleoperator.step(now)

    with tempfile.TemporaryDirectory() as tmp:
        reference = Reference(build(Path(tmp)), args.seconds)
        thread = threading.Thread(target=servo, name="servo")
        thread.start()
        thread.join()
        c_loop = reference.result()
    operator.close()
    teleoperator.close()
    load = os.getloadavg()
    summary = operator.summary
    assert summary is not None
    print(f"# {args.codec} k={args.k}, 1 DoF, no log, {args.seconds:g} s; load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")  # fmt: skip
    print(f"warm-up: Link() both sides {built_wall / 1e6:.1f} ms wall ({built_cpu / 1e6:.1f} ms "
          f"CPU); open() both {open_wall / 1e6:.1f} ms wall ({open_cpu / 1e6:.1f} ms CPU); "
          f"first step() {first_wall / 1e6:.2f} ms wall "
          f"({first_cpu / 1e6:.2f} ms CPU)")  # fmt: skip
    print(f"step() per call (operator side's tick), thread CPU: p50 {_us(step_cpu, 50):.0f} µs, "
          f"p99 {_us(step_cpu, 99):.0f} µs; wall: p50 {_us(step_wall, 50):.0f} µs, "
          f"p99 {_us(step_wall, 99):.0f} µs, max {max(step_wall) / 1e3:.0f} µs")  # fmt: skip
    p50, p99 = _us(late, 50), _us(late, 99)
    ref50 = c_loop["p50_us"] if c_loop else None
    ref99 = c_loop["p99_us"] if c_loop else None
    print(f"servo thread's wake lateness: p50 {p50:.0f} µs ({ratio(p50, ref50)} the C loop's "
          f"{ref50}), p99 {p99:.0f} µs ({ratio(p99, ref99)} its {ref99})")  # fmt: skip
    print(f"link: {summary.tx.sent} sent, {summary.rx.received} received, {summary.rx.late} late")


if __name__ == "__main__":
    main()
