"""The responder's HELLO admission (pure): per-tick budgets, per-source buckets and cookies.

Everything here runs before any Noise work and costs a counter, a dict entry or a keyed hash,
so a flood beyond the budgets costs no more than that (PROTOCOL.md §Responding to HELLOs). The
cookie is WireGuard's (Donenfeld 2017, §5.4.7): under load a responder answers a HELLO without a
valid ``mac2`` with a cookie for its source address instead of a DH, and gives Noise work only
to HELLOs whose ``mac2`` proves their sender received that cookie at that address, which a flood
from spoofed addresses cannot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305

from hapnet.wire.packet import (
    COOKIE_NONCE_BYTES,
    address_bytes,
    address_cookie,
    cookie_key,
    cookie_message,
    hello_mac1,
    mac2_matches,
    open_cookie,
)

Address = tuple[str, int]
NS_PER_S = 1_000_000_000
COOKIE_SECRET_NS = 120 * NS_PER_S
"""The responder draws a new cookie secret every 2 minutes (WireGuard's ``COOKIE_SECRET_MAX_AGE``):
a cookie, and a COOKIE_HELLO captured with it, proves nothing after that."""
COOKIE_LIFETIME_NS = COOKIE_SECRET_NS - 10 * NS_PER_S
"""The initiator uses a cookie this long after it arrived (WireGuard keeps it 120 s less a
margin): a cookie the responder no longer takes only costs the next HELLO a new cookie."""
UNDER_LOAD_NS = NS_PER_S
"""The responder is under load for 1 s after Noise work ran beyond its rate, a tick read more new
HELLOs than it may give Noise work, or a HELLO found the pending table full (``Session._loaded``):
WireGuard's ``UNDER_LOAD_TIMEOUT``."""


@dataclass(slots=True)
class TickBudget:
    """``per_tick`` units of some work per tick of ``fs_hz`` (ticks of ``now_ns``)."""

    per_tick: int
    fs_hz: int
    _tick: int = -1
    _left: int = 0

    def _roll(self, now_ns: int) -> None:
        tick = now_ns * self.fs_hz // NS_PER_S
        if tick != self._tick:
            self._tick, self._left = tick, self.per_tick

    def has_room(self, now_ns: int) -> bool:
        """Whether one unit is left this tick (changes nothing)."""
        tick = now_ns * self.fs_hz // NS_PER_S
        return tick != self._tick or self._left > 0

    def spend(self, now_ns: int) -> bool:
        """Spend one unit of this tick's, if one is left."""
        self._roll(now_ns)
        if self._left <= 0:
            return False
        self._left -= 1
        return True

    def state(self) -> tuple[int, int]:
        """Its tick and what is left of it (for tests: :meth:`has_room` changes neither)."""
        return self._tick, self._left


@dataclass(slots=True)
class SourceBuckets:
    """A token bucket per source address (``burst`` tokens, ``rate_per_s`` refill), the
    ``tracked`` most recently used kept (a forgotten source starts again full)."""

    burst: int
    rate_per_s: float
    tracked: int
    _buckets: dict[Address | None, tuple[float, int]] = field(default_factory=dict)
    """Each source's tokens and when they were counted (least recently used first)."""

    def _tokens(self, addr: Address | None, now_ns: int) -> float:
        tokens, at_ns = self._buckets.get(addr, (float(self.burst), now_ns))
        return min(float(self.burst), tokens + (now_ns - at_ns) / NS_PER_S * self.rate_per_s)

    def has_token(self, addr: Address | None, now_ns: int) -> bool:
        """Whether ``addr`` has a token now (changes nothing)."""
        return self._tokens(addr, now_ns) >= 1

    def touch(self, addr: Address | None, now_ns: int) -> bool:
        """Count ``addr``'s refill up to now and mark it the most recently used; whether it has
        a token. Spends none (:meth:`spend`)."""
        tokens = self._tokens(addr, now_ns)
        self._buckets.pop(addr, None)
        self._buckets[addr] = (tokens, now_ns)
        while len(self._buckets) > self.tracked:
            del self._buckets[next(iter(self._buckets))]
        return tokens >= 1

    def spend(self, addr: Address | None, now_ns: int) -> None:
        """Take one of ``addr``'s tokens (after :meth:`touch` said it has one)."""
        tokens, _ = self._buckets.get(addr, (float(self.burst), now_ns))
        self._buckets[addr] = (tokens - 1, now_ns)

    def snapshot(self) -> dict[Address | None, tuple[float, int]]:
        """A copy of every bucket (for tests)."""
        return dict(self._buckets)


def _address(addr: Address | None) -> bytes:
    return b"" if addr is None else address_bytes(addr[0], addr[1])


@dataclass(slots=True, repr=False)  # it holds the cookie secret
class CookieJar:
    """Cookies: the responder's secret drawn from ``entropy`` and replaced every
    ``COOKIE_SECRET_NS``, the cookie of an address under it and the reply that carries it, and
    the initiator's opening of such a reply."""

    psk: bytes
    entropy: Callable[[int], bytes]
    _secret: bytes = b""
    _secret_at_ns: int = 0
    _cipher: ChaCha20Poly1305 | None = None

    def _current(self, now_ns: int) -> bytes:
        if not self._secret or now_ns - self._secret_at_ns >= COOKIE_SECRET_NS:
            self._secret, self._secret_at_ns = self.entropy(32), now_ns
        return self._secret

    def proves(self, data: bytes, addr: Address | None, now_ns: int) -> bool:
        """Whether a COOKIE_HELLO's ``mac2`` is under the cookie of ``addr`` and the current
        secret: its sender received that cookie at that address within 2 minutes."""
        if not self._secret or now_ns - self._secret_at_ns >= COOKIE_SECRET_NS:
            return False  # no cookie given yet, or none under this secret
        return mac2_matches(data, address_cookie(self._secret, _address(addr)))

    def _sealer(self) -> ChaCha20Poly1305:
        if self._cipher is None:
            self._cipher = ChaCha20Poly1305(cookie_key(self.psk))
        return self._cipher

    def reply(self, hello: bytes, hello_id: int, addr: Address | None, now_ns: int) -> bytes:
        """Responder: the COOKIE datagram answering ``hello`` from ``addr``: its cookie, sealed
        to the HELLO's ``mac1`` under the PSK's cookie key."""
        cookie = address_cookie(self._current(now_ns), _address(addr))
        return cookie_message(
            hello_id, self.entropy(COOKIE_NONCE_BYTES), cookie, hello_mac1(hello), self._sealer()
        )

    def open(self, data: bytes, hello_mac: bytes) -> bytes:
        """Initiator: the cookie in a COOKIE datagram answering its HELLO whose mac1 is
        ``hello_mac`` (``bad_auth`` unless a PSK holder sealed it to that HELLO)."""
        return open_cookie(data, hello_mac, self._sealer())


BLOCK_AFTER_REFUSALS = 500
"""Datagrams refused from one source address within a second (HELLOs refused unread, and the
``FLOOD_STATUSES``: garbage, forgeries, copies, HELLOs over budget) beyond which the shell drops
that address's datagrams in the kernel (a socket filter): a live operator sends at most 8 HELLOs
a second, so only a flood is ever blocked, and its queue no longer crowds out everyone else's."""
BLOCK_NS = 2 * NS_PER_S
"""How long a flooding source stays blocked; it is blocked again if it goes on."""
BLOCKED_SOURCES = 8
"""Sources blocked at once at most (the filter tests each in turn: 4 instructions a source)."""
WATCHED_SOURCES = 4096
"""Sources whose refusals are counted within a second (the rest are not: a flood from many
addresses is the cookies' to handle, no block list's)."""


@dataclass(slots=True)
class FloodWatch:
    """Which source addresses flood hard enough to be dropped in the kernel: a count of each
    source's unread refusals per second of ``now_ns``, and the sources blocked until when."""

    _second: int = -1
    _counts: dict[Address, int] = field(default_factory=dict)
    _until_ns: dict[Address, int] = field(default_factory=dict)
    version: int = 0
    """Changes whenever the blocked set does (the shell re-attaches its filter then only)."""
    blocks: int = 0
    """Times a source was blocked (again)."""

    def refused(self, addr: Address, now_ns: int) -> None:
        """One datagram from ``addr`` refused as a flood's would be."""
        second = now_ns // NS_PER_S
        if second != self._second:
            self._second = second
            self._counts.clear()
        count = self._counts.get(addr, 0) + 1
        if count == 1 and len(self._counts) >= WATCHED_SOURCES:
            return
        self._counts[addr] = count
        full = len(self._until_ns) >= BLOCKED_SOURCES
        if count == BLOCK_AFTER_REFUSALS and addr not in self._until_ns and not full:
            self._until_ns[addr] = now_ns + BLOCK_NS
            self.blocks += 1
            self.version += 1

    @property
    def any_blocked(self) -> bool:
        """Whether some source is blocked (or was, until :meth:`blocked` looks)."""
        return bool(self._until_ns)

    def blocked(self, now_ns: int) -> tuple[Address, ...]:
        """The sources blocked now (expired ones leave)."""
        expired = [a for a, until in self._until_ns.items() if now_ns >= until]
        for addr in expired:
            del self._until_ns[addr]
        if expired:
            self.version += 1
        return tuple(self._until_ns)
