"""One daemon's side of the shell: a UDP socket, a device and one pure
:class:`~hapnet.endpoint.Endpoint`, driven by the tick thread (:mod:`hapnet.aio.tickloop`).

The thread calls :meth:`Service.drain` when the socket is readable (a bounded number of
datagrams per tick), :meth:`Service.tick` at each deadline and :meth:`Service.skip` when the
overload policy skips ticks; this module passes ``now`` in, sends what the endpoint returns and
counts events. Bad datagrams never raise here: the endpoint drops and counts them. A send never
fails a tick: ``sendto`` errors are counted by errno (``socket_errors``). Where datagrams go is
the session's decision (the handshake sets the peer, the newest authentic DATA moves it); the
shell resolves host names (:func:`resolve`).

Once a session has a peer, a second socket bound to the same address (``SO_REUSEPORT``) and
``connect()``ed to the peer receives the peer's datagrams (the kernel matches the 4-tuple), so a
flood from anyone else queues on the listening socket, never in front of them; it follows the
session's peer (:meth:`Service._follow_peer`).

Each socket's receive buffer is sized for a flood (``SO_RCVBUF``, 4 MiB, forced where root may),
and the kernel's own drops on it (a full buffer) are read from every datagram's ``SO_RXQ_OVFL``
count and reported: a datagram lost before hapnet saw it is not lost silently.

With a log, the pure :class:`~hapnet.record.topics.Recorder` turns each receive and tick into
records and the :class:`~hapnet.record.sink.McapSink` takes them without blocking (one batch per
tick): the control loop never waits for the disk.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import os
import select
import socket
import struct
import sys
import time
from collections import Counter, deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from hapnet.admission import FloodWatch
from hapnet.aio import sockfilter
from hapnet.core import events
from hapnet.core.histogram import LogHistogram
from hapnet.endpoint import Endpoint, TickResult, WavePort
from hapnet.errors import HapnetError
from hapnet.record.records import Record
from hapnet.record.sink import McapSink
from hapnet.record.topics import Recorder
from hapnet.results import Percentiles
from hapnet.status import FLOOD_STATUSES, PEER_DATA_STATUSES, ReceiveStatus
from hapnet.summary import DaemonSummary, DeviceSummary, RealtimeSummary, SocketSummary
from hapnet.wire.packet import HELLO_TYPES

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


def _lookup(flag: str, host: str, port: int, family: int) -> list[tuple[int, Address]]:
    """``getaddrinfo`` for a UDP socket of ``family`` (0: any; IPv4 answers mapped for an IPv6
    socket): every (family, address) answer in the resolver's order, or ResolveError naming
    ``flag`` and why."""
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
    return [(int(info[0]), (str(info[4][0]), int(info[4][1]))) for info in infos]


def resolve(flag: str, host: str, port: int, family: int = 0) -> tuple[int, Address]:
    """Resolve ``host`` once (IPv4 or IPv6, ``getaddrinfo``): the socket family and address.

    ``family`` 0 takes the first answer; otherwise only that family (IPv4 peers of an IPv6 socket
    as mapped addresses). A name that does not resolve raises :class:`ResolveError` naming
    ``flag``, so the daemon exits at start instead of failing every send.
    """
    return _lookup(flag, host, port, family)[0]


def resolve_all(flag: str, host: str, port: int, family: int = 0) -> list[Address]:
    """Every address ``host`` resolves to (in the resolver's order, without repeats), as
    :func:`resolve` resolves the first; IPv4 answers for an IPv6 socket as mapped addresses."""
    found: list[Address] = []
    for _, address in _lookup(flag, host, port, family):
        if family == socket.AF_INET6 and ":" not in address[0]:
            address = (f"::ffff:{address[0]}", address[1])
        if address not in found:
            found.append(address)
    return found


RCVBUF_BYTES = 4 << 20
"""A session socket's receive buffer (the kernel doubles it): its peer's datagrams only, so it
never fills but across a stall of the tick thread."""
LISTEN_RCVBUF_BYTES = 512 << 10
"""The listening socket's (1 MiB granted): ~1,300 small datagrams, 65 ms of a 20,000/s flood.
Only strangers' datagrams, HELLOs and a new session's first DATA come here, and a flood faster
than the loop reads keeps any buffer full: a larger one only makes every HELLO in it wait (8 MiB
held 0.5 s of such a flood; the operator's cookie then came 250 ms after its HELLO)."""
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)  # Linux; Python does not export it
_SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)
_ANCILLARY_BYTES = socket.CMSG_SPACE(4)
MAX_DATAGRAM_BYTES = 65_535
_HELLO_TYPES = frozenset(int(kind) for kind in HELLO_TYPES)
HARD_LIMIT = 1024
"""Datagrams handled in one call at most, accepted or not (a bound on any loop over a socket)."""
HANDSHAKE_WORK_NS = 500_000
"""What a handshake message may cost: a Noise read, a DH and an answer took ~400 µs of thread
time here (bench/bench_flood.py's machine, 2 cores, busy). One read later than this before the
next wake waits for that tick's start (:meth:`Service.run_deferred`)."""
DEFER_MAX_NS = 20_000_000
"""A handshake message waits 20 ms at most for a tick with time to spare."""
DEFERRED_HANDSHAKES = 8
"""Handshake messages kept for the next tick's start at most (a live peer sends one per 250 ms;
a flood's beyond these are refused unread)."""


_SO_REUSEPORT = getattr(socket, "SO_REUSEPORT", None)


def _tune(sock: socket.socket, rcvbuf_bytes: int = LISTEN_RCVBUF_BYTES) -> int:
    """Non-blocking, a receive buffer of ``rcvbuf_bytes`` and drop counting; the buffer granted."""
    sock.setblocking(False)
    try:  # root may exceed net.core.rmem_max; others get what rmem_max allows
        sock.setsockopt(socket.SOL_SOCKET, _SO_RCVBUFFORCE, rcvbuf_bytes)
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
    with contextlib.suppress(OSError):  # not Linux: drops are not counted
        sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


def _open_socket(listen: Address) -> tuple[socket.socket, int, bool]:
    """A bound, non-blocking UDP socket with a large receive buffer and drop counting, and
    whether it shares its port (``SO_REUSEPORT``) so that a session socket may bind it too.

    An address in use must still be an error: a socket with ``SO_REUSEPORT`` shares its port
    with any other that sets it. So a probe without it binds first (``EADDRINUSE`` for a port
    anyone holds), and the listening socket takes the probe's address the moment it is closed;
    any later socket without ``SO_REUSEPORT`` (another daemon's probe) is then refused."""
    family = socket.AF_INET6 if ":" in listen[0] else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_DGRAM)
    if _SO_REUSEPORT is None:  # not Linux or BSD: one socket, as before
        try:
            sock.bind(listen)
        except OSError:
            sock.close()
            raise
        return sock, _tune(sock), False
    probe = socket.socket(family, socket.SOCK_DGRAM)
    try:
        probe.bind(listen)
        bound = probe.getsockname()
        sock.setsockopt(socket.SOL_SOCKET, _SO_REUSEPORT, 1)
        probe.close()
        sock.bind(bound)
    except OSError:
        probe.close()
        sock.close()
        raise
    return sock, _tune(sock), True


def _open_peer_socket(sock: socket.socket, peer: Address) -> socket.socket:
    """The session's own socket: bound to ``sock``'s address and ``connect()``ed to ``peer``, so
    the kernel delivers the peer's datagrams (its 4-tuple) here and everyone else's to ``sock``."""
    peer_sock = socket.socket(sock.family, socket.SOCK_DGRAM)
    try:
        assert _SO_REUSEPORT is not None
        peer_sock.setsockopt(socket.SOL_SOCKET, _SO_REUSEPORT, 1)
        peer_sock.bind(sock.getsockname())
        peer_sock.connect(peer)
        _tune(peer_sock, RCVBUF_BYTES)
    except OSError:
        peer_sock.close()
        raise
    return peer_sock


@dataclass(repr=False)  # never print a repr: the endpoint's state is no message for a user
class Service:
    """One daemon: endpoint + device + socket, ticked by the tick thread."""

    endpoint: Endpoint
    device: WavePort
    listen: Address
    ticks_limit: int | None = None
    """Stop after this many ticks (None: until stopped)."""
    sock: socket.socket | None = None
    """The listening socket: handshakes, and anything not from the session's peer."""
    peer_sock: socket.socket | None = None
    """The session's socket (:func:`_open_peer_socket`), following the session's peer: a flood
    from other sources queues on ``sock``, never in front of the peer's datagrams. None before a
    session, or where the port cannot be shared."""
    peer_sockets_opened: int = 0
    sockets_epoch: int = 0
    """Bumped whenever :meth:`sockets` changes (the tick thread then re-reads it)."""
    event_counts: Counter[str] = field(default_factory=Counter)
    lateness: LogHistogram = field(default_factory=LogHistogram)
    """Tick lateness of the whole run, in constant memory (quantiles within 2.3 %)."""
    done: bool = False
    """Set (by the tick thread) when the tick limit is reached or the endpoint failed."""
    recorder: Recorder | None = None
    sink: McapSink | None = None
    """Where records go when logging (both or neither)."""
    failure: str | None = None
    """Why the daemon stopped before its time (the operator's refused handshake, a dead link
    under ``dead_link_ns``), if it did."""
    say_link: bool = False
    """Print a line on stderr when the link changes, and at a device's first fault of each
    kind (the daemons; not the embedding API)."""
    dead_link_ns: int | None = None
    """Stop with a failure once the link has not carried data both ways this long
    (``--exit-on-dead-link``; None: never)."""
    rcvbuf_bytes: int = 0
    """The receive buffer the kernel granted (Linux reports twice the request: its overhead)."""
    kernel_drops: int = 0
    """Datagrams the kernel dropped on this socket because its buffer was full (SO_RXQ_OVFL)."""
    deferred_ticks: int = 0
    """Ticks whose receive budget ran out (what was left in the socket waited for the next)."""
    realtime: dict[str, object] = field(default_factory=dict)
    """What the tick thread got (:class:`~hapnet.aio.realtime.RealtimeState`), for the summary."""
    gc_pause_us: dict[str, float | None] = field(default_factory=dict)
    """The collections the tick thread ran between ticks: duration p50/p99/max."""
    tick_thread_cpu_us: float | None = None
    """The tick thread's CPU time per tick (:meth:`TickLoop.cpu_per_tick_us`)."""
    _pending: list[Record] = field(default_factory=list)
    _log_failure_said: bool = False
    _faults_said: set[str] = field(default_factory=set)
    _closed: bool = False
    _buffer: bytearray = field(default_factory=lambda: bytearray(MAX_DATAGRAM_BYTES))
    _shares_port: bool = False
    _peer_sock_for: Address | None = None
    _drops: dict[socket.socket, int] = field(default_factory=dict)
    _deferred: deque[tuple[bytes, Address, int]] = field(default_factory=deque)
    _flood: FloodWatch = field(default_factory=FloodWatch)
    _poller: select.poll = field(default_factory=select.poll)
    _polled: tuple[socket.socket | None, ...] = ()
    """Sources whose HELLOs are refused unread so fast that the kernel drops them instead."""
    _filter_version: int = 0
    """Handshake messages read too close to a deadline, for the next tick's start."""

    def open(self) -> Address:
        """Bind the socket; returns the bound address (port 0 picks a free one)."""
        self.sock, self.rcvbuf_bytes, self._shares_port = _open_socket(self.listen)
        host, port = self.sock.getsockname()[:2]
        self.listen = (host, port)
        return self.listen

    def sockets(self) -> list[socket.socket]:
        """The sockets to read, the session's first."""
        return [s for s in (self.peer_sock, self.sock) if s is not None]

    def drain(self, budget: int, budget_ns: int) -> tuple[int, int]:
        """:meth:`drain_socket` on every socket, the session's first (its datagrams are never
        behind a flood), within one budget."""
        counted = counted_ns = 0
        for sock in self.sockets():
            n, n_ns = self.drain_socket(sock, budget - counted, budget_ns - counted_ns)
            counted, counted_ns = counted + n, counted_ns + n_ns
        return counted, counted_ns

    def drain_ready(self, budget: int, budget_ns: int) -> tuple[int, int]:
        """:meth:`drain`, once one ``poll`` says a socket has something (or an error) to read,
        or a handshake waits (:meth:`run_deferred`); else nothing. For a caller with no wait to
        learn it in (``hapnet.Link.step``): an empty read costs an exception per socket
        (1.5 µs each here, against 0.7 µs for one poll of both)."""
        sockets = (self.peer_sock, self.sock)
        if sockets != self._polled:  # a session's socket opened or moved: poll the new set
            self._poller = select.poll()
            for sock in sockets:
                if sock is not None:
                    self._poller.register(sock, select.POLLIN)
            self._polled = sockets
        if not self._deferred and not self._poller.poll(0):
            return 0, 0
        return self.drain(budget, budget_ns)

    def drain_socket(
        self, sock: socket.socket, budget: int, budget_ns: int, until_ns: int = 1 << 62
    ) -> tuple[int, int]:
        """Read and handle what waits on ``sock`` until ``budget`` datagrams that are not the
        peer's DATA have been handled or their handling took ``budget_ns``; returns
        ``(counted, their ns)``.

        The peer's authentic DATA is not counted: it is bounded by the protocol (one per ``k``
        ticks). Everything else is, rejections and answered handshakes alike (an answer costs a
        DH), so a flood is bounded whatever it sends. ``HARD_LIMIT`` bounds the rest. A
        handshake message read on the listening socket less than ``HANDSHAKE_WORK_NS`` before
        ``until_ns`` (the wake before the next deadline) waits for the next tick's start
        (:meth:`run_deferred`): its Noise work would make that tick late."""
        view = memoryview(self._buffer)
        session = self.endpoint.session
        listening = sock is self.sock
        rejected = rejected_ns = 0
        if listening and self._deferred:
            rejected, rejected_ns = self.run_deferred(until_ns)
        for _ in range(HARD_LIMIT):
            if rejected >= budget or rejected_ns >= budget_ns:
                break
            started = time.monotonic_ns()  # the read counts too: it is most of a refusal's cost
            try:
                size, ancillary, _, addr = sock.recvmsg_into([view], _ANCILLARY_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # ICMP port unreachable while the peer is not up yet
                self.endpoint.socket_error(errno_name(exc))
                rejected += 1
                continue
            for level, kind, value in ancillary:
                if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL and len(value) >= 4:
                    self._count_drops(sock, int.from_bytes(value[:4], sys.byteorder))
            source = (str(addr[0]), int(addr[1]))
            if (
                listening
                and size > 1
                and view[1] in _HELLO_TYPES
                and session.hello_over_budget(view[1], source, started)
            ):
                self._refuse_unread(size)  # a flood's bulk: not even a keyed hash
                self._flood.refused(source, started)
                rejected += 1
                rejected_ns += time.monotonic_ns() - started
                continue
            if (
                listening
                and until_ns - started < HANDSHAKE_WORK_NS
                and size > 1
                and session.may_cost_noise_work(view[1], source, started)
            ):
                self._defer(bytes(view[:size]), source)
                rejected += 1
                rejected_ns += time.monotonic_ns() - started
                continue
            status = self.on_datagram(bytes(view[:size]), source)
            if status not in PEER_DATA_STATUSES:
                rejected += 1
                rejected_ns += time.monotonic_ns() - started
                if listening and status in FLOOD_STATUSES:
                    self._flood.refused(source, started)
            if sock is not self.sock and sock is not self.peer_sock:
                break  # the session moved and this socket was closed under the loop
        return rejected, rejected_ns

    def refresh_filter(self, now_ns: int) -> None:
        """After a tick: the listening socket's kernel filter drops the sources
        :class:`~hapnet.admission.FloodWatch` blocks now, never the session's peer (a roaming
        peer's DATA may come to the listening socket). Nothing happens unless the set changed."""
        flood = self._flood
        if flood.version == self._filter_version and not flood.any_blocked:
            return
        blocked = flood.blocked(now_ns)
        if flood.version == self._filter_version or self.sock is None:
            return
        self._filter_version = flood.version
        current = self.endpoint.session.current
        peer = None if current is None else current.peer
        sockfilter.block(self.sock, [a for a in blocked if a != peer])

    @property
    def has_deferred(self) -> bool:
        """Whether handshake messages wait for a tick's start."""
        return bool(self._deferred)

    def _defer(self, data: bytes, source: Address) -> None:
        """Keep a handshake message for the next tick's start; beyond ``DEFERRED_HANDSHAKES``
        it is refused unread, as a flood's HELLO over budget is."""
        if len(self._deferred) >= DEFERRED_HANDSHAKES:
            self._refuse_unread(len(data))
            return
        self._deferred.append((data, source, time.monotonic_ns()))

    def run_deferred(self, until_ns: int) -> tuple[int, int]:
        """Handle the handshake messages kept for a tick's start, while ``HANDSHAKE_WORK_NS``
        remain before ``until_ns`` (or once one has waited ``DEFER_MAX_NS``: a loop too busy to
        have that much time still answers); returns ``(counted, their ns)`` as
        :meth:`drain_socket`."""
        counted = counted_ns = 0
        while self._deferred:
            data, source, read_ns = self._deferred[0]
            started = time.monotonic_ns()
            if until_ns - started < HANDSHAKE_WORK_NS and started - read_ns < DEFER_MAX_NS:
                break  # not now, unless a busy loop has kept it past DEFER_MAX_NS
            self._deferred.popleft()
            if self.on_datagram(data, source) not in PEER_DATA_STATUSES:
                counted += 1
                counted_ns += time.monotonic_ns() - started
        return counted, counted_ns

    def _refuse_unread(self, size: int) -> None:
        self.endpoint.refuse_unread(ReceiveStatus.RATE_LIMITED)
        if self.recorder is not None:
            self.recorder.count(ReceiveStatus.RATE_LIMITED, size)

    def _count_drops(self, sock: socket.socket, total: int) -> None:
        """A socket's running SO_RXQ_OVFL count: ``kernel_drops`` sums every socket's."""
        self.kernel_drops += total - self._drops.get(sock, 0)
        self._drops[sock] = total

    def _poll_drops(self) -> None:
        """Every open socket's drop count now (a datagram carries it only when one is read:
        the drops of a blocked source's flood that nothing followed would go uncounted)."""
        for sock in self.sockets():
            total = _socket_drops(sock)
            if total is not None:
                self._count_drops(sock, total)

    def _follow_peer(self) -> None:
        """Keep the session's socket connected to the session's peer (a new session, a roam):
        opened when the peer is first known, moved when it moves. What waits on the old one is
        handled before it is closed, so a move loses nothing."""
        current = self.endpoint.session.current
        peer = None if current is None else current.peer
        if peer == self._peer_sock_for or not self._shares_port or self.sock is None:
            return
        self._peer_sock_for = peer  # tried once per address, whether or not it opens
        old, self.peer_sock = self.peer_sock, None
        if peer is not None:
            try:
                self.peer_sock = _open_peer_socket(self.sock, peer)
                self.peer_sockets_opened += 1
            except OSError as exc:  # the peer's datagrams still arrive, on the listening socket
                self.endpoint.socket_error(f"peer_socket_{errno_name(exc)}")
        self.sockets_epoch += 1
        if old is not None:
            left = _read_all(old)
            total = _socket_drops(old)
            if total is not None:
                self._count_drops(old, total)
            self._drops.pop(old, None)
            old.close()
            for data, addr in left:
                self.on_datagram(data, addr)

    def on_datagram(self, data: bytes, addr: Address) -> ReceiveStatus:
        """A datagram from the socket; returns its receive status."""
        now = time.monotonic_ns()
        receipt = self.endpoint.receive_datagram(data, now, addr)
        if self.recorder is not None:
            if (record := self.recorder.received(data, receipt, now)) is not None:
                self._pending.append(record)
            self._pending.extend(self.recorder.handshakes(now))
        self._send_all()  # a handshake answer goes out at once, not at the next tick
        if receipt.status is ReceiveStatus.HANDSHAKE or receipt.status is ReceiveStatus.OK:
            self._follow_peer()  # only these move a session's peer
        self._drain_events(now)
        if self.endpoint.failure is not None:  # the endpoint decides; the shell stops
            self.failure = self.endpoint.failure
            self.done = True
        return receipt.status

    def _send_all(self) -> None:
        sock = self.sock
        for data, addr in self.endpoint.datagrams_to_send():
            if sock is None:
                self.endpoint.socket_error("not_open")
                continue
            try:
                sock.sendto(data, addr)
            except (OSError, ValueError, TypeError) as exc:  # never let a send fail a tick
                self.endpoint.socket_error(errno_name(exc))

    def skip(self, ticks: int, now_ns: int) -> None:
        """Skip ``ticks`` ticks (the overload policy): the endpoint keeps the sample timeline.
        Never past the tick limit: a run of N ticks is N ticks, skipped ones included."""
        if self.done:
            return
        if self.ticks_limit is not None:
            ticks = min(ticks, self.ticks_limit - self.endpoint.ticks)
        self.endpoint.skip(ticks, now_ns)
        self._send_all()
        self._drain_events(now_ns)  # the overrun's event, even if no tick follows
        if self.ticks_limit is not None and self.endpoint.ticks >= self.ticks_limit:
            self.done = True

    def overrun(self, late_ns: int, caught_up: int, skipped: int) -> None:
        """The tick thread woke with more than one tick due (counted by the endpoint)."""
        if not self.done:
            self.endpoint.overrun(late_ns, caught_up, skipped)

    def tick(self, deadline_ns: int) -> TickResult | None:
        """One tick, due at ``deadline_ns``, on the tick thread (or a device's servo callback,
        :class:`hapnet.link.Link`); what it did, or None once the service is done."""
        if self.done:
            return None
        self.endpoint.start_clock(deadline_ns)
        now = time.monotonic_ns()
        late = now - deadline_ns
        self.lateness.add(late)
        result = self.endpoint.tick(now, self.device)
        self._send_all()
        self._drain_events(now)
        self._drain_device_faults(now)
        self._check_sign()
        if self.recorder is not None and self.sink is not None:
            # Received datagrams and events since the last tick, then this tick: one batch.
            self._pending.extend(self.recorder.handshakes(now))
            if (counted := self.recorder.counted(now)) is not None:
                self._pending.append(counted)
            self._pending.extend(self.recorder.ticked(now, late, self.device, result))
            self.sink.put(self._pending)
            self._pending = []
            if self.sink.failure and not self._log_failure_said:
                self._log_failed(self.sink.failure)
        if self.ticks_limit is not None and self.endpoint.ticks >= self.ticks_limit:
            self.done = True
        self._check_dead_link(now)
        return result

    def _check_sign(self) -> None:
        """A device with the other sign of force (:mod:`hapnet.devices.sign`) ends the run
        (exit 1): it is held safe for good, and a module that must be mended is no link."""
        sign_fault = getattr(self.device, "sign_fault", None)
        if sign_fault is not None and self.failure is None:
            self.failure = f"the device's force has the other sign: {sign_fault}"
            self.done = True

    def _check_dead_link(self, now_ns: int) -> None:
        """``--exit-on-dead-link``: the link down or one-way that long ends the run (exit 1)."""
        limit = self.dead_link_ns
        if limit is None or self.failure is not None:
            return
        dead_ns = self.endpoint.link.not_both_ways_ns(now_ns)
        if dead_ns >= limit:
            state = self.endpoint.link_state
            self.failure = (
                f"the link was {state} for {dead_ns / 1e9:.1f} s (--exit-on-dead-link "
                f"{limit / 1e9:g}): {self.endpoint.link.describe()}"
            )
            self.done = True

    def _log_failed(self, reason: str) -> None:
        """The log's writer stopped (a full disk, killed): the daemon goes on without it, says so
        once on stderr, and counts a ``LogFailed`` event (it cannot be logged any more)."""
        self._log_failure_said = True
        self.event_counts["LogFailed"] += 1
        role = self.endpoint.config.role
        with contextlib.suppress(OSError):  # once per run: a line on stderr is worth its write
            print(
                f"{role}: {reason}; the link goes on without its log", file=sys.stderr, flush=True
            )

    def _drain_device_faults(self, now_ns: int) -> None:
        """A measured device's faults (:mod:`hapnet.devices.port`) as ``DeviceFaulted`` events."""
        take = getattr(self.device, "take_faults", None)
        if take is None:
            return
        for fault in take():
            self.event_counts["DeviceFaulted"] += 1
            if self.say_link and fault.kind not in self._faults_said:
                self._say_fault(fault.kind, fault.detail)
            if self.recorder is not None:
                event = events.DeviceFaulted(self.endpoint.ticks - 1, fault.kind, fault.detail)
                if (record := self.recorder.event(event, now_ns)) is not None:
                    self._pending.append(record)

    def _drain_events(self, now_ns: int) -> None:
        while (event := self.endpoint.next_event()) is not None:
            self.event_counts[type(event).__name__] += 1
            if self.recorder is not None and (record := self.recorder.event(event, now_ns)):
                self._pending.append(record)
            if isinstance(event, events.LinkChanged) and self.say_link:
                self._say_link(event)

    def _say_fault(self, kind: str, detail: str) -> None:
        """A line on stderr the first time the device faults by each kind (the rest are counted
        in the summary and logged as ``DeviceFaulted``): a flaky device is a few lines a run."""
        self._faults_said.add(kind)
        role = self.endpoint.config.role
        with contextlib.suppress(OSError):
            print(f"{role}: device fault {kind}, held in its safe state: {detail}",
                  file=sys.stderr, flush=True)  # fmt: skip

    def _say_link(self, event: events.LinkChanged) -> None:
        """A line on stderr (the journal, under systemd) each time the link changes: a few a
        run, at most one per watchdog time however it flaps."""
        peer = self.endpoint.session.current
        where = "" if peer is None or peer.peer is None else f" ({peer.peer[0]}:{peer.peer[1]})"
        with contextlib.suppress(OSError):
            print(f"{self.endpoint.config.role}: link {event.state}{where}: {event.reason}",
                  file=sys.stderr, flush=True)  # fmt: skip

    def close(self) -> None:
        """Close the socket, then the log (what is still queued is written first); once."""
        if self._closed:
            return
        self._closed = True
        if self.sock is not None:
            # The goodbye: the peer then knows its silence from here on is a stop, not a fault.
            now = time.monotonic_ns()
            self.endpoint.close(now)
            goodbye = self.endpoint.take_sent()
            if self.recorder is not None and self.sink is not None and goodbye:
                self._pending.extend(self.recorder.sent(goodbye, now))  # every packet is logged
            self._send_all()
            self._poll_drops()  # the last count, while the sockets are open
            self.sock.close()
            if self.peer_sock is not None:
                self.peer_sock.close()
        close_device = getattr(self.device, "close", None)
        if callable(close_device):
            try:
                close_device()
            except Exception as exc:  # a device's error at exit is reported, not raised
                self.endpoint.socket_error(f"device_close_{type(exc).__name__}")
        if self.sink is not None:
            if self._pending:
                self.sink.put(self._pending)
                self._pending = []
            offset_ns = self.recorder.clock_offset_ns if self.recorder is not None else 0
            self.sink.close(time.monotonic_ns() + offset_ns)

    def summary(self) -> DaemonSummary:
        """The endpoint's summary plus tick lateness, the socket, real time and event counts."""
        self._poll_drops()
        gc = self.gc_pause_us
        return dataclasses.replace(
            self.endpoint.summary(),
            tick_lateness_us=Percentiles.of(self.lateness.percentiles(1e3)),
            events=dict(self.event_counts),
            socket=SocketSummary(
                self.rcvbuf_bytes,
                self.kernel_drops,
                self.deferred_ticks,
                self.peer_sockets_opened,
                self._flood.blocks,
            ),
            realtime=RealtimeSummary(**self.realtime) if self.realtime else None,  # type: ignore[arg-type]
            gc_pause_us=Percentiles.of(gc) if gc else None,
            tick_thread_cpu_us=self.tick_thread_cpu_us,
            log=None if self.sink is None else self.sink.summary(),
            device=_device_summary(self.device),
        )


_SO_MEMINFO = 55
"""Linux: ``struct sk_meminfo``, nine u32; ``SK_MEMINFO_DROPS`` (the 9th) is the socket's drop
count, the one ``SO_RXQ_OVFL`` reports with each datagram."""
_MEMINFO = struct.Struct("=9I")


def _socket_drops(sock: socket.socket) -> int | None:
    """A socket's drop count (full buffer or socket filter), or None where it cannot be read."""
    if sock.fileno() < 0:
        return None
    try:
        return int(
            _MEMINFO.unpack(sock.getsockopt(socket.SOL_SOCKET, _SO_MEMINFO, _MEMINFO.size))[8]
        )
    except (OSError, struct.error):
        return None


def _read_all(sock: socket.socket) -> list[tuple[bytes, Address]]:
    """Everything that waits on ``sock`` (at most ``HARD_LIMIT`` datagrams)."""
    out: list[tuple[bytes, Address]] = []
    for _ in range(HARD_LIMIT):
        try:
            data, addr = sock.recvfrom(MAX_DATAGRAM_BYTES)
        except (BlockingIOError, InterruptedError):
            break
        except OSError:
            continue  # an ICMP error queued on the old path: nothing to hand on
        out.append((data, (str(addr[0]), int(addr[1]))))
    return out


def _device_summary(device: WavePort) -> DeviceSummary | None:
    """A measured device's faults and clips (None: the simulated plant)."""
    summary = getattr(device, "summary", None)
    if summary is None:
        return None
    counts: dict[str, int] = summary()
    return DeviceSummary(faults={k: v for k, v in counts.items() if k != "clipped"},
                         clipped_ticks=counts["clipped"])  # fmt: skip


CLOCK_OFFSET_NS = time.time_ns() - time.monotonic_ns()
"""From this process's monotonic clock to Unix time, taken once: log times are Unix ns, evenly
spaced, and equal for every service of one process (loopback's two logs share one clock)."""


def attach_log(
    service: Service,
    path: Path | None,
    config: Mapping[str, object],
    foxglove: str | None = None,
) -> None:
    """Log ``service`` to a new MCAP file at ``path`` (which must not exist), and/or serve the
    same records live over Foxglove's WebSocket protocol on ``foxglove`` (``HOST:PORT``)."""
    recorder = Recorder(service.endpoint, CLOCK_OFFSET_NS)
    config_record = recorder.config(config, time.monotonic_ns())
    service.sink = McapSink.open(path, config_record, foxglove)
    service.recorder = recorder
