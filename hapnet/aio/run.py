"""Running services: the event loop (uvloop, or asyncio's own), tickers and signals."""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import Awaitable, Callable
from typing import TypeVar

from hapnet.aio.service import Service
from hapnet.aio.ticker import Ticker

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


async def serve(services: list[Service]) -> None:
    """Tick every service until each reaches its tick limit or SIGINT/SIGTERM arrives."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    tickers = [Ticker(loop, s.endpoint.config.tick_ns, s.on_tick) for s in services]
    for ticker in tickers:
        ticker.start()

    async def all_done() -> None:
        for service in services:
            await service.done.wait()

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
