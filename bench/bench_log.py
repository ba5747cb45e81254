"""What MCAP logging costs (prints numbers; not a test).

python bench/bench_log.py [--seconds 10] [--runs 3]

1. The control path's cost per tick: the pure recorder plus msgpack packing (what the daemon does
   on its loop), measured on two pure endpoints on a virtual clock.
2. The writer process's CPU per tick (JSON, chunking, zstd) and the log's size per minute.
3. Tick lateness of ``hapnet loopback`` with and without ``--log-dir`` (real processes).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from hapnet.endpoint import Endpoint, EndpointConfig
from hapnet.keys import LOOPBACK_KEY
from hapnet.plant import environment, make_intent
from hapnet.plant.tick import TickHsiArm, TickTeleoperator
from hapnet.record.framing import pack_frame, unpack_frames
from hapnet.record.records import Record
from hapnet.record.topics import Recorder
from hapnet.record.writer import LogWriter

MS = 1_000_000


def control_path(codec: str, k: int, ticks: int) -> tuple[float, float, list[bytes]]:
    """Mean µs per tick of the endpoint (its tick and receives) and of recording them (recorder
    and packing); the frames the sink got."""
    env = environment("medium")
    op_addr, to_addr = ("127.0.0.1", 1), ("127.0.0.1", 2)
    op = Endpoint(
        EndpointConfig(role="operator", codec=codec, k=k), LOOPBACK_KEY, os.urandom, peer=to_addr
    )
    to = Endpoint(EndpointConfig(role="teleoperator", codec=codec, k=k), LOOPBACK_KEY, os.urandom)
    hsi = TickHsiArm(40.0, 1e-3, make_intent("probe", env.wall_m, 1, 0))
    robot = TickTeleoperator(40.0, 1e-3, env, (1,))
    recorder = Recorder(op)
    config: Record = recorder.config({"role": "operator", "codec": codec, "k": k}, 0)
    frames = [pack_frame([config])]
    tick_s = record_s = 0.0
    for n in range(ticks):
        now = n * MS
        batch: list[Record] = []
        for data, _ in to.datagrams_to_send():
            t0 = time.perf_counter()
            status = op.receive_datagram(data, now, to_addr)
            t1 = time.perf_counter()
            if (record := recorder.received(data, status, now)) is not None:
                batch.append(record)
            tick_s += t1 - t0
            record_s += time.perf_counter() - t1
        t0 = time.perf_counter()
        wave_in = op.tick(now, hsi)
        t1 = time.perf_counter()
        batch.extend(recorder.ticked(now, 0, hsi, wave_in))
        frames.append(pack_frame(batch))
        t2 = time.perf_counter()
        tick_s += t1 - t0
        record_s += t2 - t1
        to.tick(now, robot)
        for data, _ in op.datagrams_to_send():
            to.receive_datagram(data, now, op_addr)
    return tick_s / ticks * 1e6, record_s / ticks * 1e6, frames


def writer_cost(frames: list[bytes], ticks: int) -> tuple[float, int]:
    """CPU µs per tick in the writer, and the finished file's size in bytes."""
    out = io.BytesIO()
    start = time.process_time()
    buffer = bytearray(b"".join(frames))
    batches = unpack_frames(buffer)
    writer = LogWriter(out, batches[0][0])
    for i, batch in enumerate(batches[1:]):
        writer.write(batch)
        if i % 1000 == 999:
            writer.flush()  # the writer process flushes once a second
    writer.flush()
    out.close = lambda: None  # type: ignore[method-assign]
    writer.finish()
    size = len(out.getvalue())
    return (time.process_time() - start) / ticks * 1e6, size


def loopback(seconds: float, log: bool) -> dict[str, Any]:
    """One ``hapnet loopback`` run's summaries."""
    exe = shutil.which("hapnet") or "hapnet"
    with tempfile.TemporaryDirectory() as tmp:
        args = [exe, "loopback", "--seconds", str(seconds), "--json"]
        if log:
            args += ["--log-dir", tmp]
        done = subprocess.run(args, capture_output=True, text=True, check=True)
        sizes = {p.stem: p.stat().st_size for p in Path(tmp).glob("*.mcap")}
    result: dict[str, Any] = json.loads(done.stdout)
    result["sizes"] = sizes
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0, help="per loopback run")
    parser.add_argument("--runs", type=int, default=3, help="loopback runs with and without a log")
    args = parser.parse_args()
    print(f"# {platform.machine()}, Python {platform.python_version()}, 1 DoF, 1 kHz")
    ticks = 10_000
    print(f"{'codec':>5} {'k':>3} {'tick µs':>8} {'record µs':>10} {'writer µs':>10} {'MB/min':>7}")
    for codec, k in (("raw", 1), ("eds", 10), ("ids", 10)):
        tick_us, record_us, frames = control_path(codec, k, ticks)
        write_us, size = writer_cost(frames, ticks)
        per_minute = size / (ticks / 1000) * 60 / 1e6
        print(
            f"{codec:>5} {k:>3} {tick_us:>8.1f} {record_us:>10.1f} {write_us:>10.1f} "
            f"{per_minute:>7.2f}"
        )
    print(f"\n# hapnet loopback eds k=10, {args.seconds:g} s, {args.runs} runs each")
    print(f"{'log':>4} {'side':>13} {'p50 µs':>7} {'p99 µs':>7} {'max µs':>7} {'late':>5}")
    for log in (False, True):
        for _ in range(args.runs):
            result = loopback(args.seconds, log)
            for side in ("operator", "teleoperator"):
                s = result[side]
                rx = next(p for p in (s["command"], s["reflection"]) if p["direction"] == "rx")
                lat = s["tick_lateness_us"]
                print(
                    f"{'yes' if log else 'no':>4} {side:>13} {lat['p50']:>7.0f} "
                    f"{lat['p99']:>7.0f} {lat['max']:>7.0f} {rx['late']:>5}"
                )
            if log:
                mb = {k: v / args.seconds * 60 / 1e6 for k, v in result["sizes"].items()}
                print("     log MB/min: " + ", ".join(f"{k} {v:.2f}" for k, v in mb.items()))


if __name__ == "__main__":
    main()
