"""Waiting for a real process's state, never for a guessed time (a busy machine takes seconds
to start a daemon)."""

from __future__ import annotations

import subprocess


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
