"""An asyncio service around one pure :class:`~hapnet.endpoint.Endpoint`.

It owns a UDP socket, a :class:`~hapnet.aio.ticker.Ticker` and the device, passes ``now`` in,
sends what the endpoint returns, and counts events. Bad datagrams never raise here: the endpoint
drops and counts them. A send never fails a tick: ``sendto`` errors are counted by errno
(``socket_errors``). Where datagrams go is the session's decision (the handshake sets the peer);
the shell only resolves host names, once, at start (:func:`resolve`).

With a log, the pure :class:`~hapnet.record.topics.Recorder` turns each receive and tick into
records and the :class:`~hapnet.record.sink.McapSink` takes them without blocking (one batch per
tick): the control loop never waits for the disk.
"""

from __future__ import annotations

import asyncio
import errno
import os
import socket
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hapnet.core.histogram import LogHistogram
from hapnet.endpoint import Endpoint, WavePort
from hapnet.errors import HapnetError
from hapnet.record.sink import McapSink
from hapnet.record.topics import Recorder
from hapnet.record.writer import Record

Address = tuple[str, int]


def errno_name(exc: BaseException) -> str:
    """``ECONNREFUSED``-style name of an OSError (or the exception's type for anything else)."""
    number = getattr(exc, "errno", None)
    if isinstance(number, int):
        return errno.errorcode.get(number, f"errno {number}")
    return type(exc).__name__


def describe_os_error(exc: OSError) -> str:
    """``[Errno 98] Address already in use``, also where uvloop leaves ``strerror`` None."""
    number = exc.errno
    if isinstance(number, int):
        return f"[Errno {number}] {exc.strerror or os.strerror(number)}"
    return str(exc) or type(exc).__name__


class ResolveError(HapnetError):
    """A ``--listen`` or ``--peer`` host name that does not resolve (the message names the flag)."""


def resolve(flag: str, host: str, port: int, family: int = 0) -> tuple[int, Address]:
    """Resolve ``host`` once (IPv4 or IPv6, ``getaddrinfo``): the socket family and address.

    ``family`` 0 takes the first answer; otherwise only that family (IPv4 peers of an IPv6 socket
    as mapped addresses). A name that does not resolve raises :class:`ResolveError` naming
    ``flag``, so the daemon exits at start instead of failing every send.
    """
    flags = socket.AI_V4MAPPED if family == socket.AF_INET6 else 0
    shown = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    try:
        infos = socket.getaddrinfo(host, port, family, socket.SOCK_DGRAM, 0, flags)
    except (socket.gaierror, UnicodeError) as exc:
        reason = (exc.strerror if isinstance(exc, socket.gaierror) else None) or str(exc)
        if family and isinstance(exc, socket.gaierror) and exc.errno == socket.EAI_ADDRFAMILY:
            reason += f"; the socket is {'IPv6' if family == socket.AF_INET6 else 'IPv4'}"
        raise ResolveError(f"{flag} {shown}: cannot resolve {host!r} ({reason})") from None
    if not infos:
        raise ResolveError(f"{flag} {shown}: cannot resolve {host!r} (no address)")
    found_family, _, _, _, sockaddr = infos[0]
    return int(found_family), (str(sockaddr[0]), int(sockaddr[1]))


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, service: Service) -> None:
        self.service = service

    def datagram_received(self, data: bytes, addr: tuple[str | Any, int]) -> None:
        self.service.on_datagram(data, (str(addr[0]), int(addr[1])))

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the peer is not up yet: counted, never fatal.
        self.service.endpoint.socket_error(errno_name(exc))


@dataclass(repr=False)  # never print a repr: the endpoint's state is no message for a user
class Service:
    """One daemon: endpoint + device + socket + ticker."""

    endpoint: Endpoint
    device: WavePort
    listen: Address
    ticks_limit: int | None = None
    """Stop after this many ticks (None: until stopped)."""
    transport: asyncio.DatagramTransport | None = None
    event_counts: Counter[str] = field(default_factory=Counter)
    lateness: LogHistogram = field(default_factory=LogHistogram)
    """Tick lateness of the whole run, in constant memory (quantiles within 2.3 %)."""
    done: asyncio.Event = field(default_factory=asyncio.Event)
    recorder: Recorder | None = None
    sink: McapSink | None = None
    """Where records go when logging (both or neither)."""
    failure: str | None = None
    """Why the daemon stopped before its time (the operator's refused handshake), if it did."""
    _pending: list[Record] = field(default_factory=list)

    async def open(self) -> Address:
        """Bind the socket; returns the bound address (port 0 picks a free one).

        The socket is bound here, not by the event loop, so a bind error keeps its errno (uvloop's
        own says only "could not bind")."""
        loop = asyncio.get_running_loop()
        family = socket.AF_INET6 if ":" in self.listen[0] else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.bind(self.listen)
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=sock)
        self.transport = transport
        host, port = transport.get_extra_info("sockname")[:2]
        self.listen = (host, port)
        return self.listen

    def on_datagram(self, data: bytes, addr: Address) -> None:
        """A datagram from the socket."""
        now = time.monotonic_ns()
        status = self.endpoint.receive_datagram(data, now, addr)
        if self.recorder is not None:
            self._pending.append(self.recorder.received(data, status, now))
            self._pending.extend(self.recorder.handshakes(now))
        self._send_all()  # a handshake answer goes out at once, not at the next tick
        self._drain_events(now)
        if self.endpoint.failure is not None:  # the endpoint decides; the shell stops
            self.failure = self.endpoint.failure
            self.done.set()

    def _send_all(self) -> None:
        transport = self.transport
        for data, addr in self.endpoint.datagrams_to_send():
            if transport is None:
                self.endpoint.socket_error("not_open")
                continue
            try:
                transport.sendto(data, addr)
            except (OSError, ValueError, TypeError) as exc:  # never let a send fail a tick
                self.endpoint.socket_error(errno_name(exc))

    def on_tick(self, deadline_ns: int) -> None:
        """One tick, called on the loop by the ticker thread."""
        if self.done.is_set():
            return
        self.endpoint.start_clock(deadline_ns)
        now = time.monotonic_ns()
        late = now - deadline_ns
        self.lateness.add(late)
        wave_in = self.endpoint.tick(now, self.device)
        self._send_all()
        self._drain_events(now)
        if self.recorder is not None and self.sink is not None:
            # Received datagrams and events since the last tick, then this tick: one batch.
            self._pending.extend(self.recorder.handshakes(now))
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
        result["tick_lateness_us"] = self.lateness.percentiles(1e3)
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
