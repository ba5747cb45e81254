"""Real-time scheduling for the tick thread: SCHED_FIFO, locked memory, a pinned CPU.

Measured on the 2-core VM (docs/timing.md): beside two CPU-bound processes a thread sleeping to
absolute deadlines was late by 1.1 ms at p99 under the normal scheduler and by 30 µs under
SCHED_FIFO, because a FIFO thread preempts every normal one the moment its timer fires. Locked
memory (``mlockall``) keeps a page fault from stalling a tick; a pinned CPU (``--cpu``) keeps the
thread on a core the operator has isolated (deploy/README.md).

``auto`` asks for all of it and says what it got; ``on`` refuses to run without it (the reason
names the limit to raise); ``off`` asks for nothing (tests, laptops). Scheduling and affinity are
per thread: :func:`apply` runs on the tick thread. ``mlockall`` is per process, and is undone by
:func:`release` when the run ends (``hapnet loopback`` in a test runner's process).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import sys
from dataclasses import dataclass, field

from hapnet.errors import HapnetError

MODES = ("auto", "on", "off")
DEFAULT_PRIORITY = 40
"""SCHED_FIFO priority: above every normal thread, below the kernel's threaded interrupt
handlers (FIFO 50 by default), so the NIC's interrupts that deliver the peer's datagrams still
preempt the loop, and far below the watchdog and migration threads (99)."""
_MCL_CURRENT, _MCL_FUTURE = 1, 2
_PR_SET_TIMERSLACK = 29
MEMLOCK_NEEDED_BYTES = 1 << 30
"""``mlockall(MCL_FUTURE)`` makes every later allocation fail once the lock limit is reached, a
MemoryError in the middle of a run; so memory is locked only when the limit is unlimited or at
least this (1 GiB, ten times a daemon's RSS)."""


class RealtimeRefusedError(HapnetError):
    """``--realtime on`` could not get what it asks for (the message says which limit)."""


@dataclass(frozen=True, slots=True)
class RealtimeRequest:
    """What the user asked for (``--realtime``, ``--rt-priority``, ``--cpu``)."""

    mode: str = "auto"
    priority: int = DEFAULT_PRIORITY
    cpu: int | None = None


@dataclass(slots=True)
class RealtimeState:
    """What the tick thread got: for the summary, the log's config and the health verdict."""

    mode: str
    policy: str = "other"
    """``fifo`` or ``other`` (the normal scheduler)."""
    priority: int = 0
    memory_locked: bool = False
    cpu: int | None = None
    timer_slack_lowered: bool = False
    refused: list[str] = field(default_factory=list)
    """Why each part that was asked for was not granted (empty: all granted, or ``off``)."""

    def as_dict(self) -> dict[str, object]:
        """Flat, for JSON and the log (``cpu`` −1: not pinned)."""
        return {
            "mode": self.mode,
            "policy": self.policy,
            "priority": self.priority,
            "memory_locked": self.memory_locked,
            "cpu": -1 if self.cpu is None else self.cpu,
            "timer_slack_lowered": self.timer_slack_lowered,
            "refused": "; ".join(self.refused),
        }


def _libc() -> ctypes.CDLL | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


def lower_timer_slack() -> bool:
    """Ask Linux for 1 ns timer slack on this thread (the default 50 µs is added to every
    sleep); False where unsupported."""
    libc = _libc()
    if libc is None:
        return False
    try:
        return bool(libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0)
    except AttributeError:
        return False


_PR_SET_NAME = 15


def name_thread(name: bytes) -> None:
    """Name the calling OS thread (``ps -L``, ``top -H``, ``chrt -p``; at most 15 bytes)."""
    libc = _libc()
    if libc is not None:
        with contextlib.suppress(AttributeError):
            libc.prctl(_PR_SET_NAME, ctypes.c_char_p(name[:15]), 0, 0, 0)


def _fifo(priority: int) -> str | None:
    """SCHED_FIFO for the calling thread; the reason if refused."""
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO: not available on this platform"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return (
            "SCHED_FIFO: not permitted (run as root, or give the unit LimitRTPRIO= and "
            "CPUSchedulingPolicy=fifo: deploy/README.md)"
        )
    except OSError as exc:
        return f"SCHED_FIFO: {os.strerror(exc.errno or 0)}"
    return None


def _memlock_limit_bytes() -> int:
    import resource  # POSIX only: imported here so the CLI still loads where it is missing

    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    return -1 if soft == resource.RLIM_INFINITY else int(soft)


def _lock_memory() -> str | None:
    """``mlockall`` of current and future pages; the reason if refused or unsafe."""
    libc = _libc()
    if libc is None:
        return "mlockall: not available on this platform"
    limit = _memlock_limit_bytes()
    if 0 <= limit < MEMLOCK_NEEDED_BYTES and os.geteuid() != 0:
        return (
            f"mlockall: the memory lock limit is {limit >> 20} MiB (LimitMEMLOCK=infinity "
            "in the unit, or ulimit -l unlimited)"
        )
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        number = ctypes.get_errno()
        return f"mlockall: {os.strerror(number)} ({errno.errorcode.get(number, number)})"
    return None


def _pin(cpu: int) -> str | None:
    if not hasattr(os, "sched_setaffinity"):
        return "--cpu: CPU affinity is not available on this platform"
    allowed = sorted(os.sched_getaffinity(0))
    if cpu not in allowed:
        return f"--cpu {cpu}: this process may run on CPUs {allowed} only"
    os.sched_setaffinity(0, {cpu})
    return None


def apply(request: RealtimeRequest) -> RealtimeState:
    """Make the calling thread real-time as ``request`` asks.

    Raises :class:`RealtimeRefusedError` in ``on`` mode if any part is refused (after undoing the
    process-wide part that was granted)."""
    state = RealtimeState(request.mode, timer_slack_lowered=lower_timer_slack())
    if request.mode == "off":
        return state
    if (reason := _fifo(request.priority)) is None:
        state.policy, state.priority = "fifo", request.priority
    else:
        state.refused.append(reason)
    if (reason := _lock_memory()) is None:
        state.memory_locked = True
    else:
        state.refused.append(reason)
    if request.cpu is not None:
        if (reason := _pin(request.cpu)) is None:
            state.cpu = request.cpu
        else:
            state.refused.append(reason)
    if request.mode == "on" and state.refused:
        release(state)
        raise RealtimeRefusedError("--realtime on: " + "; ".join(state.refused))
    return state


def release(state: RealtimeState) -> None:
    """Undo the process-wide part (locked memory) at the end of a run."""
    if state.memory_locked and (libc := _libc()) is not None:
        libc.munlockall()  # the state still says what the run had
