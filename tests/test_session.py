"""The session layer: a hypothesis state machine over any interleaving of hellos, data, replays,
reflections, restarts, old runs' datagrams and garbage, and the rules one by one."""

from __future__ import annotations

import random
from collections.abc import Callable

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from hapnet.admission import COOKIE_SECRET_NS, UNDER_LOAD_NS, SourceBuckets
from hapnet.core.codecs.base import Frame
from hapnet.session import (
    COOKIES_PER_TICK,
    HANDSHAKES_PER_TICK,
    HELLO_RETRY_NS,
    HELLO_WINDOW_NS,
    MS,
    NOISE_WORK_RATE_PER_S,
    PENDING_LIFETIME_NS,
    PENDING_PER_HOST,
    PENDING_PER_SOURCE,
    PENDING_SOURCES,
    SOURCE_COOKIE_BURST,
    SOURCE_HELLO_BURST,
    SOURCE_HELLO_RATE_PER_S,
    TRANSITIONS,
    Established,
    Receiving,
    Refused,
    Session,
    State,
)
from hapnet.status import HANDSHAKE_STATUSES, SESSION_STATUSES
from hapnet.wire import PROLOGUE, HandshakePayload, LinkParams, MessageType
from hapnet.wire.noise import Initiator, Responder
from hapnet.wire.packet import COOKIE_MESSAGE_BYTES, handshake_message, mac1_key, noise_part

MAC1 = mac1_key(bytes(range(32)))

PSK = bytes(range(32))
PARAMS = LinkParams(3, 2, 10, 1, 40.0, 1000.0)
OP = ("10.0.0.1", 1)
TO = ("10.0.0.2", 2)
EVIL = ("10.6.6.6", 666)
FRAME = Frame(0, np.zeros((1, 1)), np.zeros(1), np.zeros(1, dtype=np.uint8))


def entropy(seed: int) -> Callable[[int], bytes]:
    rng = random.Random(seed)
    return lambda n: rng.randbytes(n)


WALL_NS = 10**18
"""The wall clock's Unix time at the monotonic clock's zero, for HELLO timestamps."""


def operator(seed: int, params: LinkParams = PARAMS, wall: int = WALL_NS) -> Session:
    return Session("operator", params, PSK, entropy(seed), peer=TO, wall_offset_ns=wall)


def teleoperator(seed: int, peer: tuple[str, int] | None = None) -> Session:
    return Session("teleoperator", PARAMS, PSK, entropy(seed), peer=peer, wall_offset_ns=WALL_NS)


def exchange(a: Session, b: Session, now: int) -> None:
    """Deliver each side's outbox to the other until both are empty (an ideal network)."""
    while a.outbox or b.outbox:
        for src, dst, addr in ((a, b, OP), (b, a, TO)):
            out, src.outbox = src.outbox, []
            for data, _ in out:
                dst.receive(data, addr, now)


def kinds(outbox: list[tuple[bytes, tuple[str, int]]]) -> list[MessageType]:
    """The message types of an outbox's datagrams."""
    return [MessageType(data[1]) for data, _ in outbox]


def send(session: Session, now: int) -> bytes:
    sealed = session.seal(2, 10, FRAME, now, 0, 0)
    assert sealed is not None
    return sealed[1]


def connect(seed: int = 0) -> tuple[Session, Session]:
    op, to = operator(seed), teleoperator(seed + 1)
    op.poll(0)
    exchange(op, to, 0)
    assert op.established and not to.established
    assert to.receive(send(op, MS), OP, MS).status == "ok"  # confirms the pending session
    assert to.established and op.session_id == to.session_id
    return op, to


def snapshot(s: Session) -> tuple[object, ...]:
    return (s.state, s.session_id, tuple(sorted(s._pending)), s.current and s.current.peer)


class SessionMachine(RuleBasedStateMachine):
    """Operator and teleoperator over a lossy, reordering, duplicating network, with an attacker
    who has captured everything on the wire, including a whole earlier run's traffic."""

    @initialize(seed=st.integers(0, 2**16))
    def start(self, seed: int) -> None:
        self.seed = seed
        self.now = 10 * MS
        self.op, self.to = operator(seed), teleoperator(seed + 1)
        self.network: list[tuple[bytes, str]] = []  # (datagram, "to_op" | "to_to")
        self.captured: list[tuple[bytes, str]] = []
        self.accepted: set[bytes] = set()
        # An earlier run with the same key, entirely captured by the attacker.
        old_op, old_to = operator(seed + 7), teleoperator(seed + 8)
        old_op.poll(0)
        self.old: list[bytes] = [d for d, _ in old_op.outbox]
        exchange(old_op, old_to, 0)
        first = send(old_op, MS)
        assert old_to.receive(first, OP, MS).status == "ok"
        self.old += [first, send(old_to, MS), send(old_op, 2 * MS)]
        self.sealed_by: dict[bytes, tuple[str, int]] = {}  # datagram -> (sender role, session)

    def _ship(self, session: Session, direction: str) -> None:
        out, session.outbox = session.outbox, []
        for data, _ in out:
            self.network.append((data, direction))
            self.captured.append((data, direction))

    @rule(ms=st.integers(1, 400))
    def time_passes(self, ms: int) -> None:
        self.now += ms * MS
        self.op.poll(self.now)
        self._ship(self.op, "to_to")

    @rule(side=st.sampled_from(["op", "to"]))
    def send_data(self, side: str) -> None:
        session = self.op if side == "op" else self.to
        sealed = session.seal(2, 10, FRAME, self.now, 0, 0)
        if sealed is not None:
            datagram, data, _ = sealed
            self.sealed_by[data] = (session.role_name, datagram.session)
            entry = (data, "to_to" if side == "op" else "to_op")
            self.network.append(entry)
            self.captured.append(entry)

    @rule(index=st.integers(0, 10**6), action=st.sampled_from(["deliver", "drop", "duplicate"]))
    def network_acts(self, index: int, action: str) -> None:
        if not self.network:
            return
        data, direction = self.network[index % len(self.network)]
        if action == "drop":
            self.network.pop(index % len(self.network))
            return
        if action == "deliver":
            self.network.pop(index % len(self.network))
        self._deliver(data, direction)

    @rule()
    def network_delivers_everything_in_order(self) -> None:
        while self.network:
            self._deliver(*self.network.pop(0))

    @rule(ms=st.integers(1, 300))
    def an_honest_round(self, ms: int) -> None:
        """Time passes, then each side sends data and the network delivers all (sessions form)."""
        self.time_passes(ms)
        self.network_delivers_everything_in_order()
        for side in ("op", "to"):
            self.send_data(side)
            self.network_delivers_everything_in_order()

    def _deliver(self, data: bytes, direction: str) -> None:
        receiver = self.to if direction == "to_to" else self.op
        source = OP if direction == "to_to" else TO
        result = receiver.receive(data, source, self.now)
        if result.status == "ok":
            # Only DATA of the receiver's current session, sealed by the live peer, never twice.
            assert receiver.current is not None and result.datagram is not None
            # The current session's, or (initiator) the previous one's until the new one's DATA.
            live = {k.receive_id for k in (receiver.current, receiver.previous) if k is not None}
            assert result.datagram.session in live
            # Sealed by the other role in this very session (an in-flight datagram of a peer
            # that has since restarted is still that session's, and plays).
            peer_role = "operator" if receiver is self.to else "teleoperator"
            assert self.sealed_by[data] == (peer_role, result.datagram.session)
            assert data not in self.accepted
            self.accepted.add(data)
        self._ship(self.op, "to_to")
        self._ship(self.to, "to_op")

    @rule(index=st.integers(0, 10**6), side=st.sampled_from(["op", "to"]))
    def attacker_injects_an_old_run_datagram(self, index: int, side: str) -> None:
        self._inert(self.old[index % len(self.old)], side, EVIL)

    @rule(index=st.integers(0, 10**6))
    def attacker_reflects(self, index: int) -> None:
        if self.captured:
            data, direction = self.captured[index % len(self.captured)]
            # Back to the side that sent it, from the address it was sent to.
            self._inert(data, "op" if direction == "to_to" else "to", TO)

    @rule(garbage=st.binary(max_size=120), side=st.sampled_from(["op", "to"]))
    def attacker_sends_garbage(self, garbage: bytes, side: str) -> None:
        self._inert(garbage, side, EVIL)

    def _inert(self, data: bytes, target: str, source: tuple[str, int]) -> None:
        """An injected datagram: never accepted as data, never a new session or peer."""
        receiver = self.op if target == "op" else self.to
        before = snapshot(receiver)
        result = receiver.receive(data, source, self.now)
        assert result.status != "ok"
        after = snapshot(receiver)
        # State, session and peer as before (an answered replayed HELLO may add a pending
        # session, which only the real initiator's keys could ever confirm).
        assert (after[0], after[1], after[3]) == (before[0], before[1], before[3])
        receiver.outbox.clear()  # an answer to an attacker's replayed HELLO goes nowhere useful
        receiver.news.clear()

    @rule(side=st.sampled_from(["op", "to"]))
    def restart(self, side: str) -> None:
        self.seed += 100
        if side == "op":
            self.op = operator(self.seed, wall=WALL_NS + self.now)
        else:
            self.to = teleoperator(self.seed)

    @invariant()
    def states_follow_the_table(self) -> None:
        for session in (self.op, self.to):
            assert session.state is not State.REFUSED  # both agree: never refused
            assert session.established == (session.current is not None)
            assert (session.state is State.ESTABLISHED) == (session.current is not None)
            news = list(session.news)
            assert all(isinstance(n, Established | Receiving) for n in news)
            assert session.previous is None or session.role_name == "operator"


SessionMachine.TestCase.settings = settings(max_examples=150, stateful_step_count=40)
test_session_state_machine = SessionMachine.TestCase


def test_every_transition_is_in_the_table() -> None:
    moves = {(r, s) for (r, s, _) in TRANSITIONS}
    assert all(next_state in State for next_state in TRANSITIONS.values())
    assert State.REFUSED not in {s for (_, s) in moves}, "refused is final"


def test_handshake_then_data_both_ways() -> None:
    op, to = connect()
    assert op.receive(send(to, 2 * MS), TO, 2 * MS).status == "ok"
    assert op.state is to.state is State.ESTABLISHED


def test_a_reflected_datagram_is_named_and_changes_nothing() -> None:
    op, _ = connect()
    own = send(op, 2 * MS)
    before = snapshot(op)
    assert op.receive(own, TO, 2 * MS).status == "reflected"  # by its direction id: no crypto
    assert snapshot(op) == before
    # Even with the right direction id, the other direction's key does not open it.
    assert op.current is not None
    forged = own[:2] + op.current.receive_id.to_bytes(4, "big") + own[6:]
    assert op.receive(forged, TO, 2 * MS).status == "bad_auth"
    assert snapshot(op) == before


def test_a_reflected_hello_is_named_and_changes_nothing() -> None:
    op = operator(1)
    op.poll(0)
    hello = op.outbox.pop()[0]
    assert op.receive(hello, TO, 1).status == "reflected"
    assert op.state is State.HANDSHAKING and not op.outbox


def test_a_replayed_hello_is_refused_while_the_session_lives() -> None:
    op, to = connect()
    twin = operator(0)  # same seed: its HELLO is byte-identical to the one connect() used
    twin.poll(0)
    assert to.receive(twin.outbox.pop()[0], OP, 2 * MS).status == "replayed"
    # A hello of an earlier run (older timestamp), new to this responder: stale while alive.
    old = operator(77, wall=WALL_NS - 10**9)
    old.poll(0)
    assert to.receive(old.outbox.pop()[0], OP, 2 * MS).status == "stale_hello"
    assert not to.outbox and to.session_id == op.session_id


def old_hello(seed: int) -> bytes:
    """An authentic HELLO of an earlier run (1 s older than the run under test)."""
    old = operator(seed, wall=WALL_NS - 10**9)
    old.poll(0)
    return old.outbox.pop()[0]


def test_old_hellos_cost_their_source_no_more_than_its_bucket_when_the_link_is_dead() -> None:
    op, to = connect()
    dead = 10_000 * MS  # far past the silence limit: old hellos are answered, up to a budget
    statuses: list[str] = []
    for seed in range(SOURCE_HELLO_BURST + 5):  # one a tick: the tick's budget is no limit
        statuses.append(to.receive(old_hello(200 + seed), EVIL, dead + seed * MS).status)
    assert statuses.count("handshake") == SOURCE_HELLO_BURST
    # Beyond its bucket, a cookie instead of a DH (a spoofer may have spent the bucket of the
    # address: its real owner receives the cookie and proves it, a spoofer cannot).
    # Its cookies have a bucket too (a burst of SOURCE_COOKIE_BURST): one source's flood
    # does not take every cookie a tick may give.
    assert statuses.count("cookie") == SOURCE_COOKIE_BURST
    assert statuses.count("rate_limited") == 5 - SOURCE_COOKIE_BURST
    assert kinds(to.outbox)[-SOURCE_COOKIE_BURST:] == [MessageType.COOKIE] * SOURCE_COOKIE_BURST
    assert to.session_id == op.session_id, "answering a hello never changes the session"
    # The bucket refills at its rate: one more a 1 / rate later.
    later = dead + 100 * MS + round(1e9 / SOURCE_HELLO_RATE_PER_S)
    assert to.receive(old_hello(299), EVIL, later).status == "handshake"


def test_a_tick_gives_at_most_its_handshake_budget_whatever_the_sources() -> None:
    to = teleoperator(3)
    now = 50 * MS
    sources = [(f"10.9.0.{i}", 9) for i in range(HANDSHAKES_PER_TICK + 3)]
    statuses = [
        str(to.receive(old_hello(500 + i), src, now).status) for i, src in enumerate(sources)
    ]
    assert statuses.count("handshake") == HANDSHAKES_PER_TICK
    assert statuses.count("cookie") == 3  # no answer, and no DH, for the rest: a cookie
    assert kinds(to.outbox) == [MessageType.RESPONSE] * 2 + [MessageType.COOKIE] * 3
    # The responder is under load for UNDER_LOAD_NS: a HELLO that proves nothing gets a cookie.
    again = old_hello(500 + HANDSHAKES_PER_TICK)
    assert to.receive(again, sources[-3], now + MS).status == "cookie"
    # It had no Noise work, so it is not "seen": once the load is over, it is answered.
    assert to.receive(again, sources[-3], now + UNDER_LOAD_NS).status == "handshake"


def test_a_flood_from_one_source_never_costs_the_real_operator_its_answer() -> None:
    to = teleoperator(4)
    now = 50 * MS
    for seed in range(200):  # a replaying flooder: many distinct authentic HELLOs, 2 a tick
        for half in (0, 1):
            to.receive(old_hello(1000 + 2 * seed + half), EVIL, now + seed * MS)
    assert len(to._pending) == PENDING_PER_SOURCE, "a source's own newest, no more"
    op = operator(5, wall=WALL_NS + 1000 * MS)
    op.poll(250 * MS)
    exchange(op, to, 250 * MS)
    assert op.established
    assert to.receive(send(op, 251 * MS), OP, 251 * MS).status == "ok"
    assert to.established and to.session_id == op.session_id


def test_over_budget_says_what_the_next_hello_would_get_and_changes_nothing() -> None:
    to = teleoperator(30)
    now = 20 * MS
    hello, cookied = MessageType.HELLO, MessageType.COOKIE_HELLO
    assert not to.hello_over_budget(hello, EVIL, now)  # a source never heard from: a full bucket
    for seed in range(HANDSHAKES_PER_TICK):
        assert to.receive(old_hello(4000 + seed), ("10.3.3.3", seed), now).status == "handshake"
    assert not to.hello_over_budget(hello, EVIL, now), "a cookie is left: read it"
    for seed in range(SOURCE_COOKIE_BURST):  # EVIL's own cookies, then others' up to the tick's
        assert to.receive(old_hello(4050 + seed), EVIL, now).status == "cookie"
    for seed in range(COOKIES_PER_TICK - SOURCE_COOKIE_BURST):
        assert to.receive(old_hello(4060 + seed), ("10.3.4.4", seed), now).status == "cookie"
    assert to.hello_over_budget(hello, EVIL, now), "no handshake and no cookie left this tick"
    assert to.hello_over_budget(cookied, EVIL, now)
    assert not to.hello_over_budget(hello, OP, now + MS), "the next tick has its own"
    assert to.hello_over_budget(hello, EVIL, now + MS), "but EVIL's cookie bucket is spent"
    before = (to._plain.snapshot(), to._work.state(), to._cookie_replies.state())
    assert to.hello_over_budget(hello, OP, now) and not to.hello_over_budget(
        MessageType.DATA, OP, now
    )
    assert (to._plain.snapshot(), to._work.state(), to._cookie_replies.state()) == before
    assert to.receive(old_hello(4200), EVIL, now).status == "rate_limited"  # as it said
    assert not to.outbox[HANDSHAKES_PER_TICK + COOKIES_PER_TICK :]
    # Under load, a plain HELLO gets no Noise work: with the cookies spent, it is over budget
    # in the next tick too, while a proven source's COOKIE_HELLO is read.
    later = now + 5 * MS
    for seed in range(COOKIES_PER_TICK):
        to.receive(old_hello(4300 + seed), ("10.3.3.4", seed), later)
    assert to.hello_over_budget(hello, OP, later) and not to.hello_over_budget(cookied, OP, later)
    assert not operator(31).hello_over_budget(hello, EVIL, now), "an initiator answers no HELLO"


def test_answers_to_a_slow_paths_retries_still_confirm() -> None:
    """The round trip is longer than the retry: the initiator adopts the first answer of its
    last HELLOs, which the responder answered before the newer ones (all from one source)."""
    op, to = operator(21), teleoperator(22)
    hellos = []
    for n in range(PENDING_PER_SOURCE):
        op.poll(n * HELLO_RETRY_NS)
        hellos.append(op.outbox.pop()[0])
    answers = []
    for n, hello in enumerate(hellos):
        assert to.receive(hello, OP, 2_000 * MS + n * MS).status == "handshake"
        answers.append(to.outbox.pop()[0])
    assert op.receive(answers[0], TO, 2_100 * MS).status == "handshake"  # the oldest answer
    assert to.receive(send(op, 2_101 * MS), OP, 2_101 * MS).status == "ok"
    assert to.established and to.session_id == op.session_id


def test_one_host_holds_at_most_its_share_of_the_pending_table() -> None:
    to = teleoperator(8)
    statuses = [
        str(
            to.receive(
                old_hello(3000 + port), ("10.6.6.6", 40_000 + port), 10 * MS + port * MS
            ).status
        )
        for port in range(PENDING_PER_HOST + 2)
    ]
    assert statuses.count("handshake") == PENDING_PER_HOST
    refused = to.receive(old_hello(3100), ("10.6.6.6", 41_000), 30 * MS)
    assert refused.status == "cookie" and "this host's" in refused.detail
    # Another host is answered, and a port already pending may renew its own session.
    assert to.receive(old_hello(3101), OP, 31 * MS).status == "handshake"
    assert to.receive(old_hello(3102), ("10.6.6.6", 40_000), 32 * MS).status == "handshake"


def unthrottled(to: Session) -> Session:
    """``to`` without the rate of Noise work that puts it under load: a table of 64 young
    pending sessions needs 32 a second, more than NOISE_WORK_RATE_PER_S, so the table's own
    rules are tested apart from it."""
    to._noise_rate = SourceBuckets(10**6, 1e6, 1)
    return to


def test_young_pending_sessions_are_never_evicted_by_other_sources() -> None:
    to = unthrottled(teleoperator(6))
    now = 10 * MS
    for i in range(PENDING_SOURCES):
        assert to.receive(old_hello(2000 + i), (f"10.8.{i}.1", 8), now + i * MS).status == (
            "handshake"
        )
    young = dict(to._pending)
    refused = to.receive(old_hello(2999), ("10.7.7.7", 7), now + PENDING_SOURCES * MS)
    assert refused.status == "cookie" and "young" in refused.detail
    assert to._pending == young and kinds(to.outbox[PENDING_SOURCES:]) == [MessageType.COOKIE]
    # Once the oldest is past its lifetime, it makes room (the initiator gave up on it).
    aged = now + PENDING_LIFETIME_NS + MS
    assert to.receive(old_hello(2998), ("10.7.7.7", 7), aged).status == "handshake"
    assert len(to._pending) == PENDING_SOURCES and next(iter(young)) not in to._pending


def _responder_at_wall(seed: int) -> Session:
    """A teleoperator whose wall clock reads WALL_NS at the monotonic clock's zero."""
    return Session("teleoperator", PARAMS, PSK, entropy(seed), wall_offset_ns=WALL_NS)


@pytest.mark.parametrize("params", [PARAMS, LinkParams(3, 2, 20, 1, 40.0, 1000.0)])
def test_a_hello_stamped_past_the_window_is_stale_even_in_a_fresh_process(
    params: LinkParams,
) -> None:
    to = _responder_at_wall(5)  # just started: it has answered no HELLO to compare with
    now = 10 * MS
    captured = operator(6, params=params, wall=WALL_NS - HELLO_WINDOW_NS - 10**9)
    captured.poll(0)
    received = to.receive(captured.outbox.pop()[0], EVIL, now)
    assert received.status == "stale_hello"
    assert "121 s before this host's clock" in received.detail
    # No answer (no DH), no pending session, and an old run's mismatch fails nothing.
    assert not to.outbox and not to._pending and to.refusal is None
    assert not any(isinstance(n, Refused) for n in to.news)


def test_a_hello_inside_the_window_is_answered_and_a_current_mismatch_refused() -> None:
    to = _responder_at_wall(7)
    behind = operator(8, wall=WALL_NS - HELLO_WINDOW_NS + 10**9)  # a clock 119 s behind
    behind.poll(0)
    assert to.receive(behind.outbox.pop()[0], OP, MS).status == "handshake"
    other = _responder_at_wall(9)
    mismatched = operator(10, params=LinkParams(3, 2, 20, 1, 40.0, 1000.0), wall=WALL_NS)
    mismatched.poll(0)
    assert other.receive(mismatched.outbox.pop()[0], OP, MS).status == "mismatch"
    assert other.refusal is not None and "k = 20" in other.refusal


def test_a_fresh_hello_from_its_own_source_is_never_rate_limited() -> None:
    _, to = connect()
    for seed in range(SOURCE_HELLO_BURST + 1):
        to.receive(old_hello(300 + seed), EVIL, 10_000 * MS + seed * MS)
    restarted = operator(400, wall=WALL_NS + 10_000 * MS)  # newer than anything answered
    restarted.poll(10_000 * MS)
    assert to.receive(restarted.outbox.pop()[0], OP, 10_020 * MS).status == "handshake"


def test_the_responder_switches_only_when_the_new_initiator_sends_data() -> None:
    op, to = connect()
    first = to.session_id
    restarted = operator(9, wall=WALL_NS + 100 * MS)
    restarted.poll(100 * MS)
    exchange(restarted, to, 100 * MS)
    assert restarted.established and to.session_id == first, "pending until confirmed"
    assert to.receive(send(op, 101 * MS), OP, 101 * MS).status == "ok", "old session still works"
    assert to.receive(send(restarted, 102 * MS), OP, 102 * MS).status == "ok"
    assert to.session_id == restarted.session_id != first
    assert to.receive(send(op, 103 * MS), OP, 103 * MS).status == "wrong_session"
    established = [n for n in to.news if isinstance(n, Established)]
    assert established[-1].replaced == first
    assert isinstance(list(to.news)[-1], Receiving), "the responder receives under it at once"


def test_a_restarted_responder_is_back_after_the_initiators_silence() -> None:
    op, _ = connect()
    to = teleoperator(20)  # restarted: knows nothing
    assert to.receive(send(op, 2 * MS), OP, 2 * MS).status == "unknown_session"
    op.poll(100 * MS)
    assert not op.outbox, "still within the silence limit"
    op.poll(252 * MS)
    assert op.outbox, "silent too long: a new HELLO"
    exchange(op, to, 252 * MS)
    assert to.receive(send(op, 253 * MS), OP, 253 * MS).status == "ok" and to.established


def test_hellos_repeat_until_answered_and_late_answers_still_count() -> None:
    op, to = operator(1), teleoperator(2)
    hellos = []
    for n in range(4):
        op.poll(n * HELLO_RETRY_NS)
        hellos += [d for d, _ in op.outbox]
        op.outbox.clear()
    assert len(hellos) == 4 and op.hellos_sent == 4
    to.receive(hellos[0], OP, 0)  # the first hello's answer arrives a second late
    assert op.receive(to.outbox.pop()[0], TO, 4 * HELLO_RETRY_NS).status == "handshake"
    assert op.established


@pytest.mark.parametrize(
    ("theirs", "message"),
    [
        (LinkParams(3, 2, 20, 1, 40.0, 1000.0), "peer has k = 20; this side k = 10"),
        (LinkParams(3, 1, 10, 1, 40.0, 1000.0), "peer has codec = ids; this side codec = eds"),
        (LinkParams(3, 2, 10, 2, 40.0, 1000.0), "peer has dof = 2; this side dof = 1"),
        (LinkParams(3, 2, 10, 1, 20.0, 1000.0), "peer has b = 20; this side b = 40"),
        (LinkParams(3, 2, 10, 1, 40.0, 500.0), "peer has fs_hz = 500; this side fs_hz = 1000"),
        (LinkParams(4, 2, 10, 1, 40.0, 1000.0), "peer has wire version = 4; this side wire"),
    ],
)
def test_a_mismatch_is_refused_by_name_on_both_sides(theirs: LinkParams, message: str) -> None:
    op, to = operator(1, params=theirs), teleoperator(2)
    op.poll(0)
    exchange(op, to, 0)
    assert to.refusal is not None and message in to.refusal
    assert op.state is State.REFUSED and op.refusal is not None
    assert message.replace("peer has", "").split(";")[0].strip() in op.refusal
    assert not to._pending and not op.established
    assert any(isinstance(n, Refused) for n in to.news)
    op.poll(10**10)
    assert not op.outbox, "refused is final: no more hellos"


def test_two_operators_say_so() -> None:
    a, b = operator(1), operator(2)
    a.poll(0)
    assert b.receive(a.outbox.pop()[0], OP, 0).status == "wrong_role"


def test_a_responder_with_a_peer_answers_only_that_host() -> None:
    op, to = operator(1), teleoperator(2, peer=OP)
    op.poll(0)
    hello = op.outbox.pop()[0]
    assert to.receive(hello, EVIL, 0).status == "unexpected_handshake" and not to.outbox
    assert to.receive(hello, OP, 0).status == "handshake" and to.outbox


def test_the_peer_is_the_confirming_source_then_the_newest_datas_never_a_replayer() -> None:
    op, to = operator(1), teleoperator(2)
    op.poll(0)
    hello = op.outbox[0][0]
    exchange(op, to, 0)
    assert to.receive(hello, EVIL, MS).status == "replayed"
    data = send(op, MS)
    assert to.receive(data, OP, MS).status == "ok" and to.current and to.current.peer == OP
    assert to.receive(data, EVIL, MS).status == "replayed"
    assert to.current.peer == OP
    assert to.roams == 0
    # Roaming: the newest authentic DATA of the session moves the peer to its source (a NAT
    # rebinding, an address change); an older one from elsewhere is played, counted, not followed.
    newer, older = send(op, 2 * MS), send(op, 3 * MS)
    assert to.receive(older, EVIL, 3 * MS).status == "ok"
    assert to.current.peer == EVIL and to.roams == 1
    assert to.receive(newer, OP, 3 * MS).status == "ok"  # seq below the newest: no move back
    assert to.current.peer == EVIL and to.from_other_address == 1
    assert to.receive(send(op, 4 * MS), OP, 4 * MS).status == "ok"
    assert to.current.peer == OP and to.roams == 2


# --- fuzzing: garbage, and handshake messages with valid tags around any payload -----------------

PAYLOAD_FIELDS = ("role", "version", "codec", "k", "dof", "b", "fs_hz", "timestamp_ns")
NONSENSE = st.one_of(
    st.integers(-(2**63), 2**64 - 1),  # what msgpack can carry
    st.floats(),
    st.binary(max_size=20),
    st.booleans(),
    st.none(),
)


def _valid_payload(role: str) -> list[object]:
    return list(msgpack.unpackb(HandshakePayload(role, PARAMS, WALL_NS).pack()))


def _mutated(role: str, data: st.DataObject) -> bytes:
    fields = _valid_payload(role)
    position = data.draw(st.integers(0, len(fields) - 1), label="field")
    fields[position] = data.draw(NONSENSE, label="value")
    if data.draw(st.booleans(), label="resize"):
        fields = fields[: data.draw(st.integers(0, 8))] + data.draw(st.lists(NONSENSE, max_size=2))
    packed: bytes = msgpack.packb(fields, use_bin_type=True)
    return packed


@settings(max_examples=300)
@given(data=st.data())
def test_an_authentic_hello_with_any_payload_gets_a_status_never_an_error(
    data: st.DataObject,
) -> None:
    to = teleoperator(1)
    _, noise = Initiator.write_first(PSK, PROLOGUE, bytes(range(32)), _mutated("operator", data))
    hello = handshake_message(MessageType.HELLO, 7, noise, MAC1)
    result = to.receive(hello, OP, MS)
    assert result.status in HANDSHAKE_STATUSES + SESSION_STATUSES
    assert to.state is State.IDLE and not to.established


@settings(max_examples=300)
@given(data=st.data())
def test_an_authentic_response_with_any_payload_gets_a_status_never_an_error(
    data: st.DataObject,
) -> None:
    op = operator(1)
    op.poll(0)
    hello = op.outbox.pop()[0]
    responder, _ = Responder.read_first(PSK, PROLOGUE, noise_part(hello, MAC1))
    noise, _ = responder.write_second(bytes(range(32)), _mutated("teleoperator", data))
    hello_id = int.from_bytes(hello[2:6], "big")
    response = handshake_message(MessageType.RESPONSE, hello_id, noise, MAC1)
    result = op.receive(response, TO, MS)
    assert result.status in HANDSHAKE_STATUSES + SESSION_STATUSES
    if result.status != "handshake":  # a payload that still says the same: established
        assert not op.established


@pytest.mark.parametrize("position", range(len(PAYLOAD_FIELDS)))
def test_each_payload_field_check_is_reached_and_named(position: int) -> None:
    fields = _valid_payload("operator")
    fields[position] = None
    _, noise = Initiator.write_first(
        PSK, PROLOGUE, bytes(range(32)), msgpack.packb(fields, use_bin_type=True)
    )
    hello = handshake_message(MessageType.HELLO, 7, noise, MAC1)
    result = teleoperator(1).receive(hello, OP, MS)
    assert result.status == "malformed" and PAYLOAD_FIELDS[position] in result.detail


@settings(max_examples=500)
@given(garbage=st.binary(max_size=200), role=st.sampled_from(["operator", "teleoperator"]))
def test_any_bytes_give_a_session_a_status_and_change_nothing(garbage: bytes, role: str) -> None:
    op, to = connect()
    session = op if role == "operator" else to
    before = snapshot(session)
    result = session.receive(garbage, EVIL, 2 * MS)
    assert result.status in HANDSHAKE_STATUSES + SESSION_STATUSES
    assert snapshot(session)[:2] == before[:2]


def test_no_repr_shows_key_material() -> None:
    op, to = connect()
    assert op.current is not None
    keys_hex = {PSK.hex(), repr(PSK)}
    _, first = Initiator.write_first(PSK, PROLOGUE, bytes(range(32)), b"")
    responder, _ = Responder.read_first(PSK, PROLOGUE, first)
    _, session_keys = responder.write_second(bytes(range(1, 33)), b"")
    keys_hex |= {
        session_keys.initiator_to_responder.hex(),
        repr(session_keys.initiator_to_responder),
    }
    for thing in (op, to, op.current, session_keys, responder):
        text = repr(thing)
        assert not any(secret in text for secret in keys_hex), text


def test_an_old_runs_mismatched_hello_never_fails_this_run() -> None:
    _, to = connect()
    old = operator(5, params=LinkParams(3, 2, 20, 1, 40.0, 1000.0), wall=WALL_NS - 10**9)
    old.poll(0)
    dead = 10_000 * MS  # the link is dead, so the old HELLO is answered from the budget
    assert to.receive(old.outbox.pop()[0], EVIL, dead).status == "mismatch"
    assert to.refusal is None and not any(isinstance(n, Refused) for n in to.news)


def test_a_new_handshake_loses_no_datagram_in_flight() -> None:
    op, to = connect()
    assert op.receive(send(to, 2 * MS), TO, 2 * MS).status == "ok"
    first = op.session_id
    silent = 300 * MS  # nothing from the teleoperator for longer than the silence limit
    op.poll(silent)
    hello = op.outbox.pop()[0]
    in_flight = send(to, silent)  # the teleoperator still sends under the first session
    to.receive(hello, OP, silent)
    op.receive(to.outbox.pop()[0], TO, silent + MS)
    assert op.session_id != first and op.previous is not None
    assert op.receive(in_flight, TO, silent + 2 * MS).status == "ok", "still received under it"
    assert to.receive(send(op, silent + 3 * MS), OP, silent + 3 * MS).status == "ok"
    assert to.session_id == op.session_id
    assert op.receive(send(to, silent + 4 * MS), TO, silent + 4 * MS).status == "ok"
    assert op.previous is None and isinstance(list(op.news)[-1], Receiving)
    assert op.receive(in_flight, TO, silent + 5 * MS).status in ("wrong_session", "replayed")


def test_an_answer_after_the_session_came_back_is_superseded() -> None:
    op, to = connect()
    first = op.session_id
    op.poll(300 * MS)
    hello = op.outbox.pop()[0]
    assert op.receive(send(to, 301 * MS), TO, 301 * MS).status == "ok"  # it was only a stall
    to.receive(hello, OP, 301 * MS)
    assert op.receive(to.outbox.pop()[0], TO, 302 * MS).status == "superseded"
    assert op.session_id == first and op.previous is None


def test_late_answers_to_retried_hellos_are_superseded_not_rejected() -> None:
    op, to = operator(1), teleoperator(2)
    hellos = []
    for n in range(3):
        op.poll(n * HELLO_RETRY_NS)
        hellos.append(op.outbox.pop()[0])
    answers = []
    for n, hello in enumerate(hellos):  # a slow path: all three arrive late, a tick apart
        to.receive(hello, OP, 3 * HELLO_RETRY_NS + n * MS)
        answers.append(to.outbox.pop()[0])
    statuses = [op.receive(a, TO, 3 * HELLO_RETRY_NS).status for a in answers]
    assert statuses == ["handshake", "superseded", "superseded"]


def test_an_old_stamped_mismatch_refuses_only_when_repeated_as_a_live_retry() -> None:
    """A mismatched HELLO 60 s behind (inside the window, past HELLO_CURRENT_NS) refuses only if
    its source's next one follows as a live operator's retry: stamped 250 ms later, arriving
    250 ms later. A replay of captures arrives far faster than it was stamped."""
    wrong = LinkParams(3, 2, 20, 1, 40.0, 1000.0)

    def mismatched(seed: int, stamped_ms: int) -> bytes:
        op = operator(seed, params=wrong, wall=WALL_NS - 60_000 * MS + stamped_ms * MS)
        op.poll(0)
        return op.outbox.pop()[0]

    replayed = _responder_at_wall(40)
    assert replayed.receive(mismatched(41, 0), EVIL, 10 * MS).status == "mismatch"
    assert replayed.receive(mismatched(42, 250), EVIL, 11 * MS).status == "mismatch"
    assert replayed.refusal is None, "captures replayed in a burst refuse nothing"
    live = _responder_at_wall(43)
    assert live.receive(mismatched(44, 0), OP, 10 * MS).status == "mismatch"
    assert live.refusal is None, "one old-stamped HELLO alone is not current"
    assert live.receive(mismatched(45, 250), OP, 260 * MS).status == "mismatch"
    assert live.refusal is not None and "k = 20" in live.refusal


def test_a_refusal_followed_by_a_served_peer_no_longer_fails_the_run() -> None:
    to = _responder_at_wall(11)
    wrong = operator(12, params=LinkParams(3, 2, 20, 1, 40.0, 1000.0), wall=WALL_NS)
    wrong.poll(0)
    exchange(wrong, to, 0)
    assert to.refusal is not None and not to.served_since_refusal
    right = operator(13, wall=WALL_NS + MS)
    right.poll(MS)
    exchange(right, to, MS)
    assert to.receive(send(right, 2 * MS), OP, 2 * MS).status == "ok"  # the session begins
    assert to.served_since_refusal and to.refusal is not None  # still reported
    again = operator(14, params=LinkParams(3, 2, 20, 1, 40.0, 1000.0), wall=WALL_NS + 3 * MS)
    again.poll(3 * MS)
    exchange(again, to, 3 * MS)  # a newer refusal counts again
    assert not to.served_since_refusal


# --- cookies (PROTOCOL.md §Responding to HELLOs: under load) --------------------------------


def _loaded_teleoperator(seed: int, now: int) -> Session:
    """A teleoperator put under load by a flood of captures from more sources than a tick's
    handshakes (each source's bucket full: a flood that spoofs many addresses)."""
    to = teleoperator(seed)
    for i in range(HANDSHAKES_PER_TICK + 1):
        to.receive(old_hello(7000 + seed * 10 + i), (f"10.44.0.{i}", 44), now)
    to.outbox.clear()
    return to


def test_under_load_a_hello_gets_a_cookie_and_the_proven_retry_a_session() -> None:
    now = 100 * MS
    to = _loaded_teleoperator(40, now)
    op = operator(41, wall=WALL_NS)
    op.poll(now + MS)
    ((hello, _),) = op.outbox
    op.outbox.clear()
    got = to.receive(hello, OP, now + MS)
    assert got.status == "cookie" and OP not in to._pending_of  # no Noise work: no DH
    ((cookie, _),) = to.outbox
    to.outbox.clear()
    assert len(cookie) == COOKIE_MESSAGE_BYTES < len(hello), "a reply amplifies nothing"
    # The operator keeps the cookie and at once sends a HELLO that carries mac2.
    assert op.receive(cookie, TO, now + 2 * MS).status == "cookie"
    assert op.cookies_received == 1 and kinds(op.outbox) == [MessageType.COOKIE_HELLO]
    ((proven, _),) = op.outbox
    op.outbox.clear()
    assert to.receive(proven, OP, now + 3 * MS).status == "handshake"
    exchange(op, to, now + 4 * MS)
    assert op.established
    assert to.receive(send(op, now + 5 * MS), OP, now + 5 * MS).status == "ok"
    assert to.established and to.session_id == op.session_id
    # A cookie reply is used once: a replay of it is not answered with another HELLO.
    assert op.receive(cookie, TO, now + 6 * MS).status == "unexpected_handshake"
    assert not op.outbox


def test_a_cookie_proves_only_its_own_address_and_only_under_its_secret() -> None:
    now = 100 * MS
    to = _loaded_teleoperator(42, now)
    op = operator(43, wall=WALL_NS)
    op.poll(now)
    to.receive(op.outbox.pop()[0], OP, now)
    op.receive(to.outbox.pop()[0], TO, now)
    proven = op.outbox.pop()[0]
    # The same COOKIE_HELLO from another address (a spoofer that captured it) proves nothing:
    # a cookie for the spoofed address instead, and no Noise work.
    assert to.receive(proven, EVIL, now + MS).status == "cookie"
    assert EVIL not in to._pending_of and kinds(to.outbox) == [MessageType.COOKIE]
    # From its own address, once the responder's secret has changed, it proves nothing either.
    later = now + COOKIE_SECRET_NS
    for i in range(HANDSHAKES_PER_TICK + 1):  # under load again
        to.receive(old_hello(7900 + i), (f"10.45.0.{i}", 45), later)
    assert to.receive(proven, OP, later).status == "cookie" and OP not in to._pending_of


def test_a_forged_or_unasked_cookie_changes_nothing() -> None:
    op = operator(44)
    op.poll(0)
    hello = op.outbox.pop()[0]
    to = teleoperator(45)
    forger = Session("teleoperator", PARAMS, bytes(32), entropy(46), wall_offset_ns=WALL_NS)
    forged = forger._jar.reply(hello, int.from_bytes(hello[2:6], "big"), OP, 0)
    assert op.receive(forged, TO, MS).status == "bad_auth"
    assert op._cookie is None and not op.outbox
    real = to._jar.reply(hello, 0x0BADF00D, OP, 0)  # a hello id this operator never sent
    assert op.receive(real, TO, MS).status == "unexpected_handshake"
    assert to.receive(real, OP, MS).status == "unexpected_handshake", "a responder asks none"


def test_a_proven_source_takes_the_place_of_one_that_proved_nothing() -> None:
    to = unthrottled(teleoperator(47))
    now = 10 * MS
    for i in range(PENDING_SOURCES):  # a table of young sessions that proved nothing
        to.receive(old_hello(8000 + i), (f"10.8.{i}.1", 8), now + i * MS)
    to.outbox.clear()
    first = next(iter(to._pending_of))
    later = now + PENDING_SOURCES * MS
    op = operator(48, wall=WALL_NS + later)
    op.poll(later)
    assert to.receive(op.outbox.pop()[0], OP, later).status == "cookie"  # the table is full
    op.receive(to.outbox.pop()[0], TO, later + MS)
    assert to.receive(op.outbox.pop()[0], OP, later + 2 * MS).status == "handshake"
    assert first not in to._pending_of and OP in to._pending_of
    assert len(to._pending_of) == PENDING_SOURCES and to.pending_evicted == 1
    # A proven source never makes room for one that proved nothing: the table stays full.
    assert to.receive(old_hello(8999), ("10.7.7.7", 7), later + 3 * MS).status == "cookie"
    assert OP in to._pending_of


def test_noise_work_beyond_its_rate_puts_the_responder_under_load() -> None:
    """One Noise read and DH may take a tick's whole time budget, so a flood from many
    addresses shows as a rate of Noise work, never as more HELLOs in a tick than its
    handshakes; one address's flood is held to its bucket's 8 a second and causes no load."""
    to = teleoperator(49)
    for i in range(SOURCE_HELLO_BURST + 20):  # one address, one HELLO a tick
        to.receive(old_hello(9000 + i), EVIL, MS + i * MS)
    assert not to._loaded(30 * MS), "one address's bucket: no load"
    to.outbox.clear()
    for i in range(NOISE_WORK_RATE_PER_S):  # many addresses, one a tick: a rate
        to.receive(old_hello(9200 + i), (f"10.46.0.{i}", 46), 40 * MS + i * MS)
    assert to._loaded(40 * MS + NOISE_WORK_RATE_PER_S * MS)
    op = operator(50, wall=WALL_NS)
    op.poll(60 * MS)
    assert to.receive(op.outbox.pop()[0], OP, 60 * MS).status == "cookie"


def test_what_may_cost_noise_work_is_what_gets_it() -> None:
    """The shell keeps such messages for a tick's start; a HELLO bound for a cookie is cheap."""
    to, op = teleoperator(51), operator(52)
    hello, cookied = MessageType.HELLO, MessageType.COOKIE_HELLO
    assert to.may_cost_noise_work(hello, OP, MS) and to.may_cost_noise_work(cookied, OP, MS)
    assert not to.may_cost_noise_work(MessageType.RESPONSE, OP, MS)
    assert not to.may_cost_noise_work(MessageType.DATA, OP, MS)
    assert op.may_cost_noise_work(MessageType.RESPONSE, TO, MS)
    assert not op.may_cost_noise_work(hello, TO, MS)
    for i in range(HANDSHAKES_PER_TICK + 1):  # under load: a plain HELLO gets a cookie
        to.receive(old_hello(9100 + i), (f"10.47.0.{i}", 47), MS)
    assert not to.may_cost_noise_work(hello, OP, 2 * MS)
    assert to.may_cost_noise_work(cookied, OP, 2 * MS)
    assert to.receive(old_hello(9150), OP, 2 * MS).status == "cookie"
