"""The event codecs registered everywhere: ``hapnet codec``, ``simulate``, the daemons over real
UDP with their logs, and ``replay --recode`` (``perceive`` takes any registered codec, see
tests/perceive)."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from hapnet.cli.main import main

from hapnet.core.offline import run_codec
from tests.procs import EXE
from tests.results import load_result


@pytest.mark.parametrize(("codec", "k"), [("db", 10), ("dbp", 10), ("edsev", 10), ("edslin", 11)])
def test_codec_command(tmp_path: Path, codec: str, k: int) -> None:
    x = np.random.default_rng(4).standard_normal((400, 2)) * 0.3
    np.save(tmp_path / "in.npy", x)
    args = ["codec", codec, "--k", str(k), str(tmp_path / "in.npy"), str(tmp_path / "out.npy")]
    result = CliRunner().invoke(main, [*args, "--json"])
    assert result.exit_code == 0, result.output
    summary = load_result(result.stdout)
    assert min(summary["min_margin_j"]) >= 0 and summary["frames"] > 0
    # Every frame is counted under one of the codec's modes (db: deadband or keep-alive).
    assert sum(sum(counts) for counts in summary["modes"].values()) == summary["frames"] * 2
    np.testing.assert_array_equal(np.load(tmp_path / "out.npy"), run_codec(codec, x, k).output)


def test_simulate_reports_the_peak_rate() -> None:
    args = ["simulate", "--codec", "edsev", "--k", "10", "--env", "medium", "--seconds", "3"]
    result = CliRunner().invoke(main, [*args, "--json"])
    assert result.exit_code == 0, result.output
    rep = load_result(result.stdout)
    for path in rep["paths"].values():
        # The bucket: at most BURST (5) + 100/10 frames in any 100 ms.
        assert 0 < path["peak_frames_100ms"] <= 15
        assert path["cr"] >= 10 * 3000 / (3000 + 10 * 5)
    assert rep["passive"] is True


def _loopback(codec: str, k: int, log_dir: Path) -> dict[str, Any]:
    """Two seconds of ``hapnet loopback`` with ``codec`` logging to ``log_dir``; both sides'
    summaries, once each accepted every datagram and kept both paths passive."""
    args = ["loopback", "--codec", codec, "--k", str(k), "--seconds", "2", "--json"]
    done = subprocess.run(
        [EXE, *args, "--log-dir", str(log_dir)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    both: dict[str, Any] = load_result(done.stdout)
    for side in (both["operator"], both["teleoperator"]):
        paths = (side["command"], side["reflection"])
        tx = next(p for p in paths if p["direction"] == "tx")
        rx = next(p for p in paths if p["direction"] == "rx")
        assert side["codec"] == codec and tx["sent"] > 0
        assert rx["rejected"] == 0 and rx["received"] > 0, rx["statuses"]
        assert min(tx["min_margin_j"]) >= 0 and min(rx["min_margin_j"]) >= 0
    return both


def _recode(log: Path, spec: str) -> dict[str, Any]:
    """``hapnet replay LOG --recode SPEC``'s first recode result."""
    done = subprocess.run(
        [EXE, "replay", str(log), "--recode", spec, "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    result: dict[str, Any] = load_result(done.stdout)["recode"][0]
    return result


def test_the_passive_deadband_runs_between_the_daemons(tmp_path: Path) -> None:
    """dbp over the wire (codec 7): every datagram accepted, both paths passive, and every
    frame the teleoperator logged is the one the codec recomputes from its logged input."""
    _loopback("dbp", 10, tmp_path)
    check = _recode(tmp_path / "teleoperator.mcap", "dbp:k=10")["reproduces_log"]
    assert check["frames_logged"] > 0 and check["identical"] == check["frames_logged"]


def test_daemons_and_replay_recode(tmp_path: Path) -> None:
    both = _loopback("edsev", 10, tmp_path)
    for side in (both["operator"], both["teleoperator"]):
        tx = next(p for p in (side["command"], side["reflection"]) if p["direction"] == "tx")
        assert tx["sent"] <= 5 + 2000 // 10
    recode = _recode(tmp_path / "operator.mcap", "edslin:k=11")
    check = recode["reproduces_log"]
    assert check["frames_logged"] > 0
    # Every frame sent is the recomputed one; a stall longer than the watchdog on a busy
    # machine sends only the newest of its frames, and those left out are counted as unsent.
    assert check["identical"] == check["frames_logged"]
    assert check["frames_recomputed"] == check["frames_logged"] + check["unsent"]
    operator = both["operator"]
    if operator["log"]["dropped"] == 0:  # a writer that kept up logged every frame sent
        # (a stall before the first session drops frames that no session would have carried)
        assert check["unsent"] <= operator["link"]["stall_frames_dropped"]
    assert recode["recoded"]["codec"] == "edslin" and min(recode["recoded"]["min_margin_j"]) >= 0
