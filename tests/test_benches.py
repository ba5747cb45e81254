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
