"""The 1 kHz ticker: a dedicated thread sleeping to absolute deadlines, handing each tick to the
event loop with ``call_soon_threadsafe``.

Why this mechanism (DESIGN.md §7, measured on these machines): an event loop's own timers cannot
hold 1 ms. uvloop works in whole milliseconds and the default loop rounds waits up, so ticks ran
late by ~0.5 ms p50 and ~1.1 ms p99. A thread doing ``time.sleep`` to ``monotonic_ns`` targets held
~1 µs p50 / ~9 µs p99 tick-to-tick jitter, ~14 µs offset with the timer slack lowered
(``PR_SET_TIMERSLACK``), and the hand-off to the loop adds ~10-25 µs. Deadlines are absolute
(``t0 + n·period``), so lateness never accumulates into drift. The tick itself runs on the loop's
thread, so all protocol state stays single-threaded; the callback receives the deadline and
measures its own lateness against it.
"""

from __future__ import annotations

import asyncio
import ctypes
import sys
import threading
import time
from collections.abc import Callable

_PR_SET_TIMERSLACK = 29


def lower_timer_slack() -> bool:
    """Ask Linux for 1 ns timer slack on this thread; False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return bool(libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0)
    except (OSError, AttributeError):
        return False


class Ticker:
    """Calls ``on_tick(deadline_ns)`` on ``loop`` every ``period_ns`` from ``start_ns``."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        period_ns: int,
        on_tick: Callable[[int], None],
        start_ns: int | None = None,
    ) -> None:
        self._loop = loop
        self._period_ns = period_ns
        self._on_tick = on_tick
        self._start_ns = start_ns
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hapnet-ticker", daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and wait for it."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)

    def _run(self) -> None:
        lower_timer_slack()
        deadline = self._start_ns if self._start_ns is not None else time.monotonic_ns()
        while not self._stop.is_set():
            wait_ns = deadline - time.monotonic_ns()
            if wait_ns > 0:
                time.sleep(wait_ns / 1e9)
            try:
                self._loop.call_soon_threadsafe(self._on_tick, deadline)
            except RuntimeError:  # the loop has closed
                return
            deadline += self._period_ns
