"""A NAT on loopback for the roaming tests and bench: it forwards both ways and can rebind.

The operator sends to :attr:`NatRelay.listen`; the relay forwards from its outward socket to the
teleoperator, which sees that socket's address as the operator's. :meth:`rebind_outward` opens a
new outward socket (a NAT rebinding when only the port changes; the operator's address change
when the host does, ``127.0.0.2``); :meth:`rebind_inward` moves the socket the operator talks to
(the teleoperator's address change, as the operator sees it). ``drop`` drops one direction (a
one-way link). Every count is kept per direction, with the time of each datagram, so a test
waits for what it needs (datagrams seen) and never for a guessed time. Loopback only; bounded.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from dataclasses import dataclass, field

Addr = tuple[str, int]
TO_TO = "to_to"
TO_OP = "to_op"


def _bound(host: str) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, 0))
    return sock


@dataclass
class NatRelay:
    """Operator ⇄ relay ⇄ teleoperator on 127.0.0.0/8."""

    to_addr: Addr
    """Where the teleoperator listens."""
    seconds: float = 120.0
    """The relay stops by itself after this long, whatever the test does."""
    inward: socket.socket = field(default_factory=lambda: _bound("127.0.0.1"))
    outward: socket.socket = field(default_factory=lambda: _bound("127.0.0.1"))
    op_addr: Addr | None = None
    drop: set[str] = field(default_factory=set)
    """Directions dropped at the moment (``to_to``, ``to_op``)."""
    counts: dict[str, int] = field(default_factory=lambda: {TO_TO: 0, TO_OP: 0})
    dropped: dict[str, int] = field(default_factory=lambda: {TO_TO: 0, TO_OP: 0})
    rebinds: int = 0
    _old: list[socket.socket] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _stop: threading.Event = field(default_factory=threading.Event)
    _changed: threading.Condition = field(default_factory=threading.Condition)

    def __post_init__(self) -> None:
        self.thread = threading.Thread(target=self._run, daemon=True)

    @property
    def listen(self) -> Addr:
        """Where the operator sends (its ``--peer``), until :meth:`rebind_inward`."""
        host, port = self.inward.getsockname()
        return str(host), int(port)

    @property
    def outward_addr(self) -> Addr:
        """The operator's address as the teleoperator sees it."""
        host, port = self.outward.getsockname()
        return str(host), int(port)

    def start(self) -> NatRelay:
        self.thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self.thread.join(5)
        for sock in (self.inward, self.outward, *self._old):
            sock.close()

    def rebind_outward(self, host: str = "127.0.0.1") -> None:
        """A new outward socket: the teleoperator sees the operator at a new address (port)."""
        with self._lock:
            self._old.append(self.outward)
            self.outward = _bound(host)
            self.rebinds += 1

    def rebind_inward(self, host: str = "127.0.0.1") -> None:
        """A new socket towards the operator; the old one is closed (datagrams to it are lost,
        as to an address the teleoperator no longer has)."""
        with self._lock:
            self.inward.close()
            self.inward = _bound(host)
            self.rebinds += 1

    def wait_for(self, direction: str, count: int, timeout_s: float = 60.0) -> None:
        """Until ``count`` datagrams went ``direction`` in all (forwarded or dropped)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while self.counts[direction] + self.dropped[direction] < count:
                left = deadline - time.monotonic()
                assert left > 0, f"only {self.counts} forwarded, {self.dropped} dropped"
                self._changed.wait(left)

    def _run(self) -> None:
        deadline = time.monotonic() + self.seconds
        while not self._stop.is_set() and time.monotonic() < deadline:
            with self._lock:
                sockets = [self.inward, self.outward]
            try:
                ready, _, _ = select.select(sockets, [], [], 0.05)
            except (OSError, ValueError):  # a socket closed by a rebind: take the new ones
                continue
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(2048)
                except OSError:
                    continue
                self._forward(sock, data, (str(addr[0]), int(addr[1])))

    def _forward(self, sock: socket.socket, data: bytes, addr: Addr) -> None:
        with self._lock:
            if sock is self.inward:
                direction, out, target = TO_TO, self.outward, self.to_addr
                self.op_addr = addr
            else:
                direction, out, target = TO_OP, self.inward, self.op_addr  # type: ignore[assignment]
        with self._changed:
            if direction in self.drop or target is None:
                self.dropped[direction] += 1
            else:
                self.counts[direction] += 1
                with contextlib.suppress(OSError):
                    out.sendto(data, target)
            self._changed.notify_all()
