"""Waiting for a real process's state, never for a guessed time (a busy machine takes seconds
to start a daemon)."""

from __future__ import annotations

import shutil
import signal
import socket
import subprocess
from dataclasses import dataclass


def wait_for_line(proc: subprocess.Popen[str], marker: str) -> str:
    """Read ``proc``'s stderr until a line holding ``marker``; returns what it said so far, or
    fails with that if it exited first."""
    assert proc.stderr is not None
    seen = ""
    while marker not in seen:
        line = proc.stderr.readline()
        assert line, f"the process exited before {marker!r}: {seen[-2000:]}"
        seen += line
    return seen


def listening(proc: subprocess.Popen[str]) -> str:
    """Wait for a daemon's "listening on" line (its socket is bound, its signals are held)."""
    return wait_for_line(proc, "listening on")


EXE = shutil.which("hapnet") or "hapnet"


def free_port() -> int:
    """A UDP port free on 127.0.0.1 a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(*args: str) -> subprocess.Popen[str]:
    """``hapnet ARGS`` with its output piped (text)."""
    return subprocess.Popen([EXE, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@dataclass(frozen=True, slots=True)
class Finished:
    """How one process ended: its exit status, standard output and standard error."""

    returncode: int
    stdout: str
    stderr: str


def stop(proc: subprocess.Popen[str], said: str = "", timeout_s: float = 60.0) -> Finished:
    """SIGTERM ``proc`` (if it still runs) and collect it; ``said`` is stderr read before."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=timeout_s)
    return Finished(proc.returncode, out, said + err)


def run_pair(
    teleoperator: list[str], operator: list[str], timeout_s: float = 120.0
) -> tuple[Finished, Finished]:
    """A teleoperator (``hapnet teleoperator TELEOPERATOR``) and an operator as two processes:
    the operator starts once the teleoperator listens, runs until its own ``--seconds``, and
    the teleoperator is stopped (SIGTERM) once the operator has exited, so a slow start on a
    busy machine eats none of the run. Returns ``(operator, teleoperator)``."""
    to = start("teleoperator", *teleoperator)
    op: subprocess.Popen[str] | None = None
    try:
        said = listening(to)
        op = start("operator", *operator)
        out, err = op.communicate(timeout=timeout_s)
        return Finished(op.returncode, out, err), stop(to, said)
    finally:
        for proc in (op, to):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
