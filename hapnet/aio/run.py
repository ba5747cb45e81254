"""Running services: the event loop (uvloop, or asyncio's own), tickers and signals."""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from hapnet.aio.service import Service
from hapnet.aio.ticker import Ticker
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


async def serve(services: list[Service]) -> int:
    """Tick every service until each reaches its tick limit or SIGINT/SIGTERM arrives.

    Returns how many internal errors the event loop caught (0 in a healthy run).
    """
    loop = asyncio.get_running_loop()
    warm_up()
    errors = [0]
    loop.set_exception_handler(_exception_handler(errors))
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    tickers = [Ticker(loop, s.endpoint.config.tick_ns, s.on_tick) for s in services]
    for ticker in tickers:
        ticker.start()

    async def all_done() -> None:
        pending = {asyncio.ensure_future(s.done.wait()) for s in services}
        try:
            while pending:
                _, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
                if any(s.failure for s in services):
                    return  # one side failed (loopback: the other stops with it)
        finally:
            for waiter in pending:
                waiter.cancel()

    finished = asyncio.create_task(all_done())
    stopped = asyncio.create_task(stop.wait())
    try:
        await asyncio.wait({finished, stopped}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        finished.cancel()
        stopped.cancel()
        for ticker in tickers:
            ticker.stop()
        for service in services:
            service.done.set()
            service.close()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.remove_signal_handler(sig)
    return errors[0]
