"""The loop's timing on a busy machine (prints numbers; not a test): issue 14's benchmark.

python bench/bench_load.py [--seconds 10] [--codec eds --k 10] [--realtime auto] [--spin-us 0]

For each setup (``hapnet loopback``: both daemons in one process; ``processes``: operator and
teleoperator as two processes) and each condition (idle; beside two CPU-bound processes; under a
20,000/s flood of 60-byte garbage from a foreign port, at the operator's port, or split over
both of loopback's sockets), it runs the daemons and prints, per side: late frames, tick
lateness p50/p99/max, overruns (wake-ups more than a period late) and the ticks they skipped,
datagrams the kernel dropped on a full socket buffer, the CPU time per daemon process (over the
whole run, start-up included, and from :data:`SETTLE_S` after exec to its exit, the running
share) and its tick thread's CPU time per tick (waits, wakes, receives and ticks: the daemon's
own figure), and for processes how long the teleoperator took to exit after SIGTERM (it runs
until signalled), and beside each run's lateness a bare C SCHED_FIFO loop's in the same seconds
(``bench/cref.py``; built with ``cc``) with the ratio of the two, since this VM's wake-up noise
moves every absolute figure, and the load average as the row was printed. Then the per-tick cost
by stage on two pure endpoints on a virtual clock (thread CPU time): the endpoint's receive, its
tick without the device, and the device (plant) step. Everything it starts it stops; traffic
stays on 127.0.0.1.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # bench/ as a package

from bench.cref import Reference, build, ratio
from hapnet.core.codecs import get_codec
from hapnet.endpoint import Endpoint, EndpointConfig
from hapnet.keys import LOOPBACK_KEY, generate_key_file
from hapnet.plant import environment, make_intent
from hapnet.plant.tick import TickHsiArm, TickTeleoperator
from hapnet.sim.loop import SimConfig
from hapnet.sim.sides import SIM_SIDES

EXE = shutil.which("hapnet") or "hapnet"
FLOOD_PER_S = 20_000
MS = 1_000_000
SETTLE_S = 1.5
"""The running share of process CPU is counted from this long after exec: start-up (imports,
0.4-0.5 s of CPU on this VM, docs/timing.md) is a third of a 6 s run's CPU otherwise."""

_FLOOD = """
import os, socket, sys, time
targets = [("127.0.0.1", int(p)) for p in sys.argv[1].split(",")]
rate, seconds = int(sys.argv[2]), float(sys.argv[3])
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
start = time.monotonic(); n = 0; junk = [os.urandom(60) for _ in range(64)]
while time.monotonic() - start < seconds:
    due = int((time.monotonic() - start) * rate)
    while n < due:
        try:
            sock.sendto(junk[n % 64], targets[n % len(targets)])
        except OSError:
            pass
        n += 1
    time.sleep(0.0005)
print(n)
"""


@contextmanager
def hogs(count: int) -> Iterator[None]:
    """``count`` CPU-bound processes for the duration of the block."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def flood(ports: list[int], seconds: float) -> subprocess.Popen[str]:
    """A bounded garbage flood at ``ports`` (it stops by itself after ``seconds``)."""
    return subprocess.Popen(
        [sys.executable, "-c", _FLOOD, ",".join(map(str, ports)), str(FLOOD_PER_S), str(seconds)],
        stdout=subprocess.PIPE,
        text=True,
    )


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class CpuSampler(threading.Thread):
    """A process's user + system CPU seconds (``/proc/PID/stat``) every 50 ms until it exits
    (its last reading is the zombie's: everything it ran)."""

    def __init__(self, pid: int) -> None:
        super().__init__(daemon=True)
        self.path = Path(f"/proc/{pid}/stat")
        self.started = time.monotonic()
        self.samples: list[tuple[float, float]] = []
        self.start()

    def run(self) -> None:
        per_s = os.sysconf("SC_CLK_TCK")
        while True:
            try:
                fields = self.path.read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                return  # reaped
            # After the name: state (field 3), ..., utime and stime (fields 14 and 15).
            cpu_s = (int(fields[11]) + int(fields[12])) / per_s
            self.samples.append((time.monotonic(), cpu_s))
            if fields[0] in ("Z", "X"):
                return
            time.sleep(0.05)

    def running_share(self) -> float | None:
        """CPU seconds per second from :data:`SETTLE_S` after exec to the last reading."""
        self.join(timeout=5)
        after = [s for s in self.samples if s[0] >= self.started + SETTLE_S]
        if len(after) < 2 or after[-1][0] - after[0][0] < 1.0:
            return None
        (t0, c0), (t1, c1) = after[0], after[-1]
        return (c1 - c0) / (t1 - t0)


def finish(proc: subprocess.Popen[str]) -> tuple[dict[str, Any], float]:
    """The process's JSON summary and its CPU seconds (user + system)."""
    assert proc.stdout is not None
    out = proc.stdout.read()
    _, _, usage = os.wait4(proc.pid, 0)
    proc.returncode = 0
    return json.loads(out), usage.ru_utime + usage.ru_stime


def udp_ports(pid: int) -> list[int]:
    """The UDP ports a process has bound (loopback's two sockets)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except FileNotFoundError:  # closed while we looked (the process is starting)
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            ports.append(int(fields[1].split(":")[1], 16))
    return sorted(ports)


Row = tuple[str, dict[str, Any], float, float | None, float | None]
"""role, summary, CPU seconds, seconds from SIGTERM to exit (None: not signalled), the
process's running CPU share (:class:`CpuSampler`; None: the run was too short)."""


def _daemon_flags(args: argparse.Namespace) -> list[str]:
    return ["--codec", args.codec, "--k", str(args.k), "--realtime", args.realtime,
            "--spin-us", str(args.spin_us), "--json"]  # fmt: skip


def run_loopback(args: argparse.Namespace, condition: str) -> list[Row]:
    cmd = [EXE, "loopback", "--seconds", str(args.seconds), *_daemon_flags(args)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    sampler = CpuSampler(proc.pid)
    flooder = None
    if condition == "flood":
        deadline = time.monotonic() + 10
        while len(ports := udp_ports(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        flooder = flood(ports, args.seconds + 1)
    summaries, cpu = finish(proc)
    if flooder is not None:
        flooder.kill()
        flooder.wait()
    share = sampler.running_share()
    return [(role, summaries[role], cpu, None, share) for role in ("operator", "teleoperator")]


def run_processes(args: argparse.Namespace, condition: str, key: Path) -> list[Row]:
    to_port, op_port = free_port(), free_port()
    common = ["--key-file", str(key), *_daemon_flags(args)]
    to = subprocess.Popen(  # until SIGTERM: how long it takes to stop is measured
        [EXE, "teleoperator", "--listen", f"127.0.0.1:{to_port}", *common],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    to_sampler = CpuSampler(to.pid)
    time.sleep(0.5)
    op = subprocess.Popen(
        [EXE, "operator", "--listen", f"127.0.0.1:{op_port}", "--peer", f"127.0.0.1:{to_port}",
         "--seconds", str(args.seconds), *common],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    op_sampler = CpuSampler(op.pid)
    flooder = flood([op_port], args.seconds + 1) if condition == "flood" else None
    op_summary, op_cpu = finish(op)
    signalled = time.monotonic()
    to.send_signal(signal.SIGTERM)
    to_summary, to_cpu = finish(to)
    stopped_s = time.monotonic() - signalled
    if flooder is not None:
        flooder.kill()
        flooder.wait()
    return [
        ("operator", op_summary, op_cpu, None, op_sampler.running_share()),
        ("teleoperator", to_summary, to_cpu, stopped_s, to_sampler.running_share()),
    ]


HEADER = (
    "| setup | condition | side | late | lost | kernel drops | received | tick lateness µs "
    "p50 / p99 / max | C loop µs p50 / p99 / max | ratio p50 / p99 | overruns (skipped) | "
    "process CPU (whole run / running) | tick thread CPU µs per tick | rejected | "
    "SIGTERM → exit | load |"
)


def print_row(setup: str, condition: str, row: Row, c: dict[str, Any] | None) -> None:
    """One side's row, its lateness beside the C loop's of the same seconds (``c``)."""
    role, s, cpu, stopped_s, share = row
    rx = next(p for p in (s["command"], s["reflection"]) if p["direction"] == "rx")
    lat, over = s["tick_lateness_us"], s["overruns"]
    stop = "-" if stopped_s is None else f"{stopped_s * 1e3:.0f} ms"
    thread = s.get("tick_thread_cpu_us")
    thread_cpu = "-" if thread is None else f"{thread:.0f}"
    ref = "-" if c is None else f"{c['p50_us']:.0f} / {c['p99_us']:.0f} / {c['max_us']:.0f}"
    ratios = (
        "-" if c is None
        else f"{ratio(lat['p50'], c['p50_us'])} / {ratio(lat['p99'], c['p99_us'])}"
    )  # fmt: skip
    print(f"| {setup} | {condition} | {role} | {rx['late']} | {rx['lost']} | "
          f"{s['socket']['kernel_drops']} | {rx['received']} | "
          f"{lat['p50']:.0f} / {lat['p99']:.0f} / {lat['max']:.0f} | {ref} | {ratios} | "
          f"{over['count']} ({over['skipped_ticks']}) | {100 * cpu / s['seconds']:.0f} % / "
          f"{'-' if share is None else f'{100 * share:.0f} %'} | "
          f"{thread_cpu} | {rx['rejected']} | {stop} | {os.getloadavg()[0]:.2f} |")  # fmt: skip


class TimedDevice:
    """A device wrapper that adds up the thread CPU time of its steps."""

    def __init__(self, device: Any) -> None:
        self.device = device
        self.ns = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.device, name)

    def step(self, wave_in: Any) -> Any:
        start = time.thread_time_ns()
        out = self.device.step(wave_in)
        self.ns += time.thread_time_ns() - start
        return out

    def safe_step(self) -> Any:
        start = time.thread_time_ns()
        out = self.device.safe_step()
        self.ns += time.thread_time_ns() - start
        return out


def stage_costs(codec: str, k: int, dof: int, ticks: int) -> dict[str, float]:
    """µs of thread CPU time per datagram received and per side-tick, on two pure endpoints
    (2 ms link, no loss), the tick hot (back to back, no sleep between)."""
    env = environment("medium")
    rng = random.Random(0)
    op_addr, to_addr = ("127.0.0.1", 1), ("127.0.0.1", 2)

    def make(role: str, peer: tuple[str, int] | None) -> Endpoint:
        config = EndpointConfig(role=role, codec=codec, k=k, dof=dof)
        return Endpoint(config, LOOPBACK_KEY, rng.randbytes, peer=peer)

    op, to = make("operator", to_addr), make("teleoperator", None)
    # The sides the codec's path needs (an mm link renders and estimates), as the simulators
    # build them.
    config = SimConfig(codec=codec, k=k, dof=dof, env="medium")
    plants = (
        TickHsiArm(40.0, 1e-3, make_intent("probe", env.wall_m, dof, 0)),
        TickTeleoperator(40.0, 1e-3, env, (dof,)),
    )
    operator, teleoperator = SIM_SIDES[get_codec(codec).path](config, *plants, dof, True)
    hsi, robot = TimedDevice(operator), TimedDevice(teleoperator)
    in_flight: list[tuple[int, bytes, Endpoint, tuple[str, int]]] = []
    receive_ns = tick_ns = datagrams = 0
    for n in range(ticks):
        now = n * MS
        due = [f for f in in_flight if f[0] <= now]
        in_flight = [f for f in in_flight if f[0] > now]
        for _, data, target, source in due:
            start = time.thread_time_ns()
            target.receive_datagram(data, now, source)
            receive_ns += time.thread_time_ns() - start
            datagrams += 1
        for ep, device, peer, source in ((op, hsi, to, op_addr), (to, robot, op, to_addr)):
            start = time.thread_time_ns()
            ep.tick(now, device)
            tick_ns += time.thread_time_ns() - start
            in_flight += [(now + 2 * MS, d, peer, source) for d, _ in ep.datagrams_to_send()]
    sides = 2 * ticks
    device_ns = hsi.ns + robot.ns
    return {
        "receive per datagram": receive_ns / max(datagrams, 1) / 1e3,
        "receive per side-tick": receive_ns / sides / 1e3,
        "endpoint per side-tick (without device)": (tick_ns - device_ns) / sides / 1e3,
        "device step (plant) per side-tick": device_ns / sides / 1e3,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--codec", default="eds")
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--setups", default="loopback,processes")
    parser.add_argument("--conditions", default="idle,hogs,flood")
    parser.add_argument("--realtime", default="auto", choices=("auto", "on", "off"))
    parser.add_argument("--spin-us", type=int, default=0)
    parser.add_argument("--skip-stages", action="store_true", help="no per-tick cost table")
    args = parser.parse_args()
    print(f"# {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"{args.codec} k={args.k}, {args.seconds:g} s per run, --realtime {args.realtime} "
          f"--spin-us {args.spin_us}, load before: {os.getloadavg()[0]:.2f}")  # fmt: skip
    print(HEADER)
    print("|---|---|---|---:|---:|---:|---:|---|---|---|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        key = Path(tmp) / "bench.key"
        generate_key_file(key)
        binary = build(Path(tmp))
        for setup in args.setups.split(","):
            for condition in args.conditions.split(","):
                with hogs(2 if condition == "hogs" else 0):
                    # The C loop in the same seconds (and the same spin), beside the daemons.
                    reference = Reference(binary, args.seconds + 1.0, args.spin_us)
                    if setup == "loopback":
                        rows = run_loopback(args, condition)
                    else:
                        rows = run_processes(args, condition, key)
                    c = reference.result()
                for row in rows:
                    print_row(setup, condition, row, c)
                sys.stdout.flush()
                if rows:
                    realtime = rows[0][1].get("realtime", {})
                    print(f"<!-- {setup} {condition}: realtime {realtime} -->")
    if args.skip_stages:
        return
    print("\n# cost by stage, µs of thread CPU time (pure endpoints, hot, the lowest of 3 runs of")
    print(f"# 3 s: this VM's steal time only ever adds); load {os.getloadavg()[0]:.2f}")
    for codec, k in ((args.codec, args.k), ("ids", args.k), ("raw", 1)):
        for dof in (1, 6):
            runs = [stage_costs(codec, k, dof, 3_000) for _ in range(3)]
            costs = {name: min(run[name] for run in runs) for name in runs[0]}
            print(f"  {codec} k={k}, {dof} DoF: "
                  + ", ".join(f"{name} {us:.1f}" for name, us in costs.items()))  # fmt: skip


if __name__ == "__main__":
    main()
