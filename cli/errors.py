"""How the commands report bad input: one place, one wording, one exit code.

Exit codes (README "Exit codes"): 0 done; 1 a runtime failure (a port that cannot be bound, a
handshake refused, a health verdict); 2 a usage error: a bad flag, a bad value (named as the
user typed it, with its allowed range), a config file that cannot be read or holds a bad value.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import click

from hapnet.errors import ECHO_CHARS, ConfigError, ConfigFileError, HapnetError

K_HELP = (
    "Samples per sent value for raw, iDS and eDS (its compression ratio); a threshold in % for "
    "db and a token budget for edsev and edslin ('hapnet codec --help' lists them) "
    "[the codec's: 10; raw: 1]."
)
"""What ``--k`` means, for every command that takes it."""

FIELD_FLAGS = {
    "b_n_s_per_m": "--b",
    "b": "--b",
    "observer.noise_scale": "--noise-scale",
    "noise_scale": "--noise-scale",
    "observer.vibration_margin_db": "--vibration-margin-db",
    "vibration_margin_db": "--vibration-margin-db",
    "levels_cr": "--levels",
    "levels_text": "--levels",
    "exit_on_dead_link_s": "--exit-on-dead-link",
}
"""Fields whose flag is not ``--`` plus the field's name with dashes."""


def flag_of(field: str) -> str:
    """The flag a config field is set by (``margin_ms`` → ``--margin-ms``)."""
    return FIELD_FLAGS.get(field, "--" + field.replace("_", "-"))


def typed_options(ctx: click.Context | None = None) -> dict[str, object]:
    """The options the user typed on the command line (not defaults), by parameter name."""
    ctx = ctx or click.get_current_context(silent=True)
    if ctx is None:
        return {}
    source = click.core.ParameterSource.COMMANDLINE
    return {k: v for k, v in ctx.params.items() if ctx.get_parameter_source(k) == source}


def command_error(
    exc: HapnetError,
    typed: Mapping[str, object] | None = None,
    config_file: Path | None = None,
) -> click.ClickException:
    """The error to exit with for ``exc``. A bad value or config file is a usage error (exit 2):
    the value is named by the flag the user typed (``typed``: the options given, by field;
    by default read from click's context), with its allowed range, or by the config file it
    came from. Anything else is a runtime failure (exit 1) with its own message."""
    if isinstance(exc, ConfigFileError):
        return click.UsageError(str(exc))
    if not isinstance(exc, ConfigError):
        return click.ClickException(str(exc))
    typed = typed_options() if typed is None else typed
    flag = flag_of(exc.field)
    names = (exc.field, *(f for f, f_flag in FIELD_FLAGS.items() if f_flag == flag))
    given = [typed[name] for name in names if typed.get(name) is not None]
    if given:
        value = str(given[0])
        if len(value) > ECHO_CHARS:
            value = f"{value[: ECHO_CHARS - 1]}… ({len(value)} characters)"
        return click.UsageError(f"{flag} {value} {exc.problem}; allowed: {exc.allowed}")
    if config_file is not None:
        return click.UsageError(f"{config_file}: {exc}")
    return click.UsageError(str(exc))
