"""The health verdict and --fail-on-late: pure on summaries, and on real processes."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

from click.testing import CliRunner
from hapnet.cli.main import main

from hapnet.health import health
from tests.cli.test_daemons import EXE, free_port
from tests.results import load_result


def summary(late: int, trips: int, p99_us: float) -> dict[str, Any]:
    return {
        "command": {"direction": "tx"},
        "reflection": {"direction": "rx", "late": late},
        "watchdog_trips": trips,
        "tick_lateness_us": {"p50": 50.0, "p99": p99_us, "max": 2 * p99_us},
    }


def test_a_healthy_run_says_nothing() -> None:
    verdict = health(summary(0, 0, 400.0))
    assert not verdict.fell_behind and verdict.headlines("operator") == []


def test_late_frames_slow_ticks_and_trips_each_get_a_line() -> None:
    assert health(summary(12, 0, 400.0)).headlines("operator") == [
        "operator: the loop fell behind: 12 late frame(s); tick lateness p99 0.40 ms, max 0.8 ms"
    ]
    slow = health(summary(0, 0, 4500.0))
    assert slow.fell_behind and "no frame was late" in slow.headlines("operator")[0]
    tripped = health(summary(0, 2, 400.0))
    assert not tripped.fell_behind, "a silent peer is not this loop falling behind"
    assert "2 watchdog trip(s)" in tripped.headlines("teleoperator")[0]


def test_overruns_and_refused_real_time_each_get_a_line() -> None:
    s = summary(0, 0, 400.0)
    s["overruns"] = {"count": 3, "caught_up_ticks": 1, "skipped_ticks": 40}
    s["realtime"] = {"refused": "SCHED_FIFO: not permitted"}
    verdict = health(s)
    assert verdict.fell_behind
    assert verdict.headlines("operator") == [
        "operator: the loop woke more than a period late 3 time(s): 1 tick(s) caught up, 40 "
        "skipped (the device paused, a zero wave sent; the timeline kept)",
        "operator: ran without real-time scheduling: SCHED_FIFO: not permitted",
    ]
    s["codec"] = "mm"  # mm repeats the last position or model for a skipped tick
    assert "skipped (the device paused, the last sample sent;" in health(s).headlines("operator")[0]


def test_fail_on_late_refuses_a_negative_count() -> None:
    result = CliRunner().invoke(main, ["loopback", "--seconds", "1", "--fail-on-late", "-1"])
    assert result.exit_code == 2 and "--fail-on-late" in result.output


def test_fail_on_late_exits_1_past_n_on_a_jittery_link(key_file: Path) -> None:
    # 1 ms of margin against ±10 ms of jitter (hapnet impair): many frames are late, for sure.
    relay, to_port = free_port(), free_port()
    impair = subprocess.Popen(
        [EXE, "impair", "--listen", f"127.0.0.1:{relay}", "--forward", f"127.0.0.1:{to_port}",
         "--delay-ms", "12", "--jitter-ms", "10", "--seconds", "6"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    common = ["--key-file", str(key_file), "--margin-ms", "1", "--json"]
    to = subprocess.Popen(
        [EXE, "teleoperator", "--listen", f"127.0.0.1:{to_port}", "--seconds", "4", *common],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    op = subprocess.run(
        [EXE, "operator", "--peer", f"127.0.0.1:{relay}", "--seconds", "3", "--fail-on-late",
         "5", *common],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    to.communicate(timeout=60)
    impair.terminate()
    impair.wait(timeout=10)
    late = load_result(op.stdout)["reflection"]["late"]
    assert late > 5, "the link made late frames"
    assert op.returncode == 1
    assert f"{late} late frames > --fail-on-late 5" in op.stderr
    assert "the loop fell behind" in op.stderr
