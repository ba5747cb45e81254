"""deploy/: the profiles and hapnet-link's tc commands; the namespace lab end to end."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hapnet.netlab import PROFILES, Lab, PairRun, Profile, get_profile, run_pair, tc_commands
from hapnet.record.reader import read_log
from hapnet.record.report import run_report
from tests.results import check_result, load_result, summary_path

DEPLOY = Path(__file__).parents[2] / "deploy"
LINK = DEPLOY / "netem" / "hapnet-link"


def _conf_profiles() -> dict[str, Profile]:
    profiles = {}
    for line in (DEPLOY / "netem" / "profiles.conf").read_text().splitlines():
        fields = line.split()
        if fields and not line.startswith("#"):
            name, *numbers = fields
            profiles[name] = Profile(name, *(float(v) for v in numbers))
    return profiles


def test_the_script_and_the_lab_share_one_profile_table() -> None:
    assert _conf_profiles() == PROFILES


@pytest.mark.parametrize("name", list(PROFILES))
@pytest.mark.parametrize("rate_only", [False, True])
def test_hapnet_link_runs_exactly_the_labs_tc_commands(name: str, rate_only: bool) -> None:
    args = [str(LINK), "apply", "eth9", name, "--dry-run"] + (["--rate-only"] if rate_only else [])
    done = subprocess.run(args, capture_output=True, text=True, check=True)
    assert done.stdout.splitlines() == tc_commands(get_profile(name), "eth9", not rate_only)


def test_hapnet_link_refuses_an_unknown_profile_by_name() -> None:
    done = subprocess.run([str(LINK), "apply", "eth9", "nope"], capture_output=True, text=True)
    assert done.returncode == 2 and "unknown profile 'nope'" in done.stderr
    assert "cap200k" in done.stderr


def _show(lab: Lab) -> str:
    return lab.qdiscs(lab.op_ns, lab.op_dev)


def test_hapnet_link_applies_a_cap_in_a_namespace(namespaces: None) -> None:
    with Lab(get_profile("clean")) as lab:
        base = ["ip", "netns", "exec", lab.op_ns, str(LINK)]
        subprocess.run([*base, "apply", lab.op_dev, "cap200k"], check=True, capture_output=True)
        assert "tbf" in _show(lab) and "200Kbit" in _show(lab)
        done = subprocess.run([*base, "apply", lab.op_dev, "wan20"], capture_output=True, text=True)
        if lab.netem:
            assert done.returncode == 0 and "netem" in _show(lab)
        else:
            assert done.returncode == 2 and "no netem" in done.stderr and "impair" in done.stderr
        subprocess.run([*base, "clear", lab.op_dev], check=True, capture_output=True)
        assert "tbf" not in _show(lab) and "netem" not in _show(lab)


def _namespaces() -> str:
    return subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout


def test_the_lab_tears_down_even_after_a_failure(namespaces: None) -> None:
    with pytest.raises(RuntimeError, match="boom"), Lab(get_profile("cap200k")) as lab:
        names = (lab.op_ns, lab.to_ns)
        assert all(n in _namespaces() for n in names)
        assert "200Kbit" in _show(lab) and "200Kbit" in lab.qdiscs(lab.to_ns, lab.to_dev)
        lab.spawn(lab.op_ns, ["sleep", "300"])
        raise RuntimeError("boom")
    assert not any(n in _namespaces() for n in names)
    assert all(p.poll() is not None for p in lab.processes)


def _rx(summary: dict[str, Any]) -> dict[str, Any]:
    return summary_path(summary, "rx")


def _tx(summary: dict[str, Any]) -> dict[str, Any]:
    return summary_path(summary, "tx")


def _offsets(path: Path) -> set[int]:
    log = read_log(path)
    started = log.energy.array("playout_started", bool)
    assert started.any()
    return set(log.energy.array("playout_offset_ticks", np.int64)[started].tolist())


def _lab_run(profile: str, key_file: Path, tmp_path: Path, **kwargs: Any) -> dict[str, Any]:
    with Lab(get_profile(profile)) as lab:
        result: dict[str, Any] = run_pair(
            lab, str(key_file), PairRun(log_dir=str(tmp_path), **kwargs)
        )
    for part in ("operator", "teleoperator", "relay"):
        if part in result:
            check_result(result[part])  # each process's --json is a valid result
    return result


def test_raw_overflows_a_200_kbit_cap_counted_passive_and_safe(
    namespaces: None, key_file: Path, tmp_path: Path
) -> None:
    result = _lab_run("cap200k", key_file, tmp_path, codec="raw", k=1, seconds=4.0)
    for role in ("operator", "teleoperator"):
        s = result[role]
        rx, tx = _rx(s), _tx(s)
        # From the handshake on (the teleoperator runs until the operator's 4 s are over).
        on_the_wire = s["ticks"] - s["session"]["first_session_tick"]
        # The rate while sending: a busy machine may finish the handshake late (a README check
        # saw the session start at tick 923, and 683 kbit/s over the whole 4 s).
        sending_rate_bps = tx["bitrate_bps"] * s["seconds"] / (on_the_wire / 1000.0)
        assert abs(tx["sent"] - on_the_wire) <= 2, "one per tick, and the goodbye"
        assert sending_rate_bps > 700e3, "raw: 4x the cap"
        assert rx["lost"] > 0.5 * (rx["received"] + rx["lost"]), "the cap drops most, counted"
        assert rx["bitrate_bps"] < 200e3 * 1.05
        assert min(tx["min_margin_j"]) >= 0 and min(rx["min_margin_j"]) >= 0
        log = read_log(tmp_path / f"{role}.mcap")
        force = log.signals.array("force_n")
        assert np.isfinite(force).all() and np.abs(force).max() < 312, "within the actuator"
        credit, out = log.energy.array("dec_credit_j"), log.energy.array("dec_out_j")
        assert (credit - out >= 0).all()
    report = run_report([read_log(tmp_path / f"{r}.mcap") for r in ("operator", "teleoperator")])
    assert all(p.passive for p in report.paths.values())


@pytest.mark.parametrize("codec", ["eds", "ids"])
def test_compressed_fits_the_cap_with_zero_loss_and_constant_delay(
    namespaces: None, key_file: Path, tmp_path: Path, codec: str
) -> None:
    result = _lab_run("cap200k", key_file, tmp_path, codec=codec, k=10, seconds=4.0)
    for role in ("operator", "teleoperator"):
        rx = _rx(result[role])
        assert rx["lost"] == 0 and rx["rejected"] == 0
        # Late is not lost: a frame behind a tick stall of this shared 2-core VM longer than the
        # 5 ms margin over the link's lowest transit. How many is timing (docs/timing.md: 0-2 in
        # 400 on a quiet machine, 6 with the test suite on the other core), so only a bound that
        # no stall pattern of a working loop reaches is asserted here.
        assert rx["late"] <= 0.1 * rx["received"]
        assert rx["slips"] == 0 and rx["bitrate_bps"] < 100e3
        assert len(_offsets(tmp_path / f"{role}.mcap")) == 1, "one playout offset: constant delay"


def test_impairment_relay_20ms_5ms_5pct_loss_stays_passive_with_constant_delay(
    namespaces: None, key_file: Path, tmp_path: Path
) -> None:
    result = _lab_run("wan20", key_file, tmp_path, codec="eds", k=10, seconds=6.0, margin_ms=12.0)
    with Lab(get_profile("wan20")) as lab:
        uses_relay = lab.uses_relay
    assert ("relay" in result) == uses_relay
    if uses_relay:
        relay = result["relay"]
        assert result["notes"] and "no netem" in result["notes"][0]
        for direction in ("up", "down"):
            lost = relay[direction]["lost"] / relay[direction]["received"]
            assert 0.02 < lost < 0.09, "about 5 % lost each way"
    for role in ("operator", "teleoperator"):
        s = result[role]
        assert min(_tx(s)["min_margin_j"]) >= 0 and min(_rx(s)["min_margin_j"]) >= 0
        assert _rx(s)["lost"] > 0 and _rx(s)["slips"] == 0
        # Two 20 ms paths at least (the relay's delay); how much more is the relay's timing on
        # a busy machine (90 ms p50 seen beside the rest of the suite), measured in bench_lab.
        assert s["rtt_ms"]["p50"] > 35, "two 20 ms paths"
        assert len(_offsets(tmp_path / f"{role}.mcap")) == 1
    report = run_report([read_log(tmp_path / f"{r}.mcap") for r in ("operator", "teleoperator")])
    assert report.passive and all(p.passive for p in report.paths.values())


def test_hapnet_lab_command_prints_both_sides_and_the_relay(namespaces: None) -> None:
    exe = shutil.which("hapnet") or "hapnet"
    done = subprocess.run(
        [exe, "lab", "--profile", "wan20", "--seconds", "2", "--margin-ms", "12"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert "wan20: no cap, delay 20 ± 5 ms, loss 5 %" in done.stdout
    assert "operator" in done.stdout and "teleoperator" in done.stdout
    with Lab(get_profile("wan20")) as lab:
        uses_relay = lab.uses_relay
    if uses_relay:
        assert "no netem" in done.stderr and "up (to forward)" in done.stdout
    as_json = subprocess.run(
        [exe, "lab", "--profile", "wan20", "--seconds", "1", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert as_json.returncode == 0, as_json.stderr
    lab_result = load_result(as_json.stdout)
    assert lab_result["profile"] == "wan20" and (lab_result["relay"] is not None) == uses_relay
    assert not any(n.startswith(("hnop", "hnto")) for n in _namespaces().split())
