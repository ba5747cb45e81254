"""How long hapnet takes to start: ``hapnet --version`` and ``--help`` to exit, and a daemon from
exec to its "listening on" line (its socket bound), wall time per run, with the load average.
Not a test.

python bench/bench_startup.py [--runs 10]
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

EXE = shutil.which("hapnet") or "hapnet"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _exit_ms(*args: str) -> float:
    start = time.perf_counter()
    subprocess.run([EXE, *args], check=True, capture_output=True)
    return (time.perf_counter() - start) * 1e3


def _listening_ms(key: Path) -> float:
    """Exec of a teleoperator to its "listening on" line, then SIGTERM."""
    start = time.perf_counter()
    proc = subprocess.Popen(
        [EXE, "teleoperator", "--listen", f"127.0.0.1:{_free_port()}", "--key-file", str(key),
         "--realtime", "off"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stderr is not None
    try:
        while "listening on" not in proc.stderr.readline():
            if proc.poll() is not None:
                raise RuntimeError("the daemon exited before listening")
        return (time.perf_counter() - start) * 1e3
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _line(name: str, values: list[float]) -> str:
    p50, worst = float(np.median(values)), max(values)
    return f"{name}: p50 {p50:.0f} ms, max {worst:.0f} ms ({len(values)} runs, wall)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=10)
    args = parser.parse_args()
    load = os.getloadavg()
    print(f"# Python {sys.version.split()[0]}; load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        key = Path(tmp) / "link.key"
        subprocess.run([EXE, "keygen", str(key)], check=True, capture_output=True)
        version = [_exit_ms("--version") for _ in range(args.runs)]
        helps = [_exit_ms("--help") for _ in range(args.runs)]
        listening = [_listening_ms(key) for _ in range(args.runs)]
    print(_line("hapnet --version to exit", version))
    print(_line("hapnet --help to exit", helps))
    print(_line("teleoperator exec to 'listening on'", listening))


if __name__ == "__main__":
    main()
