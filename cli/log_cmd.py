"""``hapnet log``: work on log files (``recover``)."""

from __future__ import annotations

from pathlib import Path

import click

from hapnet.record.recover import RecoverError, recover


@click.group(name="log")
def log_group() -> None:
    """Work on MCAP logs (hapnet replay reads them; Foxglove opens them)."""


@log_group.command(name="recover")
@click.argument("source", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("target", type=click.Path(dir_okay=False, path_type=Path))
def recover_command(source: Path, target: Path) -> None:
    """Rewrite SOURCE, a log cut short (SIGKILL, a power cut, a full disk), as a complete MCAP
    file TARGET that any MCAP reader opens (mcap's make_reader, Foxglove). Every message up to
    the last whole record is kept; TARGET must not exist (nothing is overwritten)."""
    try:
        found = recover(source, target)
    except RecoverError as exc:
        raise click.ClickException(str(exc)) from exc
    if found.complete:
        click.echo(f"{source} was complete; copied {found.messages} messages to {target}")
    else:
        click.echo(
            f"recovered {found.messages} messages on {found.channels} channels into {target}; "
            f"{source} ended early ({found.cut or 'no footer'})"
        )
