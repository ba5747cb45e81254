"""What one side knows about its link, both ways (pure; PROTOCOL.md §Link state).

A side knows at once whether it hears its peer (authentic DATA within the watchdog time). Whether
the peer hears *it* only the peer can say, so every DATA datagram carries the sender's
:class:`~hapnet.wire.LinkFlags` (``DEAF``: it hears nothing of us; ``SAFE``: its device is in its
safe state; ``CLOSING``: it is stopping) and the newest sequence number it received. From the
newest datagram of the peer this monitor derives, at every tick:

=============  ===============================================================================
state          meaning (from this side)
=============  ===============================================================================
both_ways      we hear the peer, and its newest datagram says it hears us
one_way_in     we hear the peer, and it says it hears nothing of us (our datagrams are lost:
               a moved address, a one-way firewall, a peer whose watchdog tripped)
one_way_out    we hear nothing of the peer, whose last datagram said it heard us: as far as
               we know our datagrams still reach it
down           we hear nothing, and never did or the peer's last word was that it heard
               nothing either (or that it was stopping)
=============  ===============================================================================

A side that hears nothing is already in its safe state (its watchdog). Beyond that, its device
is held safe while it hears a peer that says it hears nothing of this side, or that its own
device is safe (:attr:`LinkMonitor.hold_safe`): a robot must not follow a hand that feels
nothing, and a hand must not feel a robot that does not follow it. The flags a side sends come
from its own state only (:meth:`LinkMonitor.own_flags`), never from what the peer said, so two
sides cannot hold each other in the safe state: a safe side still sends, so its peer hears it
and says so. ``DEAF`` is measured from the later of the peer's last DATA and this side's session
start, so a session's first round trip is not mistaken for a one-way link, and a session that
never carries data back is one after the watchdog time.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from enum import StrEnum

from hapnet.wire import LinkFlags


class Link(StrEnum):
    """The link as one side knows it (the table above)."""

    BOTH_WAYS = "both_ways"
    ONE_WAY_IN = "one_way_in"
    ONE_WAY_OUT = "one_way_out"
    DOWN = "down"


@dataclass(frozen=True, slots=True)
class LinkChange:
    """The state changed at a tick: the new state, and why, in words."""

    state: Link
    peer_safe: bool
    reason: str


# The flags as plain ints: an int & IntFlag goes through enum's operators, ~2 µs each per tick.
_DEAF, _SAFE, _CLOSING = int(LinkFlags.DEAF), int(LinkFlags.SAFE), int(LinkFlags.CLOSING)


@dataclass(slots=True)
class LinkMonitor:
    """The link state of one side, from its own receive times and the peer's flags."""

    limit_ns: int
    """The watchdog time: silence longer than this means the peer is not heard."""
    state: Link = field(init=False, default=Link.DOWN)
    peer_safe: bool = field(init=False, default=False)
    """The peer's newest datagram said its device is in its safe state."""
    peer_closed: bool = field(init=False, default=False)
    """The peer's newest datagram said it was stopping (its silence since is expected)."""
    both_ways_seen: bool = field(init=False, default=False)
    """Data has flowed both ways at some tick (what ``established`` means in a summary)."""
    changes: int = field(init=False, default=0)
    ticks: Counter[str] = field(init=False, default_factory=Counter)
    """Ticks spent in each state."""
    _last_data_ns: int | None = field(init=False, default=None)
    _session_start_ns: int | None = field(init=False, default=None)
    _peer_flags: int = field(init=False, default=_DEAF)
    _not_both_since_ns: int | None = field(init=False, default=None)

    def heard(self, now_ns: int, flags: int | None) -> None:
        """Authentic DATA arrived at ``now_ns``; ``flags`` are its flags if it is the newest
        datagram of its session (None for an older one, reordered: its word is out of date)."""
        self._last_data_ns = now_ns
        if flags is not None:
            self._peer_flags = flags
            self.peer_closed = bool(flags & _CLOSING)

    def new_session(self, now_ns: int) -> None:
        """This side started sending under a new session at ``now_ns``: the peer has the
        watchdog time from now to be heard under it."""
        self._session_start_ns = now_ns
        self.peer_closed = False

    def hears_peer(self, now_ns: int) -> bool:
        """Whether authentic DATA arrived within the watchdog time."""
        last = self._last_data_ns
        return last is not None and now_ns - last <= self.limit_ns

    def own_flags(self, now_ns: int, device_safe: bool) -> int:
        """The flags this side sends: ``DEAF`` if it hears nothing of the peer; ``SAFE`` if its
        device is safe for a reason of its own (``device_safe``: its watchdog or a fault)."""
        last = self._last_data_ns
        start = self._session_start_ns
        if last is None or (start is not None and start > last):
            last = start
        deaf = last is None or now_ns - last > self.limit_ns
        flags = _DEAF if deaf else 0
        if device_safe:
            flags |= _SAFE
        return flags

    @property
    def hold_safe(self) -> bool:
        """Whether the device must stay safe because of what the peer says (one way in, or its
        device safe); a side that hears nothing is safe by its own watchdog already."""
        return self.state is Link.ONE_WAY_IN or self.peer_safe or self.peer_closed

    def check(self, now_ns: int) -> LinkChange | None:
        """The state at ``now_ns`` (once per tick); the change, if there was one."""
        hears = self.hears_peer(now_ns)
        flags = self._peer_flags
        peer_hears = not flags & _DEAF
        if self.peer_closed:  # its word: down from its goodbye on, not at the watchdog's trip
            state = Link.DOWN
        elif hears:
            state = Link.BOTH_WAYS if peer_hears else Link.ONE_WAY_IN
        else:
            state = Link.ONE_WAY_OUT if peer_hears else Link.DOWN
        peer_safe = hears and bool(flags & _SAFE)
        self.ticks[state] += 1
        if state is Link.BOTH_WAYS:
            self.both_ways_seen = True
            self._not_both_since_ns = None
        elif self._not_both_since_ns is None:
            self._not_both_since_ns = now_ns
        if state is self.state and peer_safe == self.peer_safe:
            return None
        self.state, self.peer_safe = state, peer_safe
        self.changes += 1
        return LinkChange(state, peer_safe, self._reason(state, peer_safe))

    def not_both_ways_ns(self, now_ns: int) -> int:
        """How long the link has not carried data both ways (0 while it does)."""
        since = self._not_both_since_ns
        return 0 if since is None else now_ns - since

    def describe(self) -> str:
        """The current state's reason, in words."""
        return self._reason(self.state, self.peer_safe)

    def _reason(self, state: Link, peer_safe: bool) -> str:
        if self.peer_closed:
            return "the peer is stopping (it said so)"
        reason = {
            Link.BOTH_WAYS: "data flows both ways",
            Link.ONE_WAY_IN: "the peer hears nothing of this side (its datagrams are lost)",
            Link.ONE_WAY_OUT: "nothing heard of the peer for the watchdog time; it heard this "
            "side when last heard",
            Link.DOWN: "nothing heard of the peer for the watchdog time"
            if self._last_data_ns is not None
            else "no data from the peer yet",
        }[state]
        if peer_safe:
            reason += "; the peer's device is in its safe state"
        return reason
