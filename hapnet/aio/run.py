"""Running services: the event loop (uvloop, or asyncio's own) supervising the tick thread."""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
import threading
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from hapnet.aio.service import Service
from hapnet.aio.tickloop import TickLoop, run_prepared
from hapnet.wire.noise import warm_up

T = TypeVar("T")


def run(main: Callable[[], Awaitable[T]]) -> T:
    """Run ``main`` on uvloop where installed, else on asyncio's default loop."""
    try:
        import uvloop

        factory = uvloop.new_event_loop
    except ImportError:  # e.g. Windows: asyncio's own loop
        factory = None
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(main())  # type: ignore[arg-type]


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_stop_before_serve = threading.Event()
_held: dict[int, Any] = {}
"""The handlers :func:`hold_stop_signals` replaced, for :func:`release_stop_signals`."""


def hold_stop_signals() -> None:
    """Until :func:`serve` takes them over, SIGINT and SIGTERM only set a flag that it honours
    at once.

    A supervisor (or a test) may signal as soon as the daemon prints "listening", before the
    event loop runs; the default action would end the process without its goodbye, summary or
    log index (CI saw exit -15 that way)."""

    def note(signum: int, frame: object) -> None:
        _stop_before_serve.set()

    _stop_before_serve.clear()
    for sig in _STOP_SIGNALS:
        _held.setdefault(sig, signal.getsignal(sig))
        signal.signal(sig, note)


def release_stop_signals() -> None:
    """Put back the handlers :func:`hold_stop_signals` replaced (a command run inside another
    program, a test's, leaves its handlers as it found them, also after an error at start)."""
    while _held:
        sig, handler = _held.popitem()
        signal.signal(sig, handler)
    _stop_before_serve.clear()  # a signal held for one run never stops the next


_INTERNAL_ERRORS_SHOWN = 3


def _exception_handler(counts: list[int]) -> Callable[[asyncio.AbstractEventLoop, Any], None]:
    """One short line per internal error (never a repr of the services), the first few only."""

    def handle(loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        counts[0] += 1
        if counts[0] <= _INTERNAL_ERRORS_SHOWN:
            exc = context.get("exception")
            what = f"{type(exc).__name__}: {exc}" if exc is not None else context.get("message")
            print(f"hapnet: internal error: {what}", file=sys.stderr)
            if counts[0] == _INTERNAL_ERRORS_SHOWN:
                print("hapnet: further internal errors are counted only", file=sys.stderr)

    return handle


def _print_internal_error(counts: list[int], exc: BaseException) -> None:
    counts[0] += 1
    print(f"hapnet: internal error in the tick thread: {type(exc).__name__}: {exc}",
          file=sys.stderr)  # fmt: skip


async def serve(runs: list[tuple[TickLoop, list[Service]]]) -> int:
    """Tick each group of services on its tick thread (started: real time applied) until each
    service reaches its tick limit, one fails, or SIGINT/SIGTERM arrives; every tick thread has
    ended when this returns. A daemon has one thread; ``loopback`` one per side, as two hosts.

    Returns how many internal errors were caught (0 in a healthy run).
    """
    services = [service for _, group in runs for service in group]
    loop = asyncio.get_running_loop()
    warm_up()
    errors = [0]
    loop.set_exception_handler(_exception_handler(errors))
    stop = asyncio.Event()
    for sig in _STOP_SIGNALS:
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    if _stop_before_serve.is_set():  # signalled between hold_stop_signals() and here
        stop.set()
    finished = asyncio.Event()
    done_loops = [0]

    def one_finished() -> None:  # on the event loop: every thread done, or a service failed
        done_loops[0] += 1
        if done_loops[0] == len(runs) or any(s.failure for s in services):
            finished.set()

    def on_finished() -> None:  # on a tick thread: one hop to the loop, once per thread
        with contextlib.suppress(RuntimeError):  # the loop has closed
            loop.call_soon_threadsafe(one_finished)

    undo = run_prepared(runs, on_finished)
    waiters = {asyncio.create_task(finished.wait()), asyncio.create_task(stop.wait())}
    try:
        await asyncio.wait(waiters, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for waiter in waiters:
            waiter.cancel()
        for ticker, _ in runs:
            ticker.stop()
        undo()
        for ticker, group in runs:
            if ticker.error is not None:
                _print_internal_error(errors, ticker.error)
            state = ticker.state.as_dict() if ticker.state is not None else {}
            gc_pause = ticker.gc_pause.percentiles(1e3)
            for service in group:
                service.done = True
                service.realtime = state
                service.gc_pause_us = gc_pause
                service.tick_thread_cpu_us = ticker.cpu_per_tick_us()
                service.close()
        for sig in _STOP_SIGNALS:
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.remove_signal_handler(sig)
    return errors[0]
