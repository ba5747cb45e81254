"""deploy/: the systemd units verify, and their ExecStart lines and the TOML examples are valid."""

from __future__ import annotations

import configparser
import shlex
import shutil
import subprocess
from pathlib import Path

import click
import pytest
from hapnet.cli.main import main

from hapnet.aio.realtime import DEFAULT_PRIORITY
from hapnet.config import load_config

DEPLOY = Path(__file__).parents[2] / "deploy"
ROLES = ("operator", "teleoperator")


def _unit(role: str) -> configparser.RawConfigParser:
    parser = configparser.RawConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read(DEPLOY / "systemd" / f"hapnet-{role}.service")
    return parser


@pytest.mark.parametrize("role", ROLES)
def test_units_have_restart_a_dedicated_user_and_sandboxing(role: str) -> None:
    service = _unit(role)["Service"]
    assert service["Restart"] == "on-failure" and service["User"] == "hapnet"
    for key in ("NoNewPrivileges", "ProtectSystem", "ProtectHome", "PrivateTmp"):
        assert service[key] in ("yes", "strict"), key
    assert service["CapabilityBoundingSet"] == ""
    assert service["LoadCredential"] == "link.key:/etc/hapnet/link.key"
    sysusers = (DEPLOY / "systemd" / "hapnet.sysusers.conf").read_text()
    assert "u hapnet " in sysusers


@pytest.mark.parametrize("role", ROLES)
def test_units_let_the_tick_thread_be_real_time(role: str) -> None:
    service = _unit(role)["Service"]
    assert "RestrictRealtime" not in service, "it rules out SCHED_FIFO"
    assert service["CPUSchedulingPolicy"] == "fifo"
    assert service["CPUSchedulingResetOnFork"] == "yes", "the log writer must not inherit FIFO"
    assert int(service["LimitRTPRIO"]) >= DEFAULT_PRIORITY  # the thread raises itself to it
    assert service["LimitMEMLOCK"] == "infinity"  # mlockall(MCL_FUTURE) needs no ceiling


@pytest.mark.parametrize("role", ROLES)
def test_execstart_parses_as_a_hapnet_command(role: str, tmp_path: Path) -> None:
    argv = shlex.split(_unit(role)["Service"]["ExecStart"])
    assert argv[0] == "/opt/hapnet/bin/hapnet" and argv[1] == role
    args = [a.replace("%d", str(tmp_path)).replace("%L", str(tmp_path)) for a in argv[2:]]
    args = [str(DEPLOY / f"{role}.toml") if a == f"/etc/hapnet/{role}.toml" else a for a in args]
    command = main.get_command(click.Context(main), role)
    assert command is not None
    context = command.make_context(role, args)  # parses and type-checks every option
    assert context.params["key_file"] == f"{tmp_path}/link.key"
    assert context.params["log"] == f"{tmp_path}/hapnet/{role}.mcap"


@pytest.mark.parametrize("role", ROLES)
def test_systemd_analyze_verify_is_clean(role: str, tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed")
    exe = shutil.which("hapnet")
    assert exe is not None
    text = (DEPLOY / "systemd" / f"hapnet-{role}.service").read_text()
    unit = tmp_path / f"hapnet-{role}.service"
    unit.write_text(text.replace("/opt/hapnet/bin/hapnet", exe))
    done = subprocess.run(
        [analyze, "verify", "--man=no", str(unit)], capture_output=True, text=True, timeout=60
    )
    problems = [line for line in done.stderr.splitlines() if unit.name in line or "Failed" in line]
    assert done.returncode == 0 and not problems, done.stderr


@pytest.mark.parametrize("role", ROLES)
def test_example_configs_load(role: str) -> None:
    config = load_config(DEPLOY / f"{role}.toml", role, {})
    assert config.codec == "eds" and config.k == 10


def test_deploy_readme_names_only_commands_that_exist() -> None:
    text = (DEPLOY / "README.md").read_text()
    for command in ("keygen", "operator", "teleoperator", "impair", "replay", "lab"):
        assert f"hapnet {command}" in text and command in main.list_commands(click.Context(main))
    done = subprocess.run(
        [str(DEPLOY / "netem" / "hapnet-link"), "list"], capture_output=True, text=True, check=True
    )
    for name in ("cap200k", "wan20", "cap200k-wan20", "mobile"):
        assert name in done.stdout and name in text
