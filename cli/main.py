"""``hapnet``: the command-line entry point. Each subcommand lives in its own module."""

from __future__ import annotations

import atexit
import os
import sys

import click

from hapnet import __version__

from .codec_cmd import codec
from .daemon_cmd import keygen, loopback, operator, teleoperator
from .impair_cmd import impair
from .lab_cmd import lab
from .log_cmd import log_group
from .perceive_cmd import perceive
from .replay_cmd import replay
from .simulate_cmd import simulate


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="hapnet")
def main() -> None:
    """Passive, compressed haptic telepresence over UDP.

    Velocity goes from the operator to the teleoperator and force comes back, as wave variables
    compressed by the passive codecs iDS and eDS at a fixed ratio k:1 (Kuschel, Kremer, Buss).
    """


main.add_command(codec)
main.add_command(simulate)
main.add_command(perceive)
for _command in (loopback, operator, teleoperator, keygen, replay, impair, lab, log_group):
    main.add_command(_command)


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
