"""``--peer`` as a name, resolved again over time (a thread of the shell, never the tick's).

A peer given as a literal address is used as it is. A host name is resolved on this thread, so
a slow or failing resolver never delays a tick:

* until it first resolves (a daemon that starts before DNS is up, or before the peer's name
  exists), with backoff from 0.25 s to 5 s, one stderr line per attempt; the daemon runs
  meanwhile (the operator sends no HELLO while it has no address; the teleoperator answers
  none, since it may open sessions only for ``--peer``'s hosts);
* then every ``RETRY_S`` (the operator's HELLO interval) while the link does not carry data
  both ways, so a peer restarted on a new address under the same name is found at the next
  HELLO, and every ``STEADY_S`` while it does.

The operator sends its HELLOs to the answer (and to where the peer was last heard from:
:mod:`hapnet.session`); the teleoperator takes every address of the answer as the hosts that may
open a session or roam to (any port: a NAT may rebind it). A lookup that fails after the name
once resolved keeps the last answer and says so once.
"""

from __future__ import annotations

import ipaddress
import sys
import threading
from collections.abc import Callable

from hapnet.aio.service import ResolveError, resolve_all
from hapnet.core.linkstate import Link
from hapnet.endpoint import Endpoint
from hapnet.errors import ConfigError

RETRY_S = 0.25
"""While the link is not both ways: as often as the operator sends a HELLO."""
STEADY_S = 5.0
"""While it is."""
BACKOFF_S = (0.25, 0.5, 1.0, 2.0, 5.0)
"""Until the name first resolves."""

Address = tuple[str, int]


def literal_address(host: str) -> bool:
    """Whether ``host`` is an IP address (not a name). Something written like an address that is
    not one (``10.0.0.300``, ``::g``) raises ConfigError: it is a typo, never a name to look up."""
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        pass
    looks_v4 = all(part.isdigit() for part in host.split(".")) and host.count(".") == 3
    if ":" in host or looks_v4:
        raise ConfigError(
            "peer", host, "an IPv4 or IPv6 address, or a host name", "is not an address"
        )
    return False


class PeerResolver:
    """Resolves ``host`` for ``endpoint`` on its own thread until :meth:`stop`."""

    def __init__(
        self,
        endpoint: Endpoint,
        flag: str,
        host: str,
        port: int,
        family: int,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.flag, self.host, self.port, self.family = flag, host, port, family
        self.say = say or (lambda line: print(line, file=sys.stderr, flush=True))
        self.resolved = False
        self.attempts = 0
        self._stale_said = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, name="hapnet-resolve", daemon=True)

    def start(self) -> None:
        """Begin resolving (the first attempt is made on the thread, at once)."""
        self._thread.start()

    def stop(self) -> None:
        """End the thread (it is a daemon thread: a lookup that hangs never blocks the exit)."""
        self._stop.set()

    def resolve_once(self) -> bool:
        """One lookup; applies and returns True if it answered."""
        self.attempts += 1
        try:
            addresses = resolve_all(self.flag, self.host, self.port, self.family)
        except ResolveError as exc:
            self._failed(str(exc))
            return False
        self._apply(addresses)
        if not self.resolved:
            self.resolved = True
            if self.attempts > 1:
                shown = ", ".join(f"{a[0]}:{a[1]}" for a in addresses)
                self.say(f"{self.endpoint.config.role}: {self.flag} {self.host} resolved: {shown}")
        return True

    def _apply(self, addresses: list[Address]) -> None:
        if self.endpoint.config.role == "operator":
            self.endpoint.set_peer(addresses[0])
        else:
            self.endpoint.set_allowed_hosts(frozenset(a[0] for a in addresses))

    def _failed(self, reason: str) -> None:
        role = self.endpoint.config.role
        if not self.resolved:
            wait = BACKOFF_S[min(self.attempts - 1, len(BACKOFF_S) - 1)]
            self.say(f"{role}: {reason}; retrying in {wait:g} s")
        elif not self._stale_said:
            self._stale_said = True
            self.say(f"{role}: {reason}; keeping the last answer")

    def _next_wait_s(self) -> float:
        if not self.resolved:
            return BACKOFF_S[min(self.attempts - 1, len(BACKOFF_S) - 1)]
        both = self.endpoint.link.state is Link.BOTH_WAYS
        return STEADY_S if both else RETRY_S

    def _main(self) -> None:
        while not self._stop.is_set():
            if self.resolve_once():
                self._stale_said = False
            self._stop.wait(self._next_wait_s())
