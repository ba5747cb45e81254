"""The roaming rule and the link state (pure): property tests with explicit times, no sockets.

Roaming (PROTOCOL.md §Peer address): only authentic DATA that is the newest of its session moves
the peer; a replayed, older or forged datagram from any address never does. Link state
(PROTOCOL.md §Link state): derived from the peer's newest flags, never latched by the two sides'
own safe states.
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.linkstate import Link, LinkMonitor
from hapnet.session import HELLO_RETRY_NS, MS
from hapnet.wire import LinkFlags
from tests.test_session import (
    EVIL,
    FRAME,
    OP,
    TO,
    connect,
    exchange,
    operator,
    send,
    teleoperator,
)

ADDRESSES = [OP, EVIL, ("10.0.0.9", 9), ("10.0.0.1", 4242)]
LIMIT_NS = 250 * MS


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(
        st.tuples(st.integers(0, 11), st.sampled_from(ADDRESSES), st.booleans()),
        min_size=1,
        max_size=25,
    )
)
def test_only_the_newest_authentic_datagram_moves_the_peer(
    steps: list[tuple[int, tuple[str, int], bool]],
) -> None:
    # Twelve authentic datagrams of one session, delivered in any order, any number of times,
    # from any address, with forgeries (a flipped byte) mixed in: after every step the peer is
    # the source of the newest datagram accepted so far, or the confirming source if none newer.
    op, to = connect(seed=3)
    datagrams = [send(op, (2 + n) * MS) for n in range(12)]
    peer, newest = OP, 0  # connect() confirmed with seq 0 from OP
    for index, addr, forged in steps:
        data = datagrams[index]
        if forged:
            data = data[:-1] + bytes([data[-1] ^ 1])
        status = to.receive(data, addr, 20 * MS).status
        fresh = status == "ok" and index + 1 > newest
        if fresh:
            peer, newest = addr, index + 1
        assert to.current is not None and to.current.peer == peer, (index, addr, status)
        if forged:  # refused by the replay window (cheapest first) or the AEAD, never played
            assert status in ("replayed", "bad_auth")


def test_a_replay_from_elsewhere_never_moves_the_peer_and_a_new_datagram_moves_it_back() -> None:
    op, to = connect()
    data = send(op, 2 * MS)
    assert to.receive(data, EVIL, 2 * MS).status == "ok"  # raced ahead of the original
    assert to.current is not None and to.current.peer == EVIL
    assert to.receive(data, OP, 2 * MS).status == "replayed"  # the original, second
    assert to.current.peer == EVIL
    assert to.receive(send(op, 3 * MS), OP, 3 * MS).status == "ok"
    assert to.current.peer == OP and to.roams == 2


def test_the_operator_roams_too_and_says_so() -> None:
    op, to = connect()
    while to.outbox:
        to.outbox.pop()
    reply = to.seal(2, 10, FRAME, 2 * MS, 0, 0)
    assert reply is not None
    assert op.receive(reply[1], ("10.0.0.2", 9999), 2 * MS).status == "ok"
    assert op.current is not None and op.current.peer == ("10.0.0.2", 9999)
    assert any(type(news).__name__ == "Roamed" for news in op.news)


def test_a_responder_with_allowed_hosts_roams_only_to_them() -> None:
    op, to = operator(1), teleoperator(2, peer=OP)
    op.poll(0)
    exchange(op, to, 0)
    assert to.receive(send(op, MS), OP, MS).status == "ok"
    assert to.receive(send(op, 2 * MS), ("10.0.0.1", 5555), 2 * MS).status == "ok"
    assert to.current is not None and to.current.peer == ("10.0.0.1", 5555), "a NAT rebinding"
    assert to.receive(send(op, 3 * MS), EVIL, 3 * MS).status == "ok"
    assert to.current.peer == ("10.0.0.1", 5555) and to.from_other_address == 1


def test_hellos_go_to_the_configured_and_the_last_authentic_address() -> None:
    op, to = connect()
    reply = to.seal(2, 10, FRAME, 2 * MS, 0, 0)
    assert reply is not None
    op.receive(reply[1], ("10.0.0.2", 9999), 2 * MS)  # the teleoperator moved
    op.outbox.clear()
    op.poll(2 * MS + HELLO_RETRY_NS + 1)  # silent past the watchdog: HELLOs again
    assert [addr for _, addr in op.outbox] == [TO, ("10.0.0.2", 9999)]


# --- the link state ------------------------------------------------------------------------------

FLAGS = st.sampled_from([0, int(LinkFlags.DEAF), int(LinkFlags.SAFE), int(LinkFlags.CLOSING)])


@settings(max_examples=300, deadline=None)
@given(
    events=st.lists(
        st.tuples(st.integers(0, 400 * MS), st.booleans(), FLAGS, st.booleans()), max_size=40
    )
)
def test_the_state_follows_the_table_at_every_tick(
    events: list[tuple[int, bool, int, bool]],
) -> None:
    # Any sequence of arrivals (newest or not) and silences: the state is always the table's
    # function of "heard within the watchdog" and the newest flags; hold_safe only when heard.
    link = LinkMonitor(LIMIT_NS)
    now = 0
    last_heard: int | None = None
    flags = int(LinkFlags.DEAF)
    for gap, arrives, new_flags, newest in events:
        now += gap
        if arrives:
            link.heard(now, new_flags if newest else None)
            last_heard = now
            if newest:
                flags = new_flags
        link.check(now)
        hears = last_heard is not None and now - last_heard <= LIMIT_NS
        closed = bool(flags & LinkFlags.CLOSING)
        peer_hears = not flags & LinkFlags.DEAF
        expected = (
            Link.DOWN
            if closed
            else (Link.BOTH_WAYS if peer_hears else Link.ONE_WAY_IN)
            if hears
            else (Link.ONE_WAY_OUT if peer_hears else Link.DOWN)
        )
        assert link.state is expected
        assert link.hold_safe == (
            expected is Link.ONE_WAY_IN or closed or (hears and bool(flags & LinkFlags.SAFE))
        )


def test_own_flags_never_echo_the_peer_so_two_sides_cannot_hold_each_other_safe() -> None:
    # Side A is safe by its own watchdog; B hears A's DATA (sent in the safe state too), so B
    # says it hears A; A, hearing B again, is both ways as soon as B's next datagram arrives.
    a, b = LinkMonitor(LIMIT_NS), LinkMonitor(LIMIT_NS)
    a.new_session(0)
    b.new_session(0)
    a_flags = a.own_flags(0, device_safe=True)
    assert a_flags == int(LinkFlags.SAFE), "deaf only after the watchdog time from the start"
    b.heard(MS, a_flags)
    b.check(MS)
    assert b.state is Link.BOTH_WAYS and b.peer_safe and b.hold_safe
    b_flags = b.own_flags(MS, device_safe=False)  # B's own state: it hears A, is not faulted
    assert b_flags == 0, "B's hold (A is safe) is not sent as B's own SAFE"
    a.heard(2 * MS, b_flags)
    a.check(2 * MS)
    assert a.state is Link.BOTH_WAYS and not a.hold_safe


def test_a_session_that_never_carries_data_back_is_deaf_after_the_watchdog() -> None:
    link = LinkMonitor(LIMIT_NS)
    link.new_session(0)
    link.check(0)  # the first tick: not both ways since
    assert not link.own_flags(LIMIT_NS, False) & LinkFlags.DEAF
    assert link.own_flags(LIMIT_NS + 1, False) & LinkFlags.DEAF
    link.check(LIMIT_NS + 1)
    assert link.state is Link.DOWN and not link.both_ways_seen
    assert link.not_both_ways_ns(LIMIT_NS + 1) == LIMIT_NS + 1
