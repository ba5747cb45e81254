"""An asyncio service around one pure :class:`~hapnet.core.endpoint.Endpoint`.

It owns a UDP socket, a :class:`~hapnet.aio.ticker.Ticker` and the device, passes ``now`` in,
sends what the endpoint returns, and counts events. Bad datagrams never raise here: the endpoint
drops and counts them. The peer's address is fixed by ``--peer`` or, if absent, learnt from the
first datagram that authenticates.

With a log, the pure :class:`~hapnet.record.topics.Recorder` turns each receive and tick into
records and the :class:`~hapnet.record.sink.McapSink` takes them without blocking (one batch per
tick): the control loop never waits for the disk.
"""

from __future__ import annotations

import asyncio
import time
from collections import Counter, deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hapnet.core.endpoint import Endpoint, WavePort, percentiles
from hapnet.record.sink import McapSink
from hapnet.record.topics import Recorder
from hapnet.record.writer import Record

Address = tuple[str, int]
_LATENESS_WINDOW = 600_000


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, service: Service) -> None:
        self.service = service

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.service.on_datagram(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the peer is not up yet: counted, never fatal.
        self.service.socket_errors += 1


@dataclass
class Service:
    """One daemon: endpoint + device + socket + ticker."""

    endpoint: Endpoint
    device: WavePort
    listen: Address
    peer: Address | None = None
    ticks_limit: int | None = None
    """Stop after this many ticks (None: until stopped)."""
    transport: asyncio.DatagramTransport | None = None
    socket_errors: int = 0
    unsent: int = 0
    """Datagrams the endpoint produced before the peer's address was known (not sent)."""
    event_counts: Counter[str] = field(default_factory=Counter)
    lateness_ns: deque[int] = field(default_factory=lambda: deque(maxlen=_LATENESS_WINDOW))
    """Tick lateness of the last ten minutes (the maximum covers the whole run)."""
    done: asyncio.Event = field(default_factory=asyncio.Event)
    recorder: Recorder | None = None
    sink: McapSink | None = None
    """Where records go when logging (both or neither)."""
    _max_lateness_ns: int = 0
    _pending: list[Record] = field(default_factory=list)

    async def open(self) -> Address:
        """Bind the socket; returns the bound address (port 0 picks a free one)."""
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(self), local_addr=self.listen
        )
        self.transport = transport
        host, port = transport.get_extra_info("sockname")[:2]
        self.listen = (host, port)
        return self.listen

    def on_datagram(self, data: bytes, addr: Address) -> None:
        """A datagram from the socket."""
        now = time.monotonic_ns()
        status = self.endpoint.receive_datagram(data, now)
        if self.peer is None and status == "ok":
            self.peer = addr
        if self.recorder is not None:
            self._pending.append(self.recorder.received(data, status, now))
        self._drain_events(now)

    def on_tick(self, deadline_ns: int) -> None:
        """One tick, called on the loop by the ticker thread."""
        if self.done.is_set():
            return
        now = time.monotonic_ns()
        late = now - deadline_ns
        self.lateness_ns.append(late)
        self._max_lateness_ns = max(self._max_lateness_ns, late)
        wave_in = self.endpoint.tick(now, self.device)
        outgoing = self.endpoint.datagrams_to_send()
        if self.transport is not None and self.peer is not None:
            for data in outgoing:
                self.transport.sendto(data, self.peer)
        else:
            self.unsent += len(outgoing)
        self._drain_events(now)
        if self.recorder is not None and self.sink is not None:
            # Received datagrams and events since the last tick, then this tick: one batch.
            self._pending.extend(self.recorder.ticked(now, late, self.device, wave_in))
            self.sink.put(self._pending)
            self._pending = []
        if self.ticks_limit is not None and self.endpoint.ticks >= self.ticks_limit:
            self.done.set()

    def _drain_events(self, now_ns: int) -> None:
        while (event := self.endpoint.next_event()) is not None:
            self.event_counts[type(event).__name__] += 1
            if self.recorder is not None:
                self._pending.append(self.recorder.event(event, now_ns))

    def close(self) -> None:
        """Close the socket, then the log (what is still queued is written first)."""
        if self.transport is not None:
            self.transport.close()
        if self.sink is not None:
            if self._pending:
                self.sink.put(self._pending)
                self._pending = []
            offset_ns = self.recorder.clock_offset_ns if self.recorder is not None else 0
            self.sink.close(time.monotonic_ns() + offset_ns)

    def summary(self) -> dict[str, object]:
        """The endpoint's summary plus tick lateness, socket errors and event counts."""
        result = self.endpoint.summary()
        lateness = percentiles(np.array(self.lateness_ns, dtype=np.float64) / 1e3)
        if lateness["max"] is not None:
            lateness["max"] = self._max_lateness_ns / 1e3  # the whole run, not only the window
        result["tick_lateness_us"] = lateness
        result["socket_errors"] = self.socket_errors
        result["unsent_no_peer"] = self.unsent
        result["events"] = dict(self.event_counts)
        if self.sink is not None:
            result["log"] = self.sink.summary()
        return result


CLOCK_OFFSET_NS = time.time_ns() - time.monotonic_ns()
"""From this process's monotonic clock to Unix time, taken once: log times are Unix ns, evenly
spaced, and equal for every service of one process (loopback's two logs share one clock)."""


def attach_log(service: Service, path: Path, config: Mapping[str, object]) -> None:
    """Log ``service`` to a new MCAP file at ``path`` (which must not exist)."""
    recorder = Recorder(service.endpoint, CLOCK_OFFSET_NS)
    service.sink = McapSink.open(path, recorder.config(config, time.monotonic_ns()))
    service.recorder = recorder
