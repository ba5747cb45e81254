"""What a flood costs the link (prints a table; not a test).

python bench/bench_flood.py [--seconds 5] [--rates 20000,100000] [--log]

Real daemon processes on loopback (eDS k = 10, ``--realtime auto``: SCHED_FIFO where root may),
and a C flooder (``bench/flood.c``, built here with ``cc``: Python cannot send 100k/s on this
machine) aimed at the teleoperator's listening port. Three kinds of flood:

- ``random``: 60 random bytes a datagram (refused by the wire's first check);
- ``hellos``: captured authentic HELLOs, all distinct (``--hellos``, 60,000 by default), made
  with the link's own key and parameters and stamped 30 s ago: inside the 2-minute window, so
  each is new to the teleoperator and must be refused by its budgets, not by its age;
- ``hosts``: the same HELLOs from ``--sources`` source addresses in turn (1,024 by default,
  127.1.x.y: every one local here), as a flood that spoofs many hosts looks to the receiver:
  each address has a full bucket, so only the tick's budget and the cookie reply stop it;
- ``data``: forged DATA with the live session's direction id (sniffed off the loopback interface
  from the operator's own datagrams, root only): sequence numbers ahead of the window's, tags
  that do not verify, so each costs an AEAD attempt.

For each kind and rate, one run with a session up: ``--seconds`` idle, then ``--seconds`` of
flood. Printed per run: valid command frames lost (sequence numbers of the session that never
arrived; not the last few still in flight at the stop) and late at the teleoperator,
reflection frames lost and late at the operator, the teleoperator's
tick-thread CPU (ms per second of thread time, /proc, idle phase and flood phase apart), its
tick lateness p99 (whole run: the summary), the kernel's drops on its sockets, and with
``--log`` the log writer's dropped records and the tick lateness p99 of the run's idle phase and
of its flood phase apart (from the teleoperator's log: the goal's measure). A run without a
flood comes first: its lateness p99 is the reference the flooded runs' whole-run p99 is divided
by. Then the start case: a teleoperator started
inside a flood of old HELLOs, and the time from the operator's "listening" line (its first HELLO
follows at once) to the teleoperator's "link both_ways".

The load average is printed with every row; this VM's own noise moves every absolute figure.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_roam import Watched
from hapnet.keys import generate_key_file, load_key_file
from hapnet.record.reader import read_log
from hapnet.wire import VERSION, MessageType
from tests.captures import captured_hellos

EXE = [sys.executable, "-m", "hapnet.cli.main"]
K = 10
SOURCE = Path(__file__).with_name("flood.c")


def build_flooder(directory: Path) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SystemExit("bench_flood needs a C compiler (cc) for its flooder")
    binary = directory / "flood"
    subprocess.run([cc, "-O2", "-o", str(binary), str(SOURCE)], check=True)
    return binary


def write_datagrams(path: Path, datagrams: list[bytes]) -> Path:
    with path.open("wb") as f:
        for data in datagrams:
            f.write(struct.pack(">H", len(data)) + data)
    return path


STARTED: list[subprocess.Popen[str]] = []
"""Every process the bench started: any still running at its end is killed (a case that fails
must not leave SCHED_FIFO daemons running beside whatever runs next)."""


class Daemon(Watched):
    """A daemon (stderr lines read and timed by bench_roam's :class:`Watched`)."""

    def __init__(self, role: str, key_file: Path, *args: str) -> None:
        proc = subprocess.Popen(
            [*EXE, role, "--key-file", str(key_file), "--json", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        STARTED.append(proc)
        super().__init__(proc)

    def tick_cpu_s(self) -> float:
        """CPU seconds of the tick thread (``hapnet-tick``) so far."""
        tick = os.sysconf("SC_CLK_TCK")
        for task in Path(f"/proc/{self.proc.pid}/task").iterdir():
            try:
                if (task / "comm").read_text().strip() == "hapnet-tick":
                    fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
                    return (int(fields[11]) + int(fields[12])) / tick
            except OSError:
                continue
        return 0.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def sniff_data(port: int, timeout_s: float = 5.0) -> bytes | None:
    """One DATA datagram sent to ``port`` on the loopback interface (root: AF_PACKET)."""
    try:
        raw = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(0x0800))
    except (PermissionError, AttributeError):
        return None
    with raw:
        raw.bind(("lo", 0))
        raw.settimeout(timeout_s)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            frame = raw.recv(65_535)
            ip = frame[14:]
            if len(ip) < 28 or ip[9] != 17:
                continue
            udp = ip[(ip[0] & 15) * 4 :]
            if struct.unpack(">H", udp[2:4])[0] != port:
                continue
            payload = udp[8:]
            if len(payload) > 2 and payload[0] == VERSION and payload[1] == MessageType.DATA:
                return bytes(payload)
    return None


def forged_data(captured: bytes, count: int = 4096) -> list[bytes]:
    """Copies of a live DATA datagram: its direction id, sequence numbers ahead of it (inside
    the replay window's jump limit), random tags: each one an AEAD attempt."""
    seq = struct.unpack(">Q", captured[6:14])[0]
    out = []
    for n in range(count):
        body = bytearray(captured)
        body[6:14] = struct.pack(">Q", seq + 1_000 + n)
        body[-16:] = os.urandom(16)
        out.append(bytes(body))
    return out


def loadavg() -> str:
    return Path("/proc/loadavg").read_text().split()[0]


def phase_p99_us(log: Path, walls: tuple[int, int, int]) -> tuple[float, float]:
    """The teleoperator's tick lateness p99 in the idle phase and in the flood phase of one run,
    from its log's per-tick ``tick_lateness_ns`` (the goal's measure: the same run's idle phase)."""
    data = read_log(log)
    times = data.signals.times()
    lateness = data.signals.array("tick_lateness_ns")
    idle = lateness[(times >= walls[0]) & (times < walls[1])]
    flood = lateness[(times >= walls[1]) & (times < walls[2])]
    return float(np.percentile(idle, 99)) / 1e3, float(np.percentile(flood, 99)) / 1e3


def paths(side: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(tx, rx) of a side's summary."""
    a, b = side["command"], side["reflection"]
    return (a, b) if a["direction"] == "tx" else (b, a)


def run(
    args: argparse.Namespace, key_file: Path, flooder: Path, kind: str, rate: int, work: Path
) -> dict[str, Any]:
    port = free_port()

    def log_args(role: str) -> list[str]:
        return ["--log", str(work / f"{kind}-{rate}-{role}.mcap")] if args.log else []

    to = Daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}", *log_args("to"))
    to.wait("listening on")
    op = Daemon("operator", key_file, "--peer", f"127.0.0.1:{port}", *log_args("op"))
    to.wait("link both_ways")
    payload = "-"
    if kind in ("hellos", "hosts"):
        payload = str(work / "hellos.bin")
    elif kind == "data":
        captured = sniff_data(port)
        if captured is None:
            op.stop(), to.stop()
            return {"kind": kind, "rate": rate, "skipped": "needs root (AF_PACKET) to sniff"}
        payload = str(write_datagrams(work / "data.bin", forged_data(captured)))
    cpu0, t0, wall0 = to.tick_cpu_s(), time.monotonic(), time.time_ns()
    time.sleep(args.seconds)
    cpu1, t1, wall1 = to.tick_cpu_s(), time.monotonic(), time.time_ns()
    sent = None
    if rate:
        sources = str(args.sources if kind == "hosts" else 0)
        done = subprocess.run(
            [str(flooder), "127.0.0.1", str(port), str(rate), str(args.seconds), payload, sources],
            capture_output=True,
            text=True,
            check=True,
        )
        sent = int(done.stdout)
    else:
        time.sleep(args.seconds)
    cpu2, t2, wall2 = to.tick_cpu_s(), time.monotonic(), time.time_ns()
    load = loadavg()
    op_summary = op.stop()
    to_summary = to.stop()
    op_rx = paths(op_summary)[1]
    to_rx = paths(to_summary)[1]
    return {
        "kind": kind,
        "rate": rate,
        "flood_sent": sent,
        "cmd_lost": to_rx["lost"],  # sequence numbers that never arrived (not the in-flight)
        "cmd_late": to_rx["late"],
        "refl_lost": op_rx["lost"],
        "refl_late": op_rx["late"],
        "cpu_idle_ms_per_s": 1e3 * (cpu1 - cpu0) / (t1 - t0),
        "cpu_flood_ms_per_s": 1e3 * (cpu2 - cpu1) / (t2 - t1),
        "p99_us": to_summary["tick_lateness_us"]["p99"],
        "phases_p99_us": (
            phase_p99_us(work / f"{kind}-{rate}-to.mcap", (wall0, wall1, wall2))
            if args.log
            else None
        ),
        "kernel_drops": to_summary["socket"]["kernel_drops"],
        "peer_sockets": to_summary["socket"].get("peer_sockets"),
        "rejected": to_rx["rejected"],
        "log_dropped": (to_summary.get("log") or {}).get("dropped"),
        "load": load,
    }


def start_inside_a_flood(
    args: argparse.Namespace, key_file: Path, flooder: Path, rate: int, work: Path, sources: int
) -> dict[str, Any]:
    """A teleoperator started inside a flood of old HELLOs (from ``sources`` addresses, 0: one);
    how soon it serves the real operator."""
    port = free_port()
    to = Daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}")
    to.wait("listening on")
    flood = subprocess.Popen(
        [
            str(flooder),
            "127.0.0.1",
            str(port),
            str(rate),
            str(args.seconds + 10),
            str(work / "hellos.bin"),
            str(sources),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    STARTED.append(flood)
    time.sleep(2.0)
    op = Daemon("operator", key_file, "--peer", f"127.0.0.1:{port}")
    first_hello = op.wait("listening on")
    try:
        both = to.wait("link both_ways", timeout_s=args.seconds + 8)
    except RuntimeError:  # never within the flood's time: said as such, not raised
        both = float("inf")
    op_summary = op.stop()
    to_summary = to.stop()
    flood.kill()
    flood.wait()
    statuses = paths(to_summary)[1]["statuses"]
    op_statuses = paths(op_summary)[1]["statuses"]
    return {
        "rate": rate,
        "confirmed_after_ms": (both - first_hello) * 1e3,
        "rate_limited": statuses.get("rate_limited", 0),
        "answered": statuses.get("handshake", 0),
        "cookies": statuses.get("cookie", 0),
        "op_hellos": op_summary["session"]["hellos_sent"],
        "op_cookies": op_statuses.get("cookie", 0),
        "load": loadavg(),
    }


def main() -> None:
    try:
        _main()
    finally:
        for proc in STARTED:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def _main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--rates", default="20000,100000")
    parser.add_argument("--kinds", default="random,hellos,hosts,data")
    parser.add_argument("--sources", type=int, default=1024)
    parser.add_argument("--starts", type=int, default=5, help="start cases per configuration")
    parser.add_argument("--hellos", type=int, default=60_000)
    parser.add_argument("--log", action="store_true")
    args = parser.parse_args()
    rates = [int(r) for r in args.rates.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        flooder = build_flooder(work)
        key_file = work / "link.key"
        generate_key_file(key_file)
        kinds = args.kinds.split(",")
        if "hellos" in kinds or "hosts" in kinds:
            print(f"# making {args.hellos} distinct authentic HELLOs ...", flush=True)
            write_datagrams(
                work / "hellos.bin", captured_hellos(load_key_file(str(key_file)), args.hellos)
            )
        rows = [run(args, key_file, flooder, "none", 0, work)]
        for kind in kinds:
            for rate in rates:
                if kind == "data" and rate > 20_000:
                    continue  # the goal's rate for forged DATA
                rows.append(run(args, key_file, flooder, kind, rate, work))
        idle_p99 = rows[0]["p99_us"]
        print(
            f"eDS k={K}, {args.seconds:g} s idle then {args.seconds:g} s of flood per run, "
            f"log {'on' if args.log else 'off'}; p99 µs: the teleoperator's tick lateness over "
            "the run, ×idle: its ratio to the run without a flood"
            + ("; p99 idle, flood, ×: the same run's two phases (from its log)" if args.log else "")
        )
        head = (
            "flood",
            "rate/s",
            "sent",
            "cmd lost",
            "cmd late",
            "refl lost",
            "refl late",
            "tick ms/s idle",
            "flood",
            "p99 µs",
            "×idle",
            "kdrops",
            "rejected",
            "log drop",
            "load",
            *(("p99 idle", "p99 flood", "×") if args.log else ()),
        )
        print(" ".join(f"{h:>9}" for h in head))
        for r in rows:
            if "skipped" in r:
                print(f"{r['kind']:>9} {r['rate']:>9} skipped: {r['skipped']}")
                continue
            cells: list[object] = [
                r["kind"],
                r["rate"],
                r["flood_sent"] or 0,
                r["cmd_lost"],
                r["cmd_late"],
                r["refl_lost"],
                r["refl_late"],
                f"{r['cpu_idle_ms_per_s']:.0f}",
                f"{r['cpu_flood_ms_per_s']:.0f}",
                f"{r['p99_us']:.0f}",
                f"{r['p99_us'] / idle_p99:.2f}",
                r["kernel_drops"],
                r["rejected"],
                "-" if r["log_dropped"] is None else r["log_dropped"],
                r["load"],
            ]
            if r["phases_p99_us"] is not None:  # the same run's phases, from its log
                idle, flood = r["phases_p99_us"]
                cells += [f"{idle:.0f}", f"{flood:.0f}", f"{flood / idle:.2f}"]
            print(" ".join(f"{c!s:>9}" for c in cells))
        for kind, sources in (("hellos", 0), ("hosts", args.sources)):
            if kind not in kinds or args.starts < 1:
                continue
            for rate in rates:
                starts = [
                    start_inside_a_flood(args, key_file, flooder, rate, work, sources)
                    for _ in range(args.starts)
                ]
                where = f"{sources} addresses" if sources else "one address"
                times = sorted(s["confirmed_after_ms"] for s in starts)
                shown = ", ".join("never" if t == float("inf") else f"{t:.0f}" for t in times)
                print(
                    f"teleoperator started inside {rate}/s of old HELLOs from {where}: confirmed "
                    f"the real operator after {shown} ms ({len(starts)} starts); per start, "
                    f"the operator sent {[s['op_hellos'] for s in starts]} HELLOs and got "
                    f"{[s['op_cookies'] for s in starts]} cookies (load {starts[-1]['load']})"
                )


if __name__ == "__main__":
    main()
