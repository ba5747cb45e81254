"""MCAP logs of real daemons, read back by hapnet replay, by mcap's Python reader and by the
independent TypeScript reader; SIGKILL, SIGTERM and --send on real processes."""

from __future__ import annotations

import base64
import json
import os
import shutil
import signal
import subprocess
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from hapnet.core.energy import accumulate_energy
from hapnet.record.reader import read_log
from hapnet.record.recode import encoder_input
from tests.cli.test_daemons import start_operator
from tests.procs import EXE, wait_for_line
from tests.results import load_result

JS = Path(__file__).parent.parent / "record" / "js"
SECONDS = 3.0


@pytest.fixture(scope="module")
def loopback_logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    log_dir = tmp_path_factory.mktemp("logs")
    done = subprocess.run(
        [EXE, "loopback", "--seconds", str(SECONDS), "--log-dir", str(log_dir), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return load_result(done.stdout), log_dir


def _replay(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, "replay", *args], capture_output=True, text=True, timeout=120)


def _paths(summary: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    tx = next(p for p in (summary["command"], summary["reflection"]) if p["direction"] == "tx")
    rx = next(p for p in (summary["command"], summary["reflection"]) if p["direction"] == "rx")
    return tx, rx


def test_every_datagram_appears_exactly_once_per_side(
    loopback_logs: tuple[dict[str, Any], Path],
) -> None:
    summaries, log_dir = loopback_logs
    logs = {role: read_log(log_dir / f"{role}.mcap") for role in ("operator", "teleoperator")}
    for role, log in logs.items():
        tx, rx = _paths(summaries[role])
        assert log.complete and not log.warning
        assert len(log.tx) == tx["sent"]
        keys = list(zip(log.tx.values["session"], log.tx.values["seq"], strict=True))
        assert len(set(keys)) == len(keys)
        assert Counter(log.rx.values["status"]) == Counter(rx["statuses"])
        assert sum(rx["statuses"].values()) == len(log.rx)
        assert summaries[role]["log"]["dropped"] == 0
    # what one side sent is, datagram for datagram, what the other logged as received
    for sender, receiver in (("operator", "teleoperator"), ("teleoperator", "operator")):
        with (log_dir / f"{sender}.mcap").open("rb") as f:
            topics = ["/hapnet/tx", "/hapnet/handshake"]
            sent = [
                json.loads(m.data)["datagram"]
                for _, ch, m in make_reader(f).iter_messages(topics=topics)
            ]
        with (log_dir / f"{receiver}.mcap").open("rb") as f:
            got = [
                json.loads(m.data)["datagram"]
                for _, ch, m in make_reader(f).iter_messages(topics=["/hapnet/rx"])
            ]
        assert Counter(got) - Counter(sent) == Counter(), "nothing received that was not sent"
        assert len(got) == len(set(got))
        assert all(base64.b64decode(d) for d in got)


def test_energies_recomputed_from_signals_match_the_energy_topic(
    loopback_logs: tuple[dict[str, Any], Path],
) -> None:
    _, log_dir = loopback_logs
    for role in ("operator", "teleoperator"):
        log = read_log(log_dir / f"{role}.mcap")
        # The encoder took a zero wave at each tick the overload policy skipped (none logged);
        # the decoder played nothing at them.
        ticks = log.energy.array("tick", np.int64)
        enc_in = accumulate_energy(np.zeros(1), encoder_input(log), 1e-3)[ticks]
        # The received wave is logged as played, after the passive wave filter (the default):
        # its energy stays under what the decoder's ledger paid out, at every prefix.
        played = accumulate_energy(np.zeros(1), log.signals.array("wave_in"), 1e-3)
        np.testing.assert_allclose(enc_in, log.energy.array("enc_in_j"), rtol=1e-12, atol=1e-15)
        debit = log.energy.array("dec_out_j")
        assert (played <= debit * (1 + 1e-12) + 1e-15).all()
        # Without the filter the two are equal to ~1e-15 (tests/record/test_recorder.py).
        assert (played[-1] < debit[-1] * (1 - 1e-9)).all(), "the default filter took energy out"
        assert (log.energy.array("dec_credit_j") - log.energy.array("dec_out_j") >= 0).all()


def test_files_pass_mcap_validation_and_never_hold_the_key(
    loopback_logs: tuple[dict[str, Any], Path],
) -> None:
    from hapnet.keys import LOOPBACK_KEY

    _, log_dir = loopback_logs
    for role in ("operator", "teleoperator"):
        with (log_dir / f"{role}.mcap").open("rb") as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None
            count = sum(1 for _ in reader.iter_messages())
            assert count == summary.statistics.message_count
            assert summary.chunk_indexes and all(
                c.compression == "zstd" for c in summary.chunk_indexes
            )
            texts = [m.data for _, _, m in reader.iter_messages()]
        blob = b"".join(texts)
        for form in (LOOPBACK_KEY, LOOPBACK_KEY.hex().encode(), base64.b64encode(LOOPBACK_KEY)):
            assert form not in blob


def test_an_independent_reader_reads_them(loopback_logs: tuple[dict[str, Any], Path]) -> None:
    if not (JS / "node_modules" / "@mcap" / "core").is_dir():
        if os.environ.get("HAPNET_CI"):
            pytest.fail("CI must install the TypeScript reader: npm ci --prefix tests/record/js")
        pytest.skip("TypeScript MCAP reader not installed: npm ci --prefix tests/record/js")
    node = shutil.which("node")
    assert node is not None, "node is needed for the independent reader"
    summaries, log_dir = loopback_logs
    for role in ("operator", "teleoperator"):
        path = log_dir / f"{role}.mcap"
        done = subprocess.run(
            [node, str(JS / "read.mjs"), str(path)], capture_output=True, text=True, timeout=60
        )
        assert done.returncode == 0, done.stderr
        seen = json.loads(done.stdout)  # the JS reader's own output, not a result
        log = read_log(path)
        assert seen["profile"] == "hapnet"
        assert seen["messageCount"] == log.messages == sum(seen["topics"].values())
        # One record per tick run: the overload policy's skipped ticks have none (a busy machine).
        ran = round(SECONDS * 1000) - summaries[role]["overruns"]["skipped_ticks"]
        assert summaries[role]["ticks"] == round(SECONDS * 1000)
        assert seen["topics"]["/hapnet/energy"] == len(log.energy) == ran
        assert seen["topics"]["/hapnet/tx"] == _paths(summaries[role])[0]["sent"]
        assert seen["config"]["role"] == role
        assert {s["type"] for s in seen["schemas"].values()} == {"object"}


def test_replay_report_matches_the_live_summary(
    loopback_logs: tuple[dict[str, Any], Path],
) -> None:
    summaries, log_dir = loopback_logs
    done = _replay(str(log_dir / "operator.mcap"), str(log_dir / "teleoperator.mcap"), "--json")
    assert done.returncode == 0, done.stderr
    report = load_result(done.stdout)
    assert report["passive"] is True
    for role in ("operator", "teleoperator"):
        live, side = summaries[role], report["sides"][role]
        for key in ("ticks", "seconds", "codec", "k", "watchdog_trips", "tick_lateness_us"):
            assert side[key] == live[key], key
        assert side["rtt_ms"] == pytest.approx(live["rtt_ms"])
        for name in ("command", "reflection"):
            for key, value in live[name].items():
                if value is None and key in ("bitrate_per_second_bps", "cr_measured"):
                    continue  # measured from the log only
                assert side[name][key] == value, (role, name, key)
    for name, path in report["paths"].items():
        # Not "nothing lost": a busy machine may drop loopback datagrams. What the two logs say
        # arrived is what the receiver counted live, none is altered, and the path stays passive
        # whatever was lost.
        _, receiver_rx = _paths(summaries[path["receiver"]])
        assert path["delivered"] == receiver_rx["received"], name
        assert path["sent"] == _paths(summaries[path["sender"]])[0]["sent"], name
        assert path["energy_claims_altered"] == 0, name
        assert path["passive"] is True and min(path["min_margin_j"]) >= 0


def test_replay_text_plot_and_recode(loopback_logs: tuple[dict[str, Any], Path]) -> None:
    summaries, log_dir = loopback_logs
    png = log_dir / "replay.png"
    done = _replay(str(log_dir / "operator.mcap"), "--plot", str(png), "--recode", "ids:k=5")
    assert done.returncode == 0, done.stderr
    assert "passivity: PASSIVE" in done.stdout
    assert "ids k=5" in done.stdout and "eds k=10" in done.stdout
    assert png.stat().st_size > 10_000
    done = _replay(str(log_dir / "operator.mcap"), "--recode", "ids:k=5", "--json")
    recode = load_result(done.stdout)["recode"][0]
    check = recode["reproduces_log"]
    start = summaries["operator"]["session"]["first_session_tick"]
    ticks_on_the_wire = round(SECONDS * 1000) - start
    assert check["identical"] == check["frames_logged"] == ticks_on_the_wire // 10
    assert recode["recoded"]["frames"] == ticks_on_the_wire // 5
    assert min(recode["recoded"]["min_margin_j"]) >= 0


def test_replay_rejects_bad_arguments_clearly(loopback_logs: tuple[dict[str, Any], Path]) -> None:
    _, log_dir = loopback_logs
    op = str(log_dir / "operator.mcap")
    done = _replay(op, "--recode", "eds:q=3")
    assert done.returncode != 0 and "recode" in done.stderr and "CODEC:k=K" in done.stderr
    done = _replay(op, op)
    assert done.returncode != 0 and "one operator's and one teleoperator's" in done.stderr


def _start_operator(key_file: Path, log: Path) -> subprocess.Popen[str]:
    return start_operator(key_file, "--log", str(log))


def _wait_for_ticks(proc: subprocess.Popen[str], log: Path, size: int) -> None:
    deadline = time.monotonic() + 30
    while not (log.exists() and log.stat().st_size > size):
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline, "the log never grew"
        time.sleep(0.1)


def test_sigkill_of_daemon_and_writer_leaves_a_readable_file(
    tmp_path: Path, key_file: Path
) -> None:
    log = tmp_path / "op.mcap"
    proc = _start_operator(key_file, log)
    _wait_for_ticks(proc, log, 150_000)  # at least one flushed chunk (flushes are 1 s apart)
    os.killpg(proc.pid, signal.SIGKILL)  # the daemon and its writer, like systemd's final kill
    proc.wait(timeout=10)
    done = _replay(str(log), "--json")
    assert done.returncode == 0, done.stderr
    assert "ends early" in done.stderr
    side = load_result(done.stdout)["sides"]["operator"]
    assert side["complete"] is False and side["ticks"] >= 1000


def test_sigkill_of_the_daemon_alone_leaves_a_complete_file(tmp_path: Path, key_file: Path) -> None:
    log = tmp_path / "op.mcap"
    proc = _start_operator(key_file, log)
    _wait_for_ticks(proc, log, 150_000)
    proc.kill()  # the writer sees its input end and finishes the file
    proc.wait(timeout=10)
    deadline = time.monotonic() + 20
    while read_log(log).complete is False:
        assert time.monotonic() < deadline, "the writer never finished the file"
        time.sleep(0.2)
    assert len(read_log(log).energy) >= 1000


def test_sigterm_closes_the_log_cleanly_and_never_overwrites(
    tmp_path: Path, key_file: Path
) -> None:
    log = tmp_path / "op.mcap"
    log.write_bytes(b"keep me")
    proc = _start_operator(key_file, log)
    written = tmp_path / "op-1.mcap"
    _wait_for_ticks(proc, written, 50_000)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert log.read_bytes() == b"keep me"
    summary = load_result(out)
    data = read_log(written)
    assert data.complete and not data.warning
    assert len(data.energy) == summary["ticks"] - summary["overruns"]["skipped_ticks"]
    assert int(data.energy.array("tick")[-1]) + 1 == summary["ticks"]
    assert summary["log"]["written"] == data.messages and summary["log"]["dropped"] == 0


def test_long_files_show_a_progress_bar(
    loopback_logs: tuple[dict[str, Any], Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from click.testing import CliRunner
    from hapnet.cli import replay_cmd
    from hapnet.cli.main import main

    _, log_dir = loopback_logs
    monkeypatch.setattr(replay_cmd, "_PROGRESS_BYTES", 0)
    result = CliRunner().invoke(main, ["replay", str(log_dir / "operator.mcap")])
    assert result.exit_code == 0, result.output
    assert "reading operator.mcap" in result.output + (result.stderr or "")
    monkeypatch.setattr(replay_cmd, "_PROGRESS_BYTES", 1 << 40)
    result = CliRunner().invoke(main, ["replay", str(log_dir / "operator.mcap")])
    assert "reading operator.mcap" not in result.output + (result.stderr or "")


def test_a_frozen_writer_never_stalls_the_control_loop(tmp_path: Path, key_file: Path) -> None:
    log = tmp_path / "op.mcap"
    proc = start_operator(key_file, "--log", str(log), "--seconds", "4")
    _wait_for_ticks(proc, log, 1000)
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
    assert len(children) == 1, "one writer process"
    writer = int(children[0])
    os.kill(writer, signal.SIGSTOP)  # the disk (or the writer) stops keeping up for 2 s
    time.sleep(2.0)
    os.kill(writer, signal.SIGCONT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, err  # no teleoperator: the link never carried data both ways
    assert "the link never carried data both ways" in err
    summary = load_result(out)
    assert summary["ticks"] == 4000, "the loop kept its rate"
    assert summary["log"]["dropped"] == 0, "2 s fit in the pipe and the buffer"
    data = read_log(log)
    ticks = [int(t) for t in data.energy.array("tick")]
    skipped = summary["overruns"]["skipped_ticks"]
    assert data.complete and len(ticks) == 4000 - skipped and ticks[-1] == 3999
    assert ticks == sorted(set(ticks)), "every tick run logged once, in order"


def test_end_to_end_margin_needs_no_clock_sync(
    loopback_logs: tuple[dict[str, Any], Path],
) -> None:
    from hapnet.record.report import run_report

    _, log_dir = loopback_logs
    logs = [read_log(log_dir / f"{r}.mcap") for r in ("operator", "teleoperator")]
    before = run_report(logs).paths
    # The teleoperator's clock 80 ms behind the operator's (far more than any transit here).
    to = logs[1]
    for columns in (to.energy, to.rx, to.tx, to.signals):
        columns.time_ns = [t - 80_000_000 for t in columns.time_ns]
    after = run_report(logs).paths
    for name in ("command", "reflection"):
        assert after[name].min_margin_j == before[name].min_margin_j
        assert after[name].final_margin_j == before[name].final_margin_j
        assert after[name].passive is True
        assert min(before[name].min_margin_j) >= 0


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A 256 KiB tmpfs (root: this suite's machine), unmounted afterwards."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True
    )
    if made.returncode != 0:  # CI runs as root and must run it (HAPNET_CI: fail, not skip)
        reason = f"cannot mount a tmpfs here: {made.stderr.decode().strip()}"
        if os.environ.get("HAPNET_CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_a_full_disk_stops_the_log_not_the_link(tiny_disk: Path, key_file: Path) -> None:
    # Raw at 1 kHz fills 256 KiB in a few seconds: the writer hits ENOSPC, says why and exits;
    # the daemon says so once, counts it, and runs to its end without its log.
    log = tiny_disk / "op.mcap"
    proc = start_operator(key_file, "--log", str(log), "--codec", "raw", "--seconds", "60")
    said = wait_for_line(proc, "the log stopped")
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    err = said + err
    assert "Traceback" not in err
    assert (
        err.count("the log stopped: No space left on device; the link goes on without its log") == 1
    )
    summary = load_result(out)
    assert summary["log"]["failure"] == "the log stopped: No space left on device"
    assert summary["events"]["LogFailed"] == 1
    assert summary["ticks"] > 0
