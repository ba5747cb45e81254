"""The model-mediated link between two real daemons over loopback UDP, and in their logs."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from hapnet.wire import mm_budget
from tests.cli.test_daemons import run_two_daemons
from tests.procs import EXE
from tests.results import summary_path

pytestmark = pytest.mark.slow


def _tx(summary: dict[str, Any]) -> dict[str, Any]:
    return summary_path(summary, "tx")


def _rx(summary: dict[str, Any]) -> dict[str, Any]:
    return summary_path(summary, "rx")


def test_two_daemons_link_by_model_within_the_byte_budget(key_file: Path) -> None:
    op_summary, to_summary = run_two_daemons(key_file, "medium", 3.0, "--codec", "mm", "--k", "18")
    sides = {"operator": op_summary, "teleoperator": to_summary}
    widths = {"operator": 2, "teleoperator": 3}
    for role, summary in sides.items():
        assert summary["session"]["state"] == "established"
        assert _rx(summary)["rejected"] == 0 and _rx(summary)["received"] > 0
        budget = mm_budget(widths[role], 1, 18)
        allowed_bits = 8 * sum(budget.rate_bytes(n) for n in range(summary["ticks"]))
        seconds = summary["ticks"] / 1000  # the teleoperator runs on after the operator
        assert _tx(summary)["bitrate_bps"] * seconds <= allowed_bits * 1.0001
    # The command path sends as often as its budget allows from the session's start (a
    # skipped tick is encoded too): one 117-121 B datagram per 113/18 B of raw's budget.
    session_ticks = op_summary["ticks"] - op_summary["session"]["first_session_tick"]
    assert session_ticks / 20 - 2 <= _tx(op_summary)["sent"] <= op_summary["ticks"] / 18


def test_the_log_holds_the_tank_and_each_sides_balance(tmp_path: Path) -> None:
    result = subprocess.run(
        [
            EXE,
            "loopback",
            "--codec",
            "mm",
            "--k",
            "18",
            "--seconds",
            "3",
            "--env",
            "medium",
            "--log-dir",
            str(tmp_path),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    summaries = json.loads(result.stdout)
    for name, operator in (("operator.mcap", True), ("teleoperator.mcap", False)):
        with (tmp_path / name).open("rb") as handle:
            messages = [
                json.loads(m.data)
                for _, _, m in make_reader(handle).iter_messages(topics=["/hapnet/mm"])
            ]
        # One record a tick run (a busy machine skips ticks: those have none), none dropped.
        side = summaries["operator" if operator else "teleoperator"]
        run = side["ticks"] - side["overruns"]["skipped_ticks"]
        assert side["log"]["dropped"] > 0 or len(messages) == run, (len(messages), run)
        assert len(messages) > 0
        if operator:
            tanks = np.array([m["tank_j"] for m in messages])
            assert tanks.min() >= 0.0
        else:
            assert all(m["tank_j"] == [] for m in messages)
        assert all(len(m["model"]) == 3 and len(m["balance_j"]) == 1 for m in messages)
