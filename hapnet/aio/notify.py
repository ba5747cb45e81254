"""systemd's notify protocol (``sd_notify(3)``), with no new dependency: one datagram on an
``AF_UNIX`` socket named by ``$NOTIFY_SOCKET``.

The daemon says ``READY=1`` once its socket is bound and its log writer is up (``Type=notify``
units start what depends on it only then), ``STOPPING=1`` when it begins to stop, and
``WATCHDOG=1`` from the *tick thread* every half ``$WATCHDOG_USEC`` (``WatchdogSec=``): a tick
thread that dies or hangs (a device's ``measure()`` that never returns) stops the pings, and
systemd restarts the service. Without ``$NOTIFY_SOCKET`` (not under systemd) every call is a
no-op. A send that fails is counted, never raised: supervision must not cost a tick.
"""

from __future__ import annotations

import contextlib
import os
import socket


class Notifier:
    """The notify socket of this process (None of it if not under systemd)."""

    def __init__(self, environ: dict[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        self.address = _address(env.get("NOTIFY_SOCKET", ""))
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        ours = not pid or pid == str(os.getpid())
        self.watchdog_interval_ns = (
            int(usec) * 1000 // 2 if usec.isdigit() and int(usec) > 0 and ours else None
        )
        """How often the tick thread pings (half of ``WatchdogSec``); None: no watchdog."""
        self.errors = 0
        self._sock: socket.socket | None = None
        self._next_ping_ns = 0

    @property
    def enabled(self) -> bool:
        """Whether systemd (or a test standing in for it) listens."""
        return self.address is not None

    def send(self, message: str) -> bool:
        """Send one notify message (``READY=1``...); False if not under systemd or it failed."""
        if self.address is None:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)
            self._sock.sendto(message.encode(), self.address)
            return True
        except OSError:
            self.errors += 1
            return False

    def ping(self, now_ns: int) -> None:
        """``WATCHDOG=1`` if one is due (the tick thread calls this after its ticks)."""
        interval = self.watchdog_interval_ns
        if interval is None or now_ns < self._next_ping_ns:
            return
        self._next_ping_ns = now_ns + interval
        self.send("WATCHDOG=1")

    def close(self) -> None:
        """Close the socket (once the tick thread has ended)."""
        if self._sock is not None:
            with contextlib.suppress(OSError):
                self._sock.close()
            self._sock = None


def _address(path: str) -> str | bytes | None:
    """``$NOTIFY_SOCKET`` as a socket address: a path, or ``@name`` for the abstract namespace."""
    if not path:
        return None
    if path.startswith("@"):
        return b"\0" + path[1:].encode()
    if path.startswith("/"):
        return path
    return None  # vsock and others: not ours to speak
