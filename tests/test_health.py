"""The health verdict and --fail-on-late: pure on summaries, and on real processes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from click.testing import CliRunner
from hapnet.cli.main import main

from hapnet.health import health
from tests.procs import free_port, run_pair, start, stop, wait_for_line
from tests.results import load_result


def summary(late: int, trips: int, p99_us: float) -> dict[str, Any]:
    return {
        "codec": "eds",
        "command": {"direction": "tx"},
        "reflection": {"direction": "rx", "late": late},
        "watchdog_trips": trips,
        "tick_lateness_us": {"p50": 50.0, "p99": p99_us, "max": 2 * p99_us},
    }


def test_a_healthy_run_says_nothing() -> None:
    verdict = health(summary(0, 0, 400.0))
    assert not verdict.fell_behind and verdict.headlines("operator") == []


def test_late_frames_slow_ticks_and_trips_each_get_a_line() -> None:
    late = summary(12, 0, 400.0)
    late["link"] = {"late_network": 9, "late_peer_loop": 3, "late_transit_max_ms": 16.2,
                    "margin_ms": 1.0}  # fmt: skip
    assert health(late).headlines("operator") == [
        "operator: 9 late frame(s) on the reflection path: the network's transit exceeded the "
        "playout margin, by up to 16.2 ms over the lowest transit; --margin-ms 17 would have "
        "held them (now 1)",
        "operator: 3 late frame(s) on the reflection path were sent late by the peer (its loop "
        "fell behind)",
    ]
    slow = health(summary(0, 0, 4500.0))
    assert slow.fell_behind and "ticks ran late" in slow.headlines("operator")[0]
    tripped = health(summary(0, 2, 400.0))
    assert not tripped.fell_behind, "a silent peer is not this loop falling behind"
    assert "2 watchdog trip(s)" in tripped.headlines("teleoperator")[0]


def test_loss_names_its_path_and_share() -> None:
    lossy = summary(0, 0, 400.0)
    lossy["reflection"].update(received=21, lost=79)
    assert health(lossy).headlines("operator") == [
        "operator: 79% of the reflection path's datagrams were lost on the way (79 of 100): a "
        "cap below the bit rate, or a lossy link"
    ]
    lossy["reflection"].update(received=995, lost=5)  # 0.5 %: not worth a line
    assert health(lossy).headlines("operator") == []


def test_a_peer_that_said_it_stopped_is_no_warning_and_a_one_way_link_is() -> None:
    stopped = summary(0, 1, 400.0)
    stopped["link"] = {"state": "down", "peer_closed": True, "expected_watchdog_trips": 1}
    assert health(stopped).headlines("teleoperator") == []
    never = summary(0, 0, 400.0)
    never["link"] = {"state": "one_way_in", "both_ways_seen": False}
    assert health(never).headlines("operator") == [
        "operator: the link never carried data both ways (one_way_in)"
    ]
    one_way = summary(0, 0, 400.0)
    one_way["link"] = {"seconds": {"one_way_in": 20.0}}
    assert "carried data one way only for 20.00 s" in health(one_way).headlines("operator")[0]


def test_device_clips_and_faults_get_a_line() -> None:
    clipped = summary(0, 0, 400.0)
    clipped["ticks"] = 8000
    clipped["device"] = {"faults": {"out_of_range": 66}, "clipped_ticks": 4560}
    lines = health(clipped).headlines("operator")
    assert lines[0].startswith("operator: the device's command was clipped to its limit on 4560")
    assert "(57%)" in lines[0] and "66 time(s)" in lines[1]


def test_stale_hellos_with_no_session_name_the_clocks() -> None:
    refused = summary(0, 0, 400.0)
    refused["command"] = {"direction": "rx", "late": 0, "statuses": {"stale_hello": 12}}
    refused["reflection"] = {"direction": "tx"}
    refused["session"] = {"sessions": 0}
    (line,) = health(refused).headlines("teleoperator")
    assert line.startswith("teleoperator: 12 HELLO(s) refused as stale and no session began")
    assert "more than 2 minutes behind this host's" in line
    refused["session"] = {"sessions": 1}  # a session began: the stale ones were replays
    assert health(refused).headlines("teleoperator") == []


def test_overruns_and_refused_real_time_each_get_a_line() -> None:
    s = summary(0, 0, 400.0)
    s["overruns"] = {"count": 3, "caught_up_ticks": 1, "skipped_ticks": 40}
    s["realtime"] = {"refused": "SCHED_FIFO: not permitted"}
    verdict = health(s)
    assert verdict.fell_behind
    assert verdict.headlines("operator") == [
        "operator: the loop woke more than a period late 3 time(s): 1 tick(s) caught up, 40 "
        "skipped (the device paused, a zero wave sent; the timeline kept); tick lateness p99 "
        "0.40 ms, max 0.8 ms",
        "operator: ran without real-time scheduling: SCHED_FIFO: not permitted",
    ]
    s["codec"] = "mm"  # mm repeats the last position or model for a skipped tick
    assert "skipped (the device paused, the last sample sent;" in health(s).headlines("operator")[0]
    s["codec"] = "lpc"  # a newer hapnet's codec: not guessed
    (line, _) = health(s).headlines("operator")
    assert "skipped (the device paused, the fill of codec 'lpc' sent;" in line


def test_fail_on_late_refuses_a_negative_count() -> None:
    result = CliRunner().invoke(main, ["loopback", "--seconds", "1", "--fail-on-late", "-1"])
    assert result.exit_code == 2 and "--fail-on-late" in result.output


def test_fail_on_late_exits_1_past_n_on_a_jittery_link(key_file: Path) -> None:
    # 1 ms of margin against ±10 ms of jitter (hapnet impair): many frames are late, for sure.
    relay, to_port = free_port(), free_port()
    impair = start(
        "impair", "--listen", f"127.0.0.1:{relay}", "--forward", f"127.0.0.1:{to_port}",
        "--delay-ms", "12", "--jitter-ms", "10",
    )  # fmt: skip
    try:
        wait_for_line(impair, "impair relaying")
        common = ["--key-file", str(key_file), "--margin-ms", "1", "--json"]
        op, _ = run_pair(
            ["--listen", f"127.0.0.1:{to_port}", *common],
            ["--peer", f"127.0.0.1:{relay}", "--seconds", "3", "--fail-on-late", "5", *common],
        )
    finally:
        stop(impair)
    late = load_result(op.stdout)["reflection"]["late"]
    assert late > 5, "the link made late frames"
    assert op.returncode == 1
    assert f"{late} late frames > --fail-on-late 5" in op.stderr
    # The loop kept time: the headline blames the network's jitter, and names the margin.
    assert "the network's transit exceeded the playout margin" in op.stderr
    assert "would have held them (now 1)" in op.stderr
