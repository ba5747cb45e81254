"""The responder's pending table under a handshake storm: a hypothesis state machine over honest
operators at several source addresses, a flooder replaying every HELLO it has captured (from its
own address and from theirs), and time.

Invariants: a source holds at most its own newest 8 pending sessions, and the newest a source
was answered stays pending while it is young whatever other sources send; no HELLO is ever
answered (a DH) twice; a source beyond its bucket or a tick beyond its budget gets no Noise work
at all; what the shell would refuse unread is refused with nothing done; an operator that gets
a cookie under load proves its address with its next HELLO."""

from __future__ import annotations

from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from hapnet.session import (
    MS,
    PENDING_LIFETIME_NS,
    PENDING_PER_HOST,
    PENDING_PER_SOURCE,
    PENDING_SOURCES,
    Session,
)
from hapnet.wire import MessageType
from hapnet.wire.packet import noise_part
from tests.test_session import MAC1, WALL_NS, operator, send, teleoperator

SOURCES = [(f"10.1.0.{i}", 1000 + i) for i in range(4)]
FLOODER = ("10.6.6.6", 666)


def ephemeral_of(hello: bytes) -> bytes:
    return noise_part(hello, MAC1)[:32]


class PendingTable(RuleBasedStateMachine):
    @initialize(seed=st.integers(0, 2**16))
    def start(self, seed: int) -> None:
        self.seed = seed
        self.now = 10 * MS
        self.to = teleoperator(seed)
        self.captured: list[bytes] = []
        self.answered: dict[bytes, int] = {}  # ephemeral -> RESPONSEs sent for it
        self.newest: dict[tuple[str, int], tuple[int, int]] = {}  # source -> (session, at)
        self.operators: dict[tuple[str, int], Session] = {}

    def _receive(self, hello: bytes, source: tuple[str, int]) -> tuple[str, bytes | None]:
        """Deliver a HELLO; its status and what was sent back (a RESPONSE or a COOKIE)."""
        over = self.to.hello_over_budget(hello[1], source, self.now)
        pending_before = set(self.to._pending)
        status = self.to.receive(hello, source, self.now).status
        assert len(self.to.outbox) in (0, 1)
        reply = self.to.outbox.pop()[0] if self.to.outbox else None
        if reply is not None and reply[1] == MessageType.RESPONSE:
            ephemeral = ephemeral_of(hello)
            self.answered[ephemeral] = self.answered.get(ephemeral, 0) + 1
        if over:  # what the shell refuses unread: refused here too, with nothing done
            assert status in ("rate_limited", "replayed") and reply is None
            assert set(self.to._pending) == pending_before
        if status == "handshake":
            (added,) = set(self.to._pending) - pending_before
            self.newest[source] = (added, self.now)
        elif status in ("rate_limited", "cookie"):  # no Noise work: nothing changed
            assert set(self.to._pending) == pending_before
            kind = None if reply is None else reply[1]
            assert kind == (None if status == "rate_limited" else MessageType.COOKIE)
        return str(status), reply

    @rule(which=st.integers(0, len(SOURCES) - 1))
    def an_operator_says_hello(self, which: int) -> None:
        self.seed += 1
        op = operator(self.seed, wall=WALL_NS + self.now)
        op.poll(self.now)
        hello = op.outbox.pop()[0]
        op.outbox.clear()
        self.captured.append(hello)
        source = SOURCES[which]
        status, answer = self._receive(hello, source)
        if status == "cookie" and answer is not None:  # under load: it proves its address
            assert op.receive(answer, ("10.0.0.2", 2), self.now).status == "cookie"
            (cookied, _), *_ = op.outbox
            op.outbox.clear()
            assert cookied[1] == MessageType.COOKIE_HELLO
            self.captured.append(cookied)
            status, answer = self._receive(cookied, source)
            assert status != "cookie", "a proven source never gets a second cookie"
        if status == "handshake" and answer is not None:
            assert op.receive(answer, ("10.0.0.2", 2), self.now).status == "handshake"
            self.operators[source] = op

    @rule(index=st.integers(0, 10**6), burst=st.integers(1, 40), spoof=st.booleans())
    def the_flooder_replays(self, index: int, burst: int, spoof: bool) -> None:
        if not self.captured:
            return
        for n in range(burst):
            hello = self.captured[(index + n) % len(self.captured)]
            source = SOURCES[(index + n) % len(SOURCES)] if spoof else FLOODER
            self._receive(hello, source)  # answered only if its first copy had no Noise work

    @rule(index=st.integers(0, 10**6), burst=st.integers(1, 60))
    def the_flooder_sends_distinct_captures_from_many_ports(self, index: int, burst: int) -> None:
        for n in range(burst):
            self.seed += 1
            captured = operator(self.seed, wall=WALL_NS + self.now - 30_000 * MS)
            captured.poll(0)
            self._receive(captured.outbox.pop()[0], (FLOODER[0], 20_000 + (index + n) % 500))
        young = [a for a in self.to._young_pending(self.now) if a is not None]
        assert sum(1 for a in young if a[0] == FLOODER[0]) <= PENDING_PER_HOST

    @rule(which=st.integers(0, len(SOURCES) - 1))
    def an_answered_operator_confirms(self, which: int) -> None:
        source = SOURCES[which]
        op = self.operators.pop(source, None)
        if op is None or not op.established:
            return
        status = self.to.receive(send(op, self.now), source, self.now).status
        entry = self.newest.get(source)
        if entry is not None and op.current is not None and entry[0] == op.current.send_id:
            self.newest.pop(source)
            if self.now - entry[1] <= PENDING_LIFETIME_NS:
                assert status == "ok", "the young newest pending session of its source confirms"

    @rule(ms=st.integers(1, 1500))
    def time_passes(self, ms: int) -> None:
        self.now += ms * MS

    @invariant()
    def one_pending_per_source_and_the_young_newest_kept(self) -> None:
        to = self.to
        assert len(to._pending) == len(to._pending_meta)
        assert len(to._pending) == sum(len(own) for own in to._pending_of.values())
        assert all(0 < len(own) <= PENDING_PER_SOURCE for own in to._pending_of.values())
        assert len(to._pending_of) <= PENDING_SOURCES + 1  # a dead one goes when room is asked
        for source, (session, at) in self.newest.items():
            if self.now - at <= PENDING_LIFETIME_NS and to._pending_of.get(source):
                assert to._pending_of[source][-1] == session
            if self.now - at <= PENDING_LIFETIME_NS and source in SOURCES:
                assert session in to._pending, "a young newest pending session was evicted"

    @invariant()
    def no_hello_costs_a_dh_twice(self) -> None:
        assert all(count == 1 for count in self.answered.values())


PendingTable.TestCase.settings = settings(max_examples=60, stateful_step_count=30, deadline=None)
test_pending_table = PendingTable.TestCase
