"""How evenly the operator daemon's DATA leaves, against a C sender on the same period, both seen
by one timestamping relay (prints numbers; not a test): issue 26's packet-interval figure.

python bench/bench_pacing.py [--seconds 8] [--codec eds --k 10] [--conditions idle,hogs]

The relay (in this process, on 127.0.0.1) forwards the operator's datagrams to the teleoperator
and back, and takes the kernel's arrival time of each one it receives from the operator
(``SO_TIMESTAMPNS``: when the datagram reached the socket, whatever this process's own
scheduling). In the same seconds the C reference loop (``bench/cref_loop.c``, SCHED_FIFO where
allowed) sends a datagram to a second socket of the relay at every ``k``-th 1 kHz deadline, so
both streams have one frame period. Per stream, after the first second of DATA (the session
and playout start): the inter-arrival interval's p50 / p99 / max, and its deviation from the
period ``|Δ − k ms|`` at p50 / p99, with hapnet's p99 deviation over the C sender's. Traffic
stays on 127.0.0.1; everything it starts it stops.
"""

from __future__ import annotations

import argparse
import os
import platform
import select
import socket
import struct
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # bench/ as a package

from bench.bench_load import EXE, free_port, hogs
from bench.cref import Reference, build
from hapnet.errors import WireError
from hapnet.keys import generate_key_file
from hapnet.wire.packet import MessageType, peek

SO_TIMESTAMPNS = 35
"""Linux's ``SO_TIMESTAMPNS`` (and ``SCM_TIMESTAMPNS``), which Python's socket module lacks:
each datagram's arrival time as a ``struct timespec`` in its ancillary data."""
_TIMESPEC = struct.Struct("@qq")
SETTLE_S = 1.0
"""Arrivals in the first second of each stream are left out (the handshake, the warm-up)."""


def _timestamping(port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    sock.bind(("127.0.0.1", port))
    sock.setblocking(False)
    return sock


def _arrival_ns(ancillary: list[tuple[int, int, bytes]]) -> int | None:
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= _TIMESPEC.size:
            seconds, nanoseconds = _TIMESPEC.unpack_from(data)
            return int(seconds) * 1_000_000_000 + int(nanoseconds)
    return None


def _is_data(datagram: bytes) -> bool:
    """A DATA datagram by its clear header (the wire's own ``peek``), not a handshake."""
    try:
        return peek(datagram).type is MessageType.DATA
    except WireError:
        return False


class Relay(threading.Thread):
    """Forwards the operator's datagrams to the teleoperator and its answers back, and keeps
    the kernel's arrival time of each datagram from the operator and from the C sender."""

    def __init__(self, teleoperator: tuple[str, int]) -> None:
        super().__init__(daemon=True)
        self.teleoperator = teleoperator
        self.operator_port, self.c_port = free_port(), free_port()
        self.facing_operator = _timestamping(self.operator_port)
        self.c_sink = _timestamping(self.c_port)
        self.facing_teleoperator = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.facing_teleoperator.bind(("127.0.0.1", 0))
        self.facing_teleoperator.setblocking(False)
        self.operator: tuple[str, int] | None = None
        self.from_operator_ns: list[int] = []
        """The arrival of each DATA datagram from the operator (not its handshakes)."""
        self.from_c_ns: list[int] = []
        self.stop = threading.Event()
        self.start()

    def run(self) -> None:
        space = socket.CMSG_SPACE(_TIMESPEC.size)
        sockets = [self.facing_operator, self.c_sink, self.facing_teleoperator]
        while not self.stop.is_set():
            ready, _, _ = select.select(sockets, [], [], 0.05)
            for sock in ready:
                while True:
                    try:
                        data, ancillary, _, source = sock.recvmsg(2048, space)
                    except BlockingIOError:
                        break
                    if sock is self.facing_teleoperator:
                        if self.operator is not None:
                            self.facing_operator.sendto(data, self.operator)
                        continue
                    arrived = _arrival_ns(ancillary)
                    if sock is self.c_sink:
                        if arrived is not None:
                            self.from_c_ns.append(arrived)
                        continue
                    self.operator = source
                    if arrived is not None and _is_data(data):
                        self.from_operator_ns.append(arrived)
                    self.facing_teleoperator.sendto(data, self.teleoperator)

    def close(self) -> None:
        self.stop.set()
        self.join(timeout=2)
        for sock in (self.facing_operator, self.c_sink, self.facing_teleoperator):
            sock.close()


def intervals_ms(arrivals_ns: list[int]) -> np.ndarray:
    """Inter-arrival intervals after the first :data:`SETTLE_S` of the stream, in ms."""
    times = np.array(sorted(arrivals_ns), dtype=np.int64)
    if times.size < 3:
        return np.array([])
    kept = times[times >= times[0] + round(SETTLE_S * 1e9)]
    gaps: np.ndarray = np.diff(kept) / 1e6
    return gaps


def describe(name: str, gaps_ms: np.ndarray, period_ms: float) -> tuple[str, float | None]:
    if gaps_ms.size == 0:
        return f"  {name}: no intervals", None
    deviation = np.abs(gaps_ms - period_ms)
    p = np.percentile
    line = (
        f"  {name}: {gaps_ms.size} intervals, ms p50 {p(gaps_ms, 50):.3f} / p99 "
        f"{p(gaps_ms, 99):.3f} / max {gaps_ms.max():.3f}; |Δ − {period_ms:g} ms| µs p50 "
        f"{1e3 * p(deviation, 50):.0f} / p99 {1e3 * p(deviation, 99):.0f}"
    )
    return line, float(p(deviation, 99))


def run(args: argparse.Namespace, condition: str, key: Path, binary: Path | None) -> None:
    to_port = free_port()
    common = ["--key-file", str(key), "--codec", args.codec, "--k", str(args.k), "--json"]
    to = subprocess.Popen(
        [EXE, "teleoperator", "--listen", f"127.0.0.1:{to_port}", *common],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    relay = Relay(("127.0.0.1", to_port))
    try:
        with hogs(2 if condition == "hogs" else 0):
            reference = Reference(
                binary, args.seconds, send_to_port=relay.c_port, every_ticks=args.k
            )
            op = subprocess.run(
                [EXE, "operator", "--peer", f"127.0.0.1:{relay.operator_port}",
                 "--seconds", str(args.seconds), *common],
                capture_output=True, text=True, timeout=args.seconds + 60, check=False,
            )  # fmt: skip
            reference.result()
    finally:
        to.terminate()
        to.wait(timeout=10)
        relay.close()
    period_ms = float(args.k)  # one frame every k ticks of 1 ms
    load = os.getloadavg()[0]
    print(f"{condition} (operator exit {op.returncode}, load {load:.2f}):")
    hapnet_line, hapnet_p99 = describe(
        "hapnet",
        intervals_ms(relay.from_operator_ns[:-1]),
        period_ms,  # not the goodbye
    )
    c_line, c_p99 = describe("C sender", intervals_ms(relay.from_c_ns), period_ms)
    print(hapnet_line)
    print(c_line)
    if hapnet_p99 is not None and c_p99:
        print(f"  p99 deviation, hapnet over the C sender: {hapnet_p99 / c_p99:.1f}×")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--codec", default="eds")
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--conditions", default="idle,hogs")
    args = parser.parse_args()
    print(
        f"# {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"{args.codec} k={args.k}, {args.seconds:g} s per run, load {os.getloadavg()[0]:.2f}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        key = Path(tmp) / "bench.key"
        generate_key_file(key)
        binary = build(Path(tmp))
        for condition in args.conditions.split(","):
            run(args, condition, key, binary)


if __name__ == "__main__":
    main()
