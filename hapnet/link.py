"""The embedding API: one side of a link stepped by a device's own servo loop.

Device SDKs (Force Dimension's, OpenHaptics) run their own 1 kHz servo callback and own the
clock. :class:`Link` is the daemon without its tick thread: the same endpoint, session, device
adapter (:mod:`hapnet.devices.port`) and MCAP log, and the callback steps it once per sample::

    with Link("operator", device, key, peer="192.0.2.7:47100", log="op.mcap") as link:
        sdk.run_servo(lambda: link.step())      # measure, exchange, actuate: once a sample
    print(link.summary)

``device`` is a measured device (``measure()``/``actuate()``, docs/devices.md), wrapped in its
side's port with the limits given, or a wave port (``step``/``safe_step``: the simulated plants).
:meth:`step` never raises on what the network or the device does (faults and bad datagrams are
counted and logged, as in the daemon), and it never blocks: it reads what waits on the socket,
within the budget the tick thread has, and returns. Keep what the callback does
besides ``step()`` short: the daemon's overload policy is not here, the device's loop is the
clock.
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from hapnet.aio.resolver import PeerResolver, literal_address
from hapnet.aio.service import CLOCK_OFFSET_NS, Service, attach_log
from hapnet.aio.tickloop import RECEIVE_BUDGET, RECEIVE_BUDGET_FRACTION
from hapnet.config import DaemonConfig, parse_address
from hapnet.core.codecs import get_codec
from hapnet.devices.sides import measured_side
from hapnet.devices.waves import tick_port
from hapnet.endpoint import Endpoint, TickResult, WavePort
from hapnet.record.sink import unique_paths
from hapnet.summary import DaemonSummary


class Link:
    """One side (``operator`` or ``teleoperator``) of a link, stepped by its caller."""

    def __init__(
        self,
        role: str,
        device: Any,
        key: bytes,
        *,
        peer: str | None = None,
        listen: str = "127.0.0.1:0",
        log: str | Path | None = None,
        **options: Any,
    ) -> None:
        """``options`` are the daemon's configuration keys (``codec``, ``k``, ``margin_ms``,
        ``b``, ``dof``, ``fs_hz``, ``max_force_n``...); a bad one is a ConfigError naming it."""
        self.config = DaemonConfig(role=role, peer=peer, listen=listen, **options)
        self.device = device
        self._key = key
        self._log = None if log is None else unique_paths([Path(log)])[0]
        self.service: Service | None = None
        self._resolver: PeerResolver | None = None
        self.summary: DaemonSummary | None = None
        """The exit summary, once closed."""

    def _port(self, rx_shape: tuple[int, ...]) -> WavePort:
        if callable(getattr(self.device, "step", None)):
            # A port of the user's own, written for arrays, steps in floats through an adapter
            # that gives it the received sample as its array (rx_shape) and flattens its own.
            return tick_port(self.device, rx_shape)
        c = self.config
        return measured_side(
            self.device,
            role=c.role,
            path=get_codec(c.codec).path,
            b_n_s_per_m=c.b,
            dof=c.dof,
            limits=c.port_limits(),
            clock_ns=time.monotonic_ns,
            ts_s=1.0 / c.fs_hz,
        )

    def open(self) -> tuple[str, int]:
        """Bind the socket (and open the log); the bound address."""
        c = self.config
        peer = None if c.peer is None else parse_address("peer", c.peer)
        name = peer is not None and not literal_address(peer[0])
        endpoint = Endpoint(
            c.endpoint(), self._key, os.urandom, None if name else peer, CLOCK_OFFSET_NS
        )
        port = self._port(endpoint.rx_shape)
        service = Service(endpoint, port, parse_address("listen", c.listen))
        bound = service.open()
        if name and peer is not None:  # a host name: resolved now, and again over time
            if c.role == "teleoperator":
                endpoint.set_allowed_hosts(frozenset())
            family = socket.AF_INET6 if ":" in bound[0] else socket.AF_INET
            self._resolver = PeerResolver(endpoint, "peer", peer[0], peer[1], family)
            self._resolver.resolve_once()
            self._resolver.start()
        if self._log is not None or c.foxglove is not None:  # the log and/or the live view
            try:
                if self._log is not None:
                    self._log.parent.mkdir(parents=True, exist_ok=True)
                attach_log(service, self._log, c.log_values(self._log or ""), c.foxglove)
            except BaseException:
                service.close()  # no socket (or device) left open behind a failed open()
                raise
        self.service = service
        self._budget_ns = round(RECEIVE_BUDGET_FRACTION * 1e9 / c.fs_hz)
        return bound

    def set_peer(self, address: tuple[str, int]) -> None:
        """The peer's address, when it is only known after both sides are open (loopback)."""
        assert self.service is not None, "open() first"
        self.service.endpoint.set_peer(address)

    def step(self, now_ns: int | None = None) -> TickResult | None:
        """One sample: handle what has arrived, then tick (measure, scatter, actuate, send).

        ``now_ns`` is the callback's time on ``time.monotonic_ns``'s clock (default: when
        ``step`` is called). The endpoint's timeline is that of the first step plus a period a
        step, so pass the callback's own time when one callback steps several links or does
        slow work first: with two links stepped one after the other and the first step's
        handshake taking 9 ms, the second link's timeline started 9 ms late, every frame read
        as early, and 279 of 299 arrived "late" (measured). None once the link has failed (a
        refused handshake, a device with the other sign of force: :attr:`failure`)."""
        service = self.service
        assert service is not None, "open() first"
        # Taken before the socket is read: a slow read must not move the timeline.
        deadline = time.monotonic_ns() if now_ns is None else now_ns
        service.drain_ready(RECEIVE_BUDGET, self._budget_ns)
        return service.tick(deadline)

    @property
    def failure(self) -> str | None:
        """Why the link cannot go on, if it cannot."""
        return None if self.service is None else self.service.failure

    def close(self) -> DaemonSummary:
        """Close the socket, the device and the log; the exit summary (also :attr:`summary`)."""
        assert self.service is not None, "open() first"
        if self._resolver is not None:
            self._resolver.stop()
        self.service.close()
        self.summary = self.service.summary()
        return self.summary

    def __enter__(self) -> Link:
        self.open()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.service is not None and self.summary is None:
            self.close()
