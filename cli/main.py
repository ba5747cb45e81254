"""``hapnet``: the command-line entry point. Each subcommand lives in its own module, imported
only when it runs: ``hapnet --version`` and ``hapnet --help`` load click and nothing heavy
(numpy, the codecs and the shell took ~0.5 s idle and 11 s on a loaded machine)."""

from __future__ import annotations

import atexit
import importlib
import os
import sys

import click

from hapnet import __version__

COMMANDS: dict[str, tuple[str, str, str]] = {
    "codec": (
        "codec_cmd",
        "codec",
        "Run CODEC over the wave signal IN and write the decoder output to OUT.",
    ),
    "simulate": (
        "simulate_cmd",
        "simulate",
        "Run the closed loop: operator, HSI, waves, codecs, link, TO and environment.",
    ),
    "perceive": (
        "perceive_cmd",
        "perceive",
        "Estimate perceptual detection thresholds CR_DT with a model observer.",
    ),
    "loopback": (
        "daemon_cmd",
        "loopback",
        "Run both daemons on 127.0.0.1 in one process, with the embedded (public) demo key.",
    ),
    "operator": (
        "daemon_cmd",
        "operator",
        "Run the operator daemon: a simulated hand on the haptic interface.",
    ),
    "teleoperator": (
        "daemon_cmd",
        "teleoperator",
        "Run the teleoperator daemon: a simulated robot and environment.",
    ),
    "keygen": (
        "daemon_cmd",
        "keygen",
        "Write a new random pre-shared key to PATH (mode 600; never overwrites).",
    ),
    "replay": (
        "replay_cmd",
        "replay",
        "Report on one log, or on the operator's and teleoperator's logs of one run (both paths "
        "end to end): packets, statuses, bit rates, CR, energy margins and the passivity verdict, "
        "late and lost packets, RTT and tick lateness.",
    ),
    "impair": (
        "impair_cmd",
        "impair",
        "Relay UDP both ways between clients and --forward, with delay, jitter, loss (random or "
        "bursty), duplication, reordering and a bandwidth cap, each direction seeded on its own.",
    ),
    "lab": (
        "lab_cmd",
        "lab",
        "Two hosts on one machine: two network namespaces joined by veth, the profile's cap as a "
        "tbf on each end, delay/jitter/loss by netem (or by hapnet impair where the kernel has no "
        "netem), the operator and the teleoperator inside.",
    ),
    "log": (
        "log_cmd",
        "log_group",
        "Work on MCAP logs (hapnet replay reads them; Foxglove opens them).",
    ),
}
"""Each subcommand: its module under ``hapnet.cli``, the command's name there, and its short
help as ``hapnet --help`` lists it (``tests/cli/test_startup.py`` holds each equal to the
command's own docstring)."""


class LazyGroup(click.Group):
    """A group whose subcommands are imported when looked up, listed from :data:`COMMANDS`."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        entry = COMMANDS.get(cmd_name)
        if entry is None:
            return None
        module = importlib.import_module(f"{__package__}.{entry[0]}")
        command: click.Command = getattr(module, entry[1])
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """click's own listing, from the stored short help (importing no subcommand)."""
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(len(name) for name in names)
        rows = [
            (name, click.Command(name, help=COMMANDS[name][2]).get_short_help_str(limit))
            for name in names
        ]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(
    cls=LazyGroup,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
)
@click.version_option(__version__, prog_name="hapnet")
def main() -> None:
    """Passive, compressed haptic telepresence over UDP.

    Velocity goes from the operator to the teleoperator and force comes back, as wave variables
    compressed by the passive codecs iDS and eDS at a fixed ratio k:1 (Kuschel, Kremer, Buss).
    """


FAST_EXIT_COMMANDS = frozenset({"operator", "teleoperator", "loopback"})
"""Commands whose process ends without the interpreter's teardown: after a daemon's summary
everything is closed (sockets, the log's writer has finished), and the teardown of numpy,
cryptography and the rest took ~110 ms here, most of the time from SIGTERM to exit."""


def console() -> None:
    """The ``hapnet`` script: :func:`main`; a daemon's process then exits at once."""
    try:
        main()
    except SystemExit as exc:
        if FAST_EXIT_COMMANDS.intersection(sys.argv[1:2]):
            # atexit handlers first: a device SDK often releases its hardware in one.
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
            code = exc.code
            os._exit(code if isinstance(code, int) else 0 if code is None else 1)
        raise


if __name__ == "__main__":
    console()
