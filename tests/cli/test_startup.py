"""``hapnet --version`` and ``--help`` import nothing heavy, and the lazily listed commands are
the commands that run."""

from __future__ import annotations

import subprocess
import sys

import click
import pytest
from hapnet.cli import main as cli_main

PROBE = """
import sys
sys.argv = ["hapnet", *{args!r}]
try:
    from hapnet.cli.main import main
    main()
except SystemExit:
    pass
heavy = sorted(m for m in {heavy!r} if m in sys.modules)
print("HEAVY", ",".join(heavy))
"""
HEAVY = ("numpy", "msgpack", "cryptography", "mcap", "hapnet.core", "hapnet.endpoint", "asyncio")


@pytest.mark.parametrize("args", [["--version"], ["--help"], []])
def test_version_and_help_import_nothing_heavy(args: list[str]) -> None:
    done = subprocess.run(
        [sys.executable, "-c", PROBE.format(args=args, heavy=HEAVY)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "HEAVY ", done.stdout


def test_each_listed_short_help_is_the_commands_own() -> None:
    group = cli_main.main
    context = click.Context(group)
    for name, (_, _, short_help) in cli_main.COMMANDS.items():
        command = group.get_command(context, name)
        assert command is not None and command.name == name
        assert command.get_short_help_str(limit=10_000) == short_help, name


def test_the_help_listing_is_clicks_own() -> None:
    """The listing from stored short help reads exactly as click's listing of the commands."""
    lazy = cli_main.main
    context = click.Context(lazy, info_name="hapnet")
    eager = click.Group(name="hapnet")
    for name in lazy.list_commands(context):
        command = lazy.get_command(context, name)
        assert command is not None
        eager.add_command(command)
    texts = []
    for group in (lazy, eager):
        formatter = context.make_formatter()
        group.format_commands(context, formatter)
        texts.append(formatter.getvalue())
    assert texts[0] == texts[1]
    assert "operator" in texts[0] and "replay" in texts[0]


def test_an_unknown_command_is_named() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "hapnet.cli.main", "operater"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and "No such command 'operater'" in done.stderr


def test_a_daemon_loads_neither_the_mcap_library_nor_package_metadata() -> None:
    """The writer process writes MCAP, not the daemon; entry points are read only when a device
    is looked up by name (each cost tens of ms of every daemon's start)."""
    probe = (
        "import sys; import hapnet.cli.daemon_cmd; "
        "print(sorted(m for m in ('mcap', 'email', 'importlib.metadata') if m in sys.modules))"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
