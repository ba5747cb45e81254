"""The session layer (pure): handshake, direction keys, replay window and peer, in one state table.

The operator is always the initiator and the teleoperator the responder (PROTOCOL.md §Session)::

    operator (initiator)                               teleoperator (responder)
    HELLO    Noise -> psk, e   {role, params, ts}  ─►   answers, keeps a *pending* session
             ◄─  RESPONSE  Noise <- e, ee {role, params}
    ESTABLISHED (keys split)   DATA ──────────────────►  the first DATA that opens under the
                                                          pending keys proves the operator saw
                                                          the fresh ephemeral: ESTABLISHED

A session is only ever replaced by a completed handshake, never by a data datagram, so a reflected
datagram, a datagram of another direction or of an earlier run, and a replayed hello change
nothing: they fail the AEAD, the session lookup, the replay window or the hello checks, and are
counted under the status that names why. The one thing a data datagram can change is where this
side sends: DATA that the AEAD and the replay window accept *and* that is the newest of its
session moves the session's peer to its source (WireGuard's roaming rule; PROTOCOL.md §Peer
address), so a peer whose address or NAT mapping changes is followed within one datagram, and a
replayed or older authentic datagram from elsewhere never moves it. Everything is driven by
``now_ns`` and bytes passed in; the shell supplies entropy (ephemeral keys, hello ids) and the
wall-clock offset for the hello timestamps.

State table (h11 style; ``TRANSITIONS`` below is the authority and the tests check every move
against it):

========== ============== ============================== ==============
role       state          input                          next state
========== ============== ============================== ==============
initiator  IDLE           poll (send the first HELLO)    HANDSHAKING
initiator  HANDSHAKING    RESPONSE, params agree         ESTABLISHED
initiator  HANDSHAKING    RESPONSE, params differ        REFUSED
initiator  ESTABLISHED    RESPONSE, params agree         ESTABLISHED (new session)
initiator  ESTABLISHED    RESPONSE, params differ        REFUSED
responder  IDLE           DATA under a pending session   ESTABLISHED
responder  ESTABLISHED    DATA under a pending session   ESTABLISHED (new session)
========== ============== ============================== ==============

Everything else leaves the state as it is: a HELLO only adds a pending session on the responder;
silence only makes the initiator send HELLOs again (every ``retry_ns``) while its current session
keeps running, and an answer that arrives once that session is alive again is ``superseded``;
REFUSED is final (the operator exits; the mismatch is named on both sides). A new session switches
*sending* at once; the initiator keeps *receiving* under the previous one until the new one's
first DATA arrives (:class:`Receiving`), so a new handshake loses nothing in flight.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import NamedTuple

from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305

from hapnet.admission import (
    COOKIE_LIFETIME_NS,
    UNDER_LOAD_NS,
    CookieJar,
    SourceBuckets,
    TickBudget,
)
from hapnet.core.codecs.base import Frame
from hapnet.errors import WireError
from hapnet.status import ReceiveStatus
from hapnet.wire import (
    PROLOGUE,
    Datagram,
    HandshakePayload,
    Header,
    LinkParams,
    MessageType,
    ReplayWindow,
    mismatch,
    open_data,
    peek,
    seal,
)
from hapnet.wire.noise import DH_BYTES, Initiator, Responder, SessionKeys
from hapnet.wire.packet import (
    HELLO_TYPES,
    RESENT,
    cookie_hello,
    handshake_message,
    hello_mac1,
    mac1_key,
    noise_part,
)

Address = tuple[str, int]
Entropy = Callable[[int], bytes]
MS = 1_000_000
HELLO_RETRY_NS = 250 * MS
"""How often the initiator sends a new HELLO while it has no answer (each with fresh keys)."""
PENDING_HELLOS = 8
"""Initiator: answers to the last 8 HELLOs are accepted, so a round trip up to 8 retries long
(2 s) still completes."""
SENT_HELLO_IDS = 64
"""Initiator: ids of the HELLOs it sent that it still recognises (late answers: superseded)."""
PENDING_SOURCES = 64
"""Responder: source addresses with answered but unconfirmed sessions kept: no source can evict
another source's pending sessions while they are young (``PENDING_LIFETIME_NS``); a HELLO from
a new source when every slot is young is refused before any Noise work."""
PENDING_PER_SOURCE = 8
"""Of one source, the pending sessions of its newest 8 answered HELLOs (its own older ones make
room): the initiator adopts the first answer to arrive of its last 8 HELLOs (``PENDING_HELLOS``),
so on a path slower than its retries that answer is not the newest, and its session must still
be pending here."""
PENDING_PER_HOST = 8
"""Of those, one host's (all its ports): a flood from many ports of one host takes 8 slots, and
the other hosts keep the rest (a further port of that host is refused before Noise work)."""
PENDING_LIFETIME_NS = 2_000_000_000
"""A pending session this old may make room for another source's: the initiator accepts answers
to its last 8 HELLOs (``PENDING_HELLOS`` × ``HELLO_RETRY_NS`` = 2 s), so an older one is dead."""
SEEN_HELLOS = 4096
"""Responder: ephemeral keys of answered HELLOs remembered, so no HELLO is answered twice."""
RETIRED_SESSIONS = 64
HELLO_WINDOW_NS = 120 * 1_000_000_000
"""Responder: a HELLO stamped more than 2 minutes before this host's wall clock is stale, even in
a process just started (which has answered no HELLO to compare with). A captured HELLO then
costs a responder nothing after 2 minutes, and a mismatched one older than that can never fail a
run (a younger one fails it only if no session follows: ``served_since_refusal``). The price:
the hosts' wall clocks must agree within 2 minutes (NTP keeps them within milliseconds; Kerberos
asks 5 minutes of its hosts). An operator whose clock runs behind by more is refused as
``stale_hello`` with the skew named; one whose clock runs ahead is not refused."""
HELLO_CURRENT_NS = 5 * 1_000_000_000
"""Responder: a mismatched HELLO stamped at most 5 s behind this host's clock is *current*: it
refuses (fails the run unless a session follows). An older one is current only if its source
repeats it as a live operator does, timestamps rising with the responder's clock
(``RETRY_MATCH_NS``); a replay of captured ones, however many, is not."""
RETRY_MATCH_NS = 100 * MS
"""How closely two mismatched HELLOs' timestamp step must match their arrival step to be one
live operator's retries (it retries every 250 ms; a replay arrives far faster than it was
stamped)."""
SOURCE_HELLO_BURST = 8
SOURCE_HELLO_RATE_PER_S = 8.0
"""Per source address, a token bucket for HELLOs that get Noise work (a read, and maybe a DH and
a RESPONSE): a live operator sends 4 a second, each possibly twice (to the configured and the
last authentic address; the copy is ``replayed`` before any bucket). A source beyond it is
``rate_limited`` after one keyed hash, and no other source pays for it."""
SOURCES_TRACKED = 4096
"""Source buckets kept per lane (the least recently used is forgotten: it starts again full)."""
HANDSHAKES_PER_TICK = 2
"""In all, HELLOs given Noise work per tick (``1 / fs_hz`` of ``now_ns``): a flood spread over
many source addresses still costs at most two reads and DHs a tick (~0.2 ms on this VM's
slowest path); the rest get a cookie (or are ``rate_limited``) after one keyed hash."""
COOKIES_PER_TICK = 4
"""HELLOs answered with a cookie per tick (each a keyed hash, an AEAD seal and a 50-byte send:
~30 µs here, against ~400 µs for a Noise read, a DH and a RESPONSE); the rest are
``rate_limited``, unread by the shell once these are spent."""
NOISE_WORK_RATE_PER_S = 16
"""Noise work (HELLOs read, maybe a DH) a second, in all, beyond which the responder is under
load: a live operator causes 4 a second, a flood from one address at most its bucket's 8, and
one Noise read and DH may take a whole tick's time budget, so a flood from many addresses shows
as a rate, never as more HELLOs in one tick than its handshakes."""
SOURCE_COOKIE_BURST = 2
SOURCE_COOKIE_RATE_PER_S = 0.5
"""Per source address, cookie replies: an operator needs one per 110 s (``COOKIE_LIFETIME_NS``;
every HELLO after it carries mac2, retries included), so a flood from one address takes one
every 2 s of the tick's cookie replies, and one from 1,024 addresses half a tick's. The price:
a flood that spoofs the operator's own address spends this bucket too, and then keeps that
operator out while it lasts."""


class State(StrEnum):
    """Where a session layer is."""

    IDLE = "idle"
    HANDSHAKING = "handshaking"
    ESTABLISHED = "established"
    REFUSED = "refused"


class Role(StrEnum):
    """Who starts the handshake: the operator, always."""

    INITIATOR = "initiator"
    RESPONDER = "responder"


TRANSITIONS: dict[tuple[Role, State, str], State] = {
    (Role.INITIATOR, State.IDLE, "poll"): State.HANDSHAKING,
    (Role.INITIATOR, State.HANDSHAKING, "response"): State.ESTABLISHED,
    (Role.INITIATOR, State.HANDSHAKING, "mismatch"): State.REFUSED,
    (Role.INITIATOR, State.ESTABLISHED, "response"): State.ESTABLISHED,
    (Role.INITIATOR, State.ESTABLISHED, "mismatch"): State.REFUSED,
    (Role.RESPONDER, State.IDLE, "confirm"): State.ESTABLISHED,
    (Role.RESPONDER, State.ESTABLISHED, "confirm"): State.ESTABLISHED,
}
"""Every state change there is; anything else keeps the state."""


@dataclass(slots=True, repr=False)
class Keyed:
    """One keyed session: its direction ids and ciphers, replay window and peer."""

    session_id: int
    """The session's name, the same on both sides: its initiator → responder direction id."""
    receive_id: int
    """The id of the direction this side receives (what arriving DATA carries)."""
    send_id: int
    """The id of the direction this side sends (what its DATA carries)."""
    send: ChaCha20Poly1305
    receive: ChaCha20Poly1305
    peer: Address | None
    replay: ReplayWindow
    last_rx_ns: int
    tx_seq: int = 0
    roams: int = 0
    """Times the newest authentic DATA moved ``peer`` to another address."""
    receiving: bool = False
    """Whether DATA of this session has arrived (the receive side switched to it)."""


@dataclass(frozen=True, slots=True)
class Established:
    """This side now *sends* under a new session (``replaced``: the one it replaced, if any)."""

    session_id: int
    peer: Address | None
    replaced: int | None


@dataclass(frozen=True, slots=True)
class Receiving:
    """The first DATA of a new session arrived: this side now *receives* under it.

    The responder switches both directions at once (its session starts with that DATA); the
    initiator switches sending at the RESPONSE and receiving here, and until then still plays the
    previous session's DATA, so a new handshake loses no datagram in flight.
    """

    session_id: int


@dataclass(frozen=True, slots=True)
class Roamed:
    """The newest authentic DATA of the current session came from another address: this side
    sends there from now on."""

    session_id: int
    old: Address | None
    new: Address


@dataclass(frozen=True, slots=True)
class Refused:
    """An authenticated peer's handshake was refused; ``reason`` names what differs."""

    reason: str


News = Established | Receiving | Roamed | Refused


class Received(NamedTuple):
    """What one datagram did: its status, and the decoded DATA if it was accepted."""

    status: ReceiveStatus
    datagram: Datagram | None = None
    detail: str = ""


def direction_ids(keys: SessionKeys) -> tuple[int, int]:
    """The session's two direction ids, initiator → responder and back: the first 4 and next 4
    bytes of the handshake hash. A datagram names the direction it travels, so one sent back to
    its sender (a reflection) is recognised before any cryptography."""
    h = keys.handshake_hash
    return int.from_bytes(h[:4], "big"), int.from_bytes(h[4:8], "big")


@dataclass(repr=False)  # it holds the PSK: never in a repr, a traceback or a log
class Session:
    """The session layer of one side (``operator``: initiator; ``teleoperator``: responder)."""

    role_name: str
    params: LinkParams
    psk: bytes
    entropy: Entropy
    peer: Address | None = None
    """Initiator: the configured address HELLOs go to (none are sent until it is set; the shell
    may re-resolve it at any time, :meth:`set_peer`). Responder: unused (see ``allowed_hosts``);
    the peer is learnt from the DATA that completes a handshake, and follows the newest DATA."""
    allowed_hosts: frozenset[str] | None = None
    """Responder: the hosts (IP addresses, any port) whose HELLOs are answered and that a session
    may roam to (``--peer`` on the teleoperator, resolved again over time by the shell); None:
    any host holding the PSK."""
    wall_offset_ns: int = 0
    """Added to ``now_ns`` for HELLO timestamps (the shell's monotonic → Unix offset)."""
    silence_ns: int = 250 * MS
    """Initiator: HELLOs again after this long without an authenticated datagram."""
    replay_window: int = 1024
    resent: bool = False
    """This side re-sends a log (``hapnet replay --send``): its handshakes say so, and a daemon
    refuses it unless ``accept_resent``."""
    accept_resent: bool = False
    """Accept a peer that re-sends a log (``--accept-resent``). Off by default: a re-sent session
    would replace the live one, and the robot would play the logged motion."""
    state: State = State.IDLE
    current: Keyed | None = None
    previous: Keyed | None = None
    """Initiator: the session it sent under before the last handshake, still received under
    until the first DATA of ``current`` arrives."""
    refusal: str | None = None
    """Why the last handshake was refused (a mismatch named field by field), if one was."""
    served_since_refusal: bool = False
    """A session began after that refusal (a corrected operator came): the refusal is reported,
    but no longer fails the run."""
    news: deque[News] = field(default_factory=deque)
    outbox: list[tuple[bytes, Address]] = field(default_factory=list)
    hellos_sent: int = 0
    hellos_answered: int = 0
    from_other_address: int = 0
    """Accepted DATA whose source differs from the session's peer: the newest moves the peer
    (``roams``), an older one (reordered on another path) is played and counted here."""
    roams: int = 0
    """Times the peer moved to the newest authentic DATA's source (all sessions)."""
    _hellos: dict[int, Initiator] = field(default_factory=dict)
    _next_hello_ns: int | None = None
    _pending: dict[int, Keyed] = field(default_factory=dict)
    """Responder: pending sessions by the direction id their confirming DATA carries, oldest
    first (per source: ``_pending_of``)."""
    _pending_of: dict[Address | None, deque[int]] = field(default_factory=dict)
    """Responder: each source's pending sessions, oldest first."""
    _pending_meta: dict[int, tuple[Address | None, int, bool]] = field(default_factory=dict)
    """Responder: each pending session's source, when it was answered, and whether its HELLO's
    mac2 proved that source."""
    _seen: deque[bytes] = field(default_factory=deque)
    _seen_set: set[bytes] = field(default_factory=set)
    _newest_hello_ts: int = -1
    cookies_received: int = 0
    """Initiator: cookies received (its HELLOs then carry mac2)."""
    pending_evicted: int = 0
    """Responder: sources whose unproven pending sessions made room for a proven source's."""
    _plain: SourceBuckets = field(
        default_factory=lambda: SourceBuckets(
            SOURCE_HELLO_BURST, SOURCE_HELLO_RATE_PER_S, SOURCES_TRACKED
        )
    )
    """Responder: each source's tokens for HELLOs that prove nothing of their address."""
    _proven: SourceBuckets = field(
        default_factory=lambda: SourceBuckets(
            SOURCE_HELLO_BURST, SOURCE_HELLO_RATE_PER_S, SOURCES_TRACKED
        )
    )
    """Responder: each source's tokens for HELLOs whose mac2 proves their address: a spoofer
    of that address cannot spend them."""
    _cookie_buckets: SourceBuckets = field(
        default_factory=lambda: SourceBuckets(
            SOURCE_COOKIE_BURST, SOURCE_COOKIE_RATE_PER_S, SOURCES_TRACKED
        )
    )
    """Responder: each source's cookie replies."""
    _noise_rate: SourceBuckets = field(
        default_factory=lambda: SourceBuckets(NOISE_WORK_RATE_PER_S, NOISE_WORK_RATE_PER_S, 1)
    )
    """Responder: Noise work in all, as one bucket: emptied, it puts the responder under load."""
    _loaded_until_ns: int | None = None
    _hello_macs: dict[int, bytes] = field(default_factory=dict)
    """Initiator: the mac1 of each HELLO a cookie reply may answer (once)."""
    _cookie: tuple[bytes, int] | None = None
    """Initiator: the newest cookie and when it arrived."""
    _mismatch_from: dict[Address | None, tuple[int, int]] = field(default_factory=dict)
    """Responder: each source's last mismatched HELLO (its timestamp, its arrival)."""
    _retired: deque[int] = field(default_factory=deque)
    _sent_ids: deque[int] = field(default_factory=deque)
    """Initiator: the last 64 hello ids sent; an answer to one no longer pending is superseded."""

    def __repr__(self) -> str:
        return f"Session({self.role_name}, {self.state}, session {self.session_id})"

    def __post_init__(self) -> None:
        if self.role_name not in ("operator", "teleoperator"):
            raise ValueError(f"role {self.role_name!r}")
        self.role = Role.INITIATOR if self.role_name == "operator" else Role.RESPONDER
        self._mac1_key = mac1_key(self.psk)
        fs_hz = int(self.params.fs_hz)
        self._work = TickBudget(HANDSHAKES_PER_TICK, fs_hz)
        self._demand = TickBudget(HANDSHAKES_PER_TICK, fs_hz)
        self._cookie_replies = TickBudget(COOKIES_PER_TICK, fs_hz)
        self._jar = CookieJar(self.psk, self.entropy)
        if self.role is Role.RESPONDER and self.peer is not None:
            # A responder's configured peer names a host that may open sessions (any port:
            # a NAT may rebind it), not one fixed address.
            if self.allowed_hosts is None:
                self.allowed_hosts = frozenset({self.peer[0]})
            self.peer = None

    # --- state ------------------------------------------------------------------------------

    def _move(self, event: str) -> None:
        self.state = TRANSITIONS[(self.role, self.state, event)]

    @property
    def established(self) -> bool:
        return self.current is not None and self.state is State.ESTABLISHED

    @property
    def session_id(self) -> int | None:
        return None if self.current is None else self.current.session_id

    def alive(self, now_ns: int) -> bool:
        """Whether the current session had an authenticated datagram within ``silence_ns``."""
        return self.current is not None and now_ns - self.current.last_rx_ns <= self.silence_ns

    # --- timers -----------------------------------------------------------------------------

    def poll(self, now_ns: int) -> None:
        """Initiator: send a HELLO when one is due (none yet, no answer, or a silent session)."""
        if self.role is not Role.INITIATOR or self.state is State.REFUSED or self.peer is None:
            return
        if self.state is State.ESTABLISHED and self.alive(now_ns):
            return
        if self._next_hello_ns is not None and now_ns < self._next_hello_ns:
            return
        if self.state is State.IDLE:
            self._move("poll")
        self._send_hello(now_ns)

    def _send_hello(self, now_ns: int) -> None:
        hello_id = int.from_bytes(self.entropy(4), "big")
        payload = HandshakePayload(self._said_role, self.params, now_ns + self.wall_offset_ns)
        initiator, message = Initiator.write_first(
            self.psk, PROLOGUE, self.entropy(32), payload.pack()
        )
        self._hellos[hello_id] = initiator
        while len(self._hellos) > PENDING_HELLOS:
            del self._hellos[next(iter(self._hellos))]
        self._sent_ids.append(hello_id)
        while len(self._sent_ids) > SENT_HELLO_IDS:
            self._sent_ids.popleft()
        assert self.peer is not None
        cookie = self._fresh_cookie(now_ns)
        if cookie is None:
            hello = handshake_message(MessageType.HELLO, hello_id, message, self._mac1_key)
        else:
            kind = MessageType.COOKIE_HELLO
            hello = cookie_hello(handshake_message(kind, hello_id, message, self._mac1_key), cookie)
        self._hello_macs[hello_id] = hello_mac1(hello)
        while len(self._hello_macs) > PENDING_HELLOS:
            del self._hello_macs[next(iter(self._hello_macs))]
        self.outbox.append((hello, self.peer))
        # And where the peer was last heard from, if that differs (it roamed away from the
        # configured address, or the name now points elsewhere): one of the two reaches it. The
        # responder refuses the second copy as replayed, for one keyed hash.
        last = None if self.current is None else self.current.peer
        if last is not None and last != self.peer:
            self.outbox.append((hello, last))
        self.hellos_sent += 1
        self._next_hello_ns = now_ns + HELLO_RETRY_NS

    # --- receive ----------------------------------------------------------------------------

    def receive(self, data: bytes, addr: Address | None, now_ns: int) -> Received:
        """Handle one datagram; never raises on its content."""
        try:
            header = peek(data)
            if header.type is MessageType.DATA:
                return self._data(data, header, addr, now_ns)
            if header.type in HELLO_TYPES:
                return self._hello(data, header, addr, now_ns)
            if header.type is MessageType.COOKIE:
                return self._cookie_reply(data, header, now_ns)
            return self._response(data, header, addr, now_ns)
        except WireError as exc:
            return Received(ReceiveStatus(exc.reason), None, str(exc))

    def _lookup(self, index: int) -> tuple[Keyed | None, bool]:
        """The session a DATA datagram's direction id names, and whether it is a pending one."""
        current = self.current
        if current is not None and current.receive_id == index:  # nearly every datagram
            return current, False
        for keyed in (current, self.previous):
            if keyed is not None and keyed.receive_id == index:
                return keyed, False
        pending = self._pending.get(index)
        return pending, pending is not None

    def _data(self, data: bytes, header: Header, addr: Address | None, now_ns: int) -> Received:
        keyed, confirming = self._lookup(header.index)
        if keyed is None:
            ours = (k.send_id for k in (self.current, self.previous) if k is not None)
            if header.index in ours:
                return Received(ReceiveStatus.REFLECTED, None, "our own DATA came back")
            known = header.index in self._retired
            status = ReceiveStatus.WRONG_SESSION if known else ReceiveStatus.UNKNOWN_SESSION
            return Received(status, None, f"session {header.index:#010x}")
        verdict = keyed.replay.verdict(header.seq)
        if verdict != "ok":  # cheapest first: a replay costs no AEAD
            return Received(
                ReceiveStatus(verdict), None, f"seq {header.seq} session {header.index:#010x}"
            )
        datagram = open_data(data, header, keyed.receive)
        newest = header.seq > keyed.replay.highest
        keyed.replay.accept(header.seq)
        keyed.last_rx_ns = now_ns
        if confirming:
            self._drop_pending(header.index)
            keyed.peer = addr
            self._adopt(keyed)
            self._move("confirm")
        elif addr is not None and addr != keyed.peer:
            if newest and self._may_roam(addr):
                self._roam(keyed, addr)
            else:
                self.from_other_address += 1
        if keyed is self.current and not keyed.receiving:
            self._start_receiving(keyed)
        return Received(ReceiveStatus.OK, datagram)

    def _may_roam(self, addr: Address) -> bool:
        """Whether a session may move to ``addr``: a responder with ``allowed_hosts`` only to one
        of them (the same rule as for opening a session)."""
        return self.allowed_hosts is None or addr[0] in self.allowed_hosts

    def _roam(self, keyed: Keyed, addr: Address) -> None:
        """The newest authentic DATA came from ``addr``: send there. Only the session it arrived
        under moves (the initiator's previous session stops sending anyway)."""
        old, keyed.peer = keyed.peer, addr
        keyed.roams += 1
        self.roams += 1
        if keyed is self.current:
            self.news.append(Roamed(keyed.session_id, old, addr))

    def set_peer(self, peer: Address | None) -> None:
        """Initiator: the configured address, as the shell last resolved it (HELLOs go there)."""
        self.peer = peer

    def set_allowed_hosts(self, hosts: frozenset[str] | None) -> None:
        """Responder: the hosts ``--peer`` names, as the shell last resolved them."""
        self.allowed_hosts = hosts

    def _start_receiving(self, keyed: Keyed) -> None:
        keyed.receiving = True
        if self.previous is not None:
            self._retire(self.previous)
            self.previous = None
        self.news.append(Receiving(keyed.session_id))

    def _hello(self, data: bytes, header: Header, addr: Address | None, now_ns: int) -> Received:
        message = noise_part(data, self._mac1_key)  # one keyed hash: forgeries stop here
        ephemeral = message[:DH_BYTES]
        if ephemeral in self._seen_set:  # a copy of a HELLO already handled: no Noise work
            return Received(ReceiveStatus.REPLAYED, None, "a HELLO already handled")
        if self.role is Role.INITIATOR:
            ours = any(h.ephemeral_public == message[:DH_BYTES] for h in self._hellos.values())
            if ours:
                return Received(ReceiveStatus.REFLECTED, None, "our own HELLO came back")
            # Another operator? Read it (the PSK authenticates it) to say so by name.
            _, payload = Responder.read_first(self.psk, PROLOGUE, message)
            self._remember(ephemeral)
            role = HandshakePayload.unpack(payload).role
            return Received(
                ReceiveStatus.WRONG_ROLE, None, f"a HELLO from a peer that is an {role} too"
            )
        if self.allowed_hosts is not None and (addr is None or addr[0] not in self.allowed_hosts):
            host = "?" if addr is None else addr[0]
            return Received(
                ReceiveStatus.UNEXPECTED_HANDSHAKE, None, f"HELLO from {host}, not a --peer host"
            )
        proven = header.type is MessageType.COOKIE_HELLO and self._jar.proves(data, addr, now_ns)
        wants_work = proven or self._plain.has_token(addr, now_ns)  # else refused anyway
        if wants_work and not self._demand.spend(now_ns):  # more this tick than it may read
            self._loaded_until_ns = now_ns + UNDER_LOAD_NS
        if not proven:
            why = self._cookie_first(addr, now_ns)
            if why:
                return self._answer_cookie(data, header, addr, now_ns, why)
        limited = self._admit_hello(addr, now_ns, proven)  # before any Noise work
        if limited:
            if proven:
                return Received(ReceiveStatus.RATE_LIMITED, None, limited)
            return self._answer_cookie(data, header, addr, now_ns, limited)
        responder, raw = Responder.read_first(self.psk, PROLOGUE, message)
        hello = HandshakePayload.unpack(raw)
        # Authentic from here on: remember it, so every copy is refused above, cheaply (the real
        # initiator never sends one ephemeral twice), and no HELLO ever costs a DH twice.
        self._remember(ephemeral)
        refused = self._refuses_role(hello.role, "operator")
        if refused:
            return Received(ReceiveStatus.WRONG_ROLE, None, f"a HELLO from {refused}")
        behind_ns = now_ns + self.wall_offset_ns - hello.timestamp_ns
        if behind_ns > HELLO_WINDOW_NS:
            return Received(
                ReceiveStatus.STALE_HELLO,
                None,
                f"stamped {behind_ns / 1e9:.0f} s before this host's clock (more than "
                f"{HELLO_WINDOW_NS // 1_000_000_000} s: captured, or the hosts' clocks differ)",
            )
        fresh = hello.timestamp_ns > self._newest_hello_ts
        if not fresh and self.alive(now_ns):
            return Received(
                ReceiveStatus.STALE_HELLO, None, "not newer than the newest HELLO answered"
            )
        self._newest_hello_ts = max(self._newest_hello_ts, hello.timestamp_ns)
        reply = HandshakePayload(self._said_role, self.params, now_ns + self.wall_offset_ns)
        message2, keys = responder.write_second(self.entropy(32), reply.pack())
        if addr is not None:
            response = handshake_message(
                MessageType.RESPONSE, header.index, message2, self._mac1_key
            )
            self.outbox.append((response, addr))
        self.hellos_answered += 1
        differs = mismatch(self.params, hello.params)
        if differs is not None:
            if self._current_mismatch(addr, hello.timestamp_ns, behind_ns, now_ns):
                self.refusal = differs
                self.served_since_refusal = False
                self.news.append(Refused(differs))
            return Received(ReceiveStatus.MISMATCH, None, differs)
        keyed = self._keyed(keys, addr, now_ns)
        self._add_pending(keyed, addr, now_ns, proven)
        return Received(
            ReceiveStatus.HANDSHAKE, None, f"answered; pending session {keyed.session_id:#010x}"
        )

    def hello_over_budget(self, kind: int, addr: Address | None, now_ns: int) -> bool:
        """Whether a HELLO of type ``kind`` from ``addr`` now would be ``rate_limited`` whatever
        it holds: no cookie reply is left for it (this tick's, or its source's), and this tick's
        handshakes or its lane's bucket of its source are spent (or, for a plain HELLO, the
        responder is under load).
        Changes nothing, and costs counters and a dict lookup, so the shell may refuse such a
        datagram unread (a flood's bulk costs no keyed hash); a forger cannot spend anyone's
        bucket (only HELLOs whose mac1 checks do, :meth:`_admit_hello`)."""
        if self.role is not Role.RESPONDER or kind not in HELLO_TYPES:
            return False
        if self._cookie_replies.has_room(now_ns) and self._cookie_buckets.has_token(addr, now_ns):
            return False  # it may at least earn a cookie: read it
        if not self._work.has_room(now_ns):
            return True
        if kind == MessageType.COOKIE_HELLO and self._proven.has_token(addr, now_ns):
            return False  # if its mac2 proves nothing, it is a plain HELLO: judged below
        return self._loaded(now_ns) or not self._plain.has_token(addr, now_ns)

    def may_cost_noise_work(self, kind: int, addr: Address | None, now_ns: int) -> bool:
        """Whether a handshake message of type ``kind`` from ``addr`` may get Noise work now
        (a read, a DH): a RESPONSE to an initiator, or a HELLO that the budgets would not send
        to a cookie. Changes nothing; the shell keeps such a message for a tick's start."""
        if kind == MessageType.RESPONSE:
            return self.role is Role.INITIATOR
        if self.role is not Role.RESPONDER or kind not in HELLO_TYPES:
            return False
        if not self._work.has_room(now_ns):
            return False
        if kind == MessageType.COOKIE_HELLO and self._proven.has_token(addr, now_ns):
            return True  # if its mac2 proves its address
        return not self._loaded(now_ns) and self._plain.has_token(addr, now_ns)

    def _loaded(self, now_ns: int) -> bool:
        """Whether this responder is under load: within ``UNDER_LOAD_NS``, a tick read more new
        authentic-looking HELLOs that could have Noise work (their source has a token) than its
        ``HANDSHAKES_PER_TICK``, one found the pending table full, or Noise work ran beyond
        ``NOISE_WORK_RATE_PER_S``.
        Then only HELLOs whose mac2 proves their address get Noise work; a flood keeps the load
        on for as long as it lasts."""
        return self._loaded_until_ns is not None and now_ns < self._loaded_until_ns

    def _cookie_first(self, addr: Address | None, now_ns: int) -> str:
        """Why a HELLO without a proving mac2 gets a cookie and no Noise work (``""``: it may have
        Noise work): the responder is under load, or its source's plain bucket is spent (by a
        flood that may spoof that address: its real owner receives the cookie, a spoofer not)."""
        if self._loaded(now_ns):
            return "under load"
        if not self._plain.has_token(addr, now_ns):
            return f"this source's {SOURCE_HELLO_RATE_PER_S:g} HELLOs a second are spent"
        return ""

    def _answer_cookie(
        self, data: bytes, header: Header, addr: Address | None, now_ns: int, why: str
    ) -> Received:
        """Answer a HELLO with a cookie for its source (no Noise work), within this tick's
        ``COOKIES_PER_TICK``; else it is ``rate_limited``."""
        if addr is None or not self._cookie_buckets.touch(addr, now_ns):
            spent = f"this source's {SOURCE_COOKIE_RATE_PER_S:g} cookies a second are spent"
            return Received(ReceiveStatus.RATE_LIMITED, None, f"{why}; {spent}")
        if not self._cookie_replies.spend(now_ns):
            return Received(
                ReceiveStatus.RATE_LIMITED, None, f"{why}; this tick's cookie replies are spent"
            )
        self._cookie_buckets.spend(addr, now_ns)
        self.outbox.append((self._jar.reply(data, header.index, addr, now_ns), addr))
        return Received(ReceiveStatus.COOKIE, None, f"{why}: answered with a cookie")

    def _admit_hello(self, addr: Address | None, now_ns: int, proven: bool) -> str:
        """Whether a new authentic-looking HELLO from ``addr`` may have Noise work now: ``""``
        if so (a token of its source's lane and of this tick are spent), else why not. The
        cheapest refusals first (a counter, then one dict entry), so a flood beyond the budgets
        costs no more than that. A global budget found spent puts the responder under load."""
        if not self._work.has_room(now_ns):
            self._loaded_until_ns = now_ns + UNDER_LOAD_NS
            return f"this tick's {HANDSHAKES_PER_TICK} handshakes are spent"
        lane = self._proven if proven else self._plain
        if not lane.touch(addr, now_ns):
            return f"this source's {SOURCE_HELLO_RATE_PER_S:g} HELLOs a second are spent"
        if addr not in self._pending_of:
            young = self._young_pending(now_ns, proven)
            host = None if addr is None else addr[0]
            if len(young) >= PENDING_SOURCES:
                self._loaded_until_ns = now_ns + UNDER_LOAD_NS
                return f"{PENDING_SOURCES} sources' pending sessions are all young"
            if sum(1 for a in young if (None if a is None else a[0]) == host) >= PENDING_PER_HOST:
                # One host's share: not a global load (its ports get cookies; a proven one
                # takes an unproven port's place, _make_room).
                return f"this host's {PENDING_PER_HOST} ports' pending sessions are all young"
        lane.spend(addr, now_ns)
        self._work.spend(now_ns)
        if not self._noise_rate.touch(None, now_ns):
            self._loaded_until_ns = now_ns + UNDER_LOAD_NS
        else:
            self._noise_rate.spend(None, now_ns)
        return ""

    def _young_pending(self, now_ns: int, proven: bool = False) -> set[Address | None]:
        """The sources with a young pending session (past its lifetime, one makes room); with
        ``proven``, only those whose young sessions include a proven one (its HELLO's mac2)."""
        return {
            a
            for a, at, by_cookie in self._pending_meta.values()
            if now_ns - at <= PENDING_LIFETIME_NS and (by_cookie or not proven)
        }

    def _add_pending(self, keyed: Keyed, addr: Address | None, now_ns: int, proven: bool) -> None:
        """``keyed`` is one of ``addr``'s pending sessions, its oldest making room past
        ``PENDING_PER_SOURCE``; other sources' make room only once past
        ``PENDING_LIFETIME_NS`` (:meth:`_admit_hello` refused this HELLO otherwise), or, for a
        ``proven`` source, if they proved nothing (:meth:`_make_room`)."""
        own = self._pending_of.get(addr)
        while own and len(own) >= PENDING_PER_SOURCE:
            self._drop_pending(own[0])
        for receive_id, (_, at, _) in list(self._pending_meta.items()):
            if now_ns - at > PENDING_LIFETIME_NS:  # dead: the initiator gave up on it
                self._drop_pending(receive_id)
        if proven and addr not in self._pending_of:
            self._make_room(addr, now_ns)
        self._pending[keyed.receive_id] = keyed
        self._pending_of.setdefault(addr, deque()).append(keyed.receive_id)
        self._pending_meta[keyed.receive_id] = (addr, now_ns, proven)

    def _make_room(self, addr: Address | None, now_ns: int) -> None:
        """A proven source's first pending session: where the table (``PENDING_SOURCES``) or
        its host (``PENDING_PER_HOST``) is full of young sources, the oldest that proved
        nothing make room (:meth:`_admit_hello` counted only proven ones, so there is one)."""
        host = None if addr is None else addr[0]

        def of_host(a: Address | None) -> bool:
            return (None if a is None else a[0]) == host

        young = self._young_pending(now_ns)
        proven = self._young_pending(now_ns, proven=True)
        unproven = [a for a in self._pending_of if a in young and a not in proven]  # oldest first
        while len(young) >= PENDING_SOURCES and unproven:
            self._drop_source(unproven.pop(0), young)
        while sum(1 for a in young if of_host(a)) >= PENDING_PER_HOST:
            victim = next((a for a in unproven if of_host(a)), None)
            if victim is None:
                break
            unproven.remove(victim)
            self._drop_source(victim, young)

    def _drop_source(self, source: Address | None, young: set[Address | None]) -> None:
        for receive_id in list(self._pending_of.get(source, ())):
            self._drop_pending(receive_id)
        young.discard(source)
        self.pending_evicted += 1

    def _drop_pending(self, receive_id: int | None) -> Keyed | None:
        """Forget one pending session (confirmed, replaced or expired); returns it."""
        keyed = None if receive_id is None else self._pending.pop(receive_id, None)
        if keyed is None:
            return None
        source, _, _ = self._pending_meta.pop(keyed.receive_id)
        own = self._pending_of[source]
        own.remove(keyed.receive_id)
        if not own:
            del self._pending_of[source]
        return keyed

    def _current_mismatch(
        self, addr: Address | None, timestamp_ns: int, behind_ns: int, now_ns: int
    ) -> bool:
        """Whether a mismatched HELLO is a live operator's (it refuses) and not a capture's:
        stamped near this host's clock, or following its source's previous one as a live
        operator's retry would (the timestamp step matching the arrival step)."""
        last = self._mismatch_from.pop(addr, None)
        self._mismatch_from[addr] = (timestamp_ns, now_ns)
        while len(self._mismatch_from) > SOURCES_TRACKED:
            del self._mismatch_from[next(iter(self._mismatch_from))]
        if behind_ns <= HELLO_CURRENT_NS:  # ahead counts too, as the window lets it in
            return True
        if last is None or timestamp_ns <= last[0]:
            return False
        return abs((timestamp_ns - last[0]) - (now_ns - last[1])) <= RETRY_MATCH_NS

    def _fresh_cookie(self, now_ns: int) -> bytes | None:
        """Initiator: the cookie its HELLOs carry, if it has one younger than
        ``COOKIE_LIFETIME_NS``."""
        if self._cookie is None or now_ns - self._cookie[1] > COOKIE_LIFETIME_NS:
            return None
        return self._cookie[0]

    def _cookie_reply(self, data: bytes, header: Header, now_ns: int) -> Received:
        """Initiator: a responder under load sent a cookie for one of its HELLOs; keep it and
        send a HELLO with mac2 at once (once per HELLO: each HELLO's mac1 is used once)."""
        if self.role is Role.RESPONDER or self.state is State.REFUSED:
            return Received(
                ReceiveStatus.UNEXPECTED_HANDSHAKE, None, "a cookie this side did not ask for"
            )
        hello_mac = self._hello_macs.get(header.index)
        if hello_mac is None:
            why = f"a cookie for no HELLO {header.index:#010x}"
            return Received(ReceiveStatus.UNEXPECTED_HANDSHAKE, None, why)
        cookie = self._jar.open(data, hello_mac)  # bad_auth unless a PSK holder's
        del self._hello_macs[header.index]
        self._cookie = (cookie, now_ns)
        self.cookies_received += 1
        if self.state is State.ESTABLISHED and self.alive(now_ns):
            return Received(ReceiveStatus.COOKIE, None, "a cookie; the current session is alive")
        if self.peer is not None:
            self._send_hello(now_ns)
        return Received(
            ReceiveStatus.COOKIE, None, "the responder is under load: HELLOs now carry its cookie"
        )

    def _response(self, data: bytes, header: Header, addr: Address | None, now_ns: int) -> Received:
        if self.role is Role.RESPONDER or self.state is State.REFUSED:
            return Received(
                ReceiveStatus.UNEXPECTED_HANDSHAKE, None, "a RESPONSE this side did not ask for"
            )
        initiator = self._hellos.get(header.index)
        if initiator is None:
            noise_part(data, self._mac1_key)  # raises bad_auth unless authentic: then it is named
            if header.index in self._sent_ids:
                return Received(
                    ReceiveStatus.SUPERSEDED, None, "answer to a HELLO already superseded"
                )
            return Received(
                ReceiveStatus.UNEXPECTED_HANDSHAKE, None, f"no HELLO {header.index:#010x}"
            )
        raw, keys = initiator.read_second(noise_part(data, self._mac1_key))
        reply = HandshakePayload.unpack(raw)
        refused = self._refuses_role(reply.role, "teleoperator")
        if refused:
            return Received(ReceiveStatus.WRONG_ROLE, None, f"a RESPONSE from {refused}")
        self._hellos.clear()  # any other answer to these is superseded (_sent_ids)
        if self.state is State.ESTABLISHED and self.alive(now_ns):
            # The session came back while we asked for a new one (a stall, not a restart):
            # keep it; a rekey would only reset both sides' playout for nothing.
            return Received(ReceiveStatus.SUPERSEDED, None, "the current session is alive again")
        differs = mismatch(self.params, reply.params)
        if differs is not None:
            self.refusal = differs
            self.served_since_refusal = False
            self._move("mismatch")
            self.news.append(Refused(differs))
            return Received(ReceiveStatus.MISMATCH, None, differs)
        # The answer's source is where the responder is now (the HELLO went to the configured
        # address and to the last authentic one): send there.
        self._adopt(self._keyed(keys, addr if addr is not None else self.peer, now_ns))
        self._move("response")
        self._next_hello_ns = None
        return Received(ReceiveStatus.HANDSHAKE, None, "session established")

    @property
    def _said_role(self) -> str:
        """The role this side's handshakes carry (a re-sent log says so)."""
        return self.role_name + (RESENT if self.resent else "")

    def _refuses_role(self, role: str, expected: str) -> str:
        """Why a handshake of a peer saying ``role`` is refused (``""``: it is not): another
        role, or a re-sent log this side does not accept."""
        if role == expected:
            return ""
        if role == expected + RESENT:
            if self.accept_resent:
                return ""
            return f"an {role}: hapnet replay --send; a daemon takes one only with --accept-resent"
        article = "an" if role.startswith("o") else "a"
        return f"a peer that is {article} {role or 'unknown role'}"

    # --- sessions ---------------------------------------------------------------------------

    def _keyed(self, keys: SessionKeys, peer: Address | None, now_ns: int) -> Keyed:
        forward, backward = direction_ids(keys)
        outbound, inbound = forward, backward
        if self.role is Role.INITIATOR:
            send, receive = keys.initiator_to_responder, keys.responder_to_initiator
        else:
            send, receive = keys.responder_to_initiator, keys.initiator_to_responder
            outbound, inbound = inbound, outbound
        return Keyed(
            forward,
            inbound,
            outbound,
            ChaCha20Poly1305(send),
            ChaCha20Poly1305(receive),
            peer,
            ReplayWindow(self.replay_window),
            now_ns,
        )

    def _retire(self, keyed: Keyed) -> None:
        self._retired.append(keyed.receive_id)
        while len(self._retired) > RETIRED_SESSIONS:
            self._retired.popleft()

    def _adopt(self, keyed: Keyed) -> None:
        """Send under ``keyed`` from now on. The responder receives under it at once; the
        initiator keeps receiving under the old session until ``keyed``'s first DATA."""
        old = self.current
        if self.previous is not None:  # a second handshake before the first one's DATA came
            self._retire(self.previous)
            self.previous = None
        if old is not None:
            if self.role is Role.INITIATOR and old.receiving:
                self.previous = old
            else:
                self._retire(old)
        self.current = keyed
        self.served_since_refusal = self.refusal is not None
        replaced = None if old is None else old.session_id
        self.news.append(Established(keyed.session_id, keyed.peer, replaced))

    def _remember(self, ephemeral: bytes) -> None:
        self._seen.append(ephemeral)
        self._seen_set.add(ephemeral)
        while len(self._seen) > SEEN_HELLOS:
            self._seen_set.discard(self._seen.popleft())

    # --- send -------------------------------------------------------------------------------

    def seal(
        self,
        codec: int,
        k: int,
        frame: Frame,
        send_ns: int,
        echo_ns: int,
        hold_ns: int,
        flags: int = 0,
    ) -> tuple[Datagram, bytes, Address] | None:
        """Seal a frame under the current session; None when there is none (or no peer yet).
        The datagram acknowledges the newest sequence number received under that session."""
        keyed = self.current
        if keyed is None or keyed.peer is None:
            return None
        ack = keyed.replay.highest + 1
        datagram = Datagram(
            keyed.send_id, keyed.tx_seq, codec, k, frame, send_ns, echo_ns, hold_ns, flags, ack
        )
        data = seal(datagram, keyed.send)
        keyed.tx_seq += 1
        return datagram, data, keyed.peer
