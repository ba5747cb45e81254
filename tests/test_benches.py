"""The benches run: each imports, and the in-process ones give a number on a few ticks (a bench
that broke with the code would only be found when someone needs its figure). What they measure
is for bench/, never asserted here."""

from __future__ import annotations

import importlib
import math
from pathlib import Path

import pytest

BENCHES = sorted(p.stem for p in (Path(__file__).parents[1] / "bench").glob("*.py"))


@pytest.mark.parametrize("name", BENCHES)
def test_every_bench_imports(name: str) -> None:
    module = importlib.import_module(f"bench.{name}")
    assert callable(getattr(module, "main", None)) or name == "cref", name


@pytest.mark.parametrize(("codec", "k"), [("eds", 10), ("ids", 10), ("raw", 1), ("mm", 18)])
def test_the_stage_costs_run_on_the_tick_path(codec: str, k: int) -> None:
    from bench.bench_load import stage_costs

    costs = stage_costs(codec, k, 1, 300)
    assert all(math.isfinite(v) and v > 0 for v in costs.values()), costs


def test_the_log_benchs_control_path_runs() -> None:
    from bench.bench_log import control_path

    _, _, frames = control_path("eds", 10, 300)
    assert frames


def test_the_mm_tick_bench_runs() -> None:
    from bench.bench_mm_tick import per_tick_us

    median_us, p99_us = per_tick_us("mm", 10, 200)
    assert 0 < median_us <= p99_us


def test_the_pacing_benchs_relay_timestamps_and_forwards() -> None:
    """Its relay takes the kernel's arrival time of each datagram (SO_TIMESTAMPNS) and forwards
    the operator's to the teleoperator; a handshake is not counted as DATA."""
    import socket
    import time

    from bench.bench_pacing import Relay, intervals_ms

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as far:
        far.bind(("127.0.0.1", 0))
        far.settimeout(5)
        relay = Relay(far.getsockname())
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as near:
                for _ in range(3):
                    near.sendto(b"\x00" * 64, ("127.0.0.1", relay.c_port))
                near.sendto(b"not a hapnet datagram", ("127.0.0.1", relay.operator_port))
                assert far.recv(100) == b"not a hapnet datagram"  # forwarded
            deadline = time.monotonic() + 5
            while len(relay.from_c_ns) < 3 and time.monotonic() < deadline:
                time.sleep(0.01)
        finally:
            relay.close()
    assert len(relay.from_c_ns) == 3 and relay.from_operator_ns == []
    assert intervals_ms([0, 2_000_000_000, 2_010_000_000]).tolist() == [10.0]
