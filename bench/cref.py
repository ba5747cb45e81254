"""The machine's own limit beside a benchmark: a bare C loop (``bench/cref_loop.c``) sleeping to
the same 1 kHz deadlines under SCHED_FIFO, built with ``cc`` where there is one.

This VM's own wake-up noise moves every absolute figure from minute to minute, so a bench runs
this loop in the same seconds as the daemons and prints lateness as a ratio to it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

SOURCE = Path(__file__).with_name("cref_loop.c")


def build(directory: Path) -> Path | None:
    """Compile the loop into ``directory``; None if there is no C compiler (said on stderr)."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        print("# no C compiler: no reference loop, absolute figures only")
        return None
    binary = directory / "cref_loop"
    subprocess.run([cc, "-O2", "-o", str(binary), str(SOURCE)], check=True)
    return binary


class Reference:
    """The C loop running for ``seconds`` beside whatever the caller runs meanwhile."""

    def __init__(
        self,
        binary: Path | None,
        seconds: float,
        spin_us: int = 0,
        priority: int = 40,
        send_to_port: int = 0,
        every_ticks: int = 1,
    ) -> None:
        """``priority``: the SCHED_FIFO priority, hapnet's own by default (``--rt-priority``);
        ``send_to_port``: also send a datagram to ``127.0.0.1:send_to_port`` at every
        ``every_ticks``-th deadline (a C sender)."""
        command = [str(binary), str(seconds), str(spin_us), str(priority)]
        if send_to_port:
            command += [str(send_to_port), str(every_ticks)]
        self.proc = (
            None if binary is None else subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
        )

    def result(self) -> dict[str, Any] | None:
        """Its lateness figures (µs), once it has finished; None without a compiler."""
        if self.proc is None:
            return None
        out, _ = self.proc.communicate(timeout=600)
        return dict(json.loads(out))


def ratio(value: float | None, reference: float | None) -> str:
    """``value / reference`` as ``2.1×``, or ``-`` where either is missing."""
    if value is None or not reference:
        return "-"
    return f"{value / reference:.1f}×"


if __name__ == "__main__":  # the loop alone: python bench/cref.py [SECONDS]
    import sys

    with tempfile.TemporaryDirectory() as tmp:
        built = build(Path(tmp))
        print(Reference(built, float(sys.argv[1]) if len(sys.argv) > 1 else 5.0).result())
