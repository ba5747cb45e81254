"""Daemons: real processes over loopback UDP, loopback in one command, keys, configs, signals."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from hapnet.cli.main import main

from hapnet.config import load_config
from hapnet.errors import ConfigError, HapnetError
from hapnet.keys import load_key_file
from tests.procs import EXE, free_port, listening, run_pair
from tests.results import assert_sessions_follow_stalls, load_result


def check_side(summary: dict, k: int, peer: dict, one_process: bool = False) -> None:  # type: ignore[type-arg]
    """One side's summary of a healthy run of ``summary["ticks"]`` ticks, beside its peer's
    (``one_process``: ``hapnet loopback``'s two sides)."""
    ticks = summary["ticks"]
    tx = next(p for p in (summary["command"], summary["reflection"]) if p["direction"] == "tx")
    rx = next(p for p in (summary["command"], summary["reflection"]) if p["direction"] == "rx")
    session = summary["session"]
    assert session["state"] == "established"
    if summary["role"] == "operator":
        assert_sessions_follow_stalls(summary, peer)
    else:
        assert_sessions_follow_stalls(peer, summary)
    expected = (ticks - session["first_session_tick"]) // k
    if session["sessions"] == 1:
        assert abs(tx["sent"] - expected) <= 1, "one datagram per k ticks from the handshake"
    else:  # a new session's encoder starts its own frames: a re-key loses the partial one
        assert 0 < tx["sent"] <= expected + 1
    assert rx["rejected"] == 0
    if one_process:  # loopback: both sides start together
        assert rx["received"] >= 0.8 * expected
    else:  # two processes start apart (how far is timing): compare with what the peer sent
        peer_tx = next(p for p in (peer["command"], peer["reflection"]) if p["direction"] == "tx")
        assert 0 < rx["received"] <= peer_tx["sent"]
    assert min(tx["min_margin_j"]) >= 0 and min(rx["min_margin_j"]) >= 0
    for key in ("sent", "bitrate_bps", "cr", "min_margin_j"):
        assert key in tx
    for key in ("received", "late", "lost", "rejected", "bitrate_bps", "cr", "min_margin_j"):
        assert key in rx
    for key in ("p50", "p99", "max"):
        assert summary["tick_lateness_us"][key] is not None
        assert summary["rtt_ms"][key] is not None


def run_two_daemons(key_file: Path, env: str, seconds: float, *args: str) -> tuple[dict, dict]:  # type: ignore[type-arg]
    """An operator that runs ``seconds`` and a teleoperator (against ``env``) as two processes
    on loopback, each given ``args``: the teleoperator up first and stopped after the operator
    (:func:`tests.procs.run_pair`); both exit summaries, once both exited with status 0."""
    a, b = free_port(), free_port()
    common = ["--key-file", str(key_file), "--json", *args]
    op, to = run_pair(
        ["--listen", f"127.0.0.1:{a}", "--peer", f"127.0.0.1:{b}", "--env", env, *common],
        ["--listen", f"127.0.0.1:{b}", "--peer", f"127.0.0.1:{a}", "--seconds", str(seconds),
         *common],
    )  # fmt: skip
    assert op.returncode == 0, op.stderr
    assert to.returncode == 0, to.stderr
    return load_result(op.stdout), load_result(to.stdout)


@pytest.mark.parametrize(("codec", "k"), [("raw", 1), ("eds", 10)])
def test_operator_and_teleoperator_as_separate_processes(
    key_file: Path, codec: str, k: int
) -> None:
    op_summary, to_summary = run_two_daemons(
        key_file, "rigid", 3.0, "--codec", codec, "--k", str(k)
    )
    assert op_summary["ticks"] == 3000 and to_summary["ticks"] > 0
    # What the loop costs the machine, reported (bench/bench_load.py compares it).
    assert op_summary["tick_thread_cpu_us"] > 0 and to_summary["tick_thread_cpu_us"] > 0
    check_side(op_summary, k, peer=to_summary)
    check_side(to_summary, k, peer=op_summary)


def start_operator(key_file: Path, *args: str) -> subprocess.Popen[str]:
    """An operator daemon with no peer up, in its own process group (a killpg hits its writer)."""
    return subprocess.Popen(
        [EXE, "operator", "--listen", "127.0.0.1:0", "--peer", f"127.0.0.1:{free_port()}",
         "--key-file", str(key_file), "--json", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )  # fmt: skip


def test_sigterm_stops_cleanly_with_a_summary(key_file: Path) -> None:
    # Signalled the moment it says it listens: before its event loop runs, which is where a
    # supervisor's SIGTERM can land too (CI once saw the default action kill it there, -15).
    proc = start_operator(key_file)
    listening(proc)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    summary = load_result(out)
    assert summary["ticks"] >= 0
    assert summary["watchdog_trips"] == 0  # never had a peer: safe from the start, no trip


def test_loopback_json_has_both_sides() -> None:
    result = CliRunner().invoke(main, ["loopback", "--seconds", "2", "--json"])
    assert result.exit_code == 0, result.output
    both = load_result(result.stdout)
    for side in ("operator", "teleoperator"):
        assert both[side]["ticks"] == 2000
        assert both[side]["tick_thread_cpu_us"] > 0, "each side's own tick thread"
        other = both["teleoperator" if side == "operator" else "operator"]
        check_side(both[side], 10, other, one_process=True)


def test_loopback_table() -> None:
    result = CliRunner().invoke(main, ["loopback", "--seconds", "1", "--codec", "ids"])
    assert result.exit_code == 0, result.output
    assert "operator" in result.output and "tick lateness" in result.output


def test_keygen_writes_mode_600_and_never_overwrites(tmp_path: Path) -> None:
    path = tmp_path / "k"
    assert CliRunner().invoke(main, ["keygen", str(path)]).exit_code == 0
    assert os.stat(path).st_mode & 0o777 == 0o600
    assert len(load_key_file(path)) == 32
    again = CliRunner().invoke(main, ["keygen", str(path)])
    assert again.exit_code != 0 and "refusing to overwrite" in again.output


def test_a_key_others_can_read_is_refused(key_file: Path) -> None:
    os.chmod(key_file, 0o644)
    with pytest.raises(ConfigError, match=r"key_file = .*chmod 600"):
        load_key_file(key_file)
    result = CliRunner().invoke(main, ["operator", "--key-file", str(key_file), "--seconds", "1"])
    assert result.exit_code != 0 and "chmod 600" in result.output


def test_config_file_and_overrides(tmp_path: Path) -> None:
    path = tmp_path / "op.toml"
    path.write_text('codec = "ids"\nk = 7\nmargin_ms = 8.0\npeer = "127.0.0.1:9000"\n')
    config = load_config(path, "operator", {"k": 5})
    assert (config.codec, config.k, config.margin_ms, config.peer) == (
        "ids",
        5,
        8.0,
        "127.0.0.1:9000",
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("k = 0\n", "k = 0 is out of range; allowed: an integer from 1"),
        ('codec = "mp3"\n', "codec = 'mp3' is not known; allowed: one of raw, ids, eds"),
        ("kk = 3\n", "kk = 3 is not a known key; allowed: listen, peer,"),
        ('k = "ten"\n', "k = 'ten' is not an integer; allowed: an integer"),
        ("margin_ms = -4.0\n", "margin_ms = -4.0 is out of range; allowed: from 0 to 10000 ms"),
        ("delay_ms = 5.0\n", "delay_ms = 5.0 is a renamed key; allowed: margin_ms"),
        ('peer = "nowhere"\n', "peer = 'nowhere' is out of range; allowed: HOST:PORT"),
        ("b = 0.0\n", "b_n_s_per_m = 0.0 is out of range"),
        ("k = [\n", "bad.toml: not valid TOML"),
        (b"k = \xff\n", "bad.toml: not UTF-8 text"),
    ],
)
def test_bad_config_names_the_field_and_range(
    tmp_path: Path, text: str | bytes, message: str
) -> None:
    path = tmp_path / "bad.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(HapnetError) as info:
        load_config(path, "operator", {})
    assert message in str(info.value)
    assert "out of range" not in str(info.value) or "out of range" in message
    result = CliRunner().invoke(main, ["operator", "--config", str(path), "--key-file", "x"])
    assert result.exit_code == 2, "a bad config file is a usage error"
    assert message in result.output and "Traceback" not in result.output


def test_a_missing_config_file_says_so(tmp_path: Path) -> None:
    missing = tmp_path / "none.toml"
    result = CliRunner().invoke(main, ["operator", "--config", str(missing), "--key-file", "x"])
    assert result.exit_code == 2
    assert "does not exist" in result.output and "out of range" not in result.output
    with pytest.raises(HapnetError, match=r"none\.toml: cannot read it"):
        load_config(missing, "operator", {})


def test_example_configs_in_deploy_load() -> None:
    root = Path(__file__).resolve().parents[2] / "deploy"
    op = load_config(root / "operator.toml", "operator", {})
    to = load_config(root / "teleoperator.toml", "teleoperator", {})
    assert op.peer and to.peer is None and op.codec == to.codec and op.k == to.k


def test_a_bad_value_names_the_flag_typed_or_the_config_file(tmp_path: Path) -> None:
    from click.testing import CliRunner
    from hapnet.cli.main import main

    runner = CliRunner()
    result = runner.invoke(main, ["loopback", "--spin-us", "900"])
    assert result.exit_code == 2
    assert "--spin-us 900 is out of range; allowed: 0 to 600 µs" in result.output
    result = runner.invoke(main, ["loopback", "--margin-ms", "-3"])
    assert "--margin-ms -3.0 is out of range" in result.output
    assert result.exit_code == 2, "a bad value is a usage error"
    renamed = runner.invoke(main, ["loopback", "--delay-ms", "5"])
    assert renamed.exit_code == 2 and "renamed --margin-ms" in renamed.output
    config = tmp_path / "bad.toml"
    config.write_text("rt_priority = 120\n")
    result = runner.invoke(main, ["teleoperator", "--config", str(config), "--key-file", "k"])
    assert f"{config}: rt_priority = 120 is out of range; allowed: 1 to 99" in result.output
    assert "Traceback" not in result.output


def test_a_command_run_in_process_leaves_the_signal_handlers_as_it_found_them(
    key_file: Path,
) -> None:
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    assert CliRunner().invoke(main, ["loopback", "--seconds", "0.2"]).exit_code == 0
    # An error after the socket is bound (a log that cannot be created) puts them back too.
    log = "/proc/hapnet-no-such-dir/op.mcap"
    args = ["teleoperator", "--key-file", str(key_file), "--log", log, "--seconds", "1"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 1 and "cannot open the log" in result.output
    assert {sig: signal.getsignal(sig) for sig in before} == before


def test_loopback_runs_one_tick_thread_per_side(monkeypatch: pytest.MonkeyPatch) -> None:
    from hapnet.cli import daemon_cmd

    seen: list[list[tuple[object, list[object]]]] = []
    serve = daemon_cmd.serve

    async def recording(runs: list[Any]) -> int:
        seen.append(runs)
        errors: int = await serve(runs)
        return errors

    monkeypatch.setattr(daemon_cmd, "serve", recording)
    assert CliRunner().invoke(main, ["loopback", "--seconds", "0.2"]).exit_code == 0
    ((first, second),) = seen
    assert first[0] is not second[0] and len(first[1]) == len(second[1]) == 1
