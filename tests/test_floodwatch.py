"""The shell's kernel block list, decided in the pure core (hapnet.admission.FloodWatch), and
the socket filter that carries it out (hapnet.aio.sockfilter) on real loopback sockets."""

from __future__ import annotations

import socket
import time
from collections import Counter

from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.admission import (
    BLOCK_AFTER_REFUSALS,
    BLOCK_NS,
    BLOCKED_SOURCES,
    NS_PER_S,
    FloodWatch,
)
from hapnet.aio import sockfilter

A, B = ("10.0.0.1", 1000), ("10.0.0.2", 2000)


def test_a_source_refused_500_times_in_a_second_is_blocked_for_2_s() -> None:
    watch = FloodWatch()
    for n in range(BLOCK_AFTER_REFUSALS - 1):
        watch.refused(A, NS_PER_S + n)
    assert watch.blocked(NS_PER_S + 10**6) == () and watch.version == 0
    watch.refused(A, NS_PER_S + 10**6)
    assert watch.blocked(NS_PER_S + 10**6) == (A,) and watch.version == 1 and watch.blocks == 1
    assert watch.blocked(NS_PER_S + 10**6 + BLOCK_NS - 1) == (A,)
    assert watch.blocked(NS_PER_S + 10**6 + BLOCK_NS) == () and watch.version == 2


def test_refusals_count_per_second_and_spread_ones_block_nothing() -> None:
    watch = FloodWatch()
    for second in (1, 2, 3):
        for n in range(BLOCK_AFTER_REFUSALS - 1):  # just under, every second
            watch.refused(A, second * NS_PER_S + n)
    assert watch.blocked(4 * NS_PER_S) == () and watch.blocks == 0


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 20), st.integers(1, 1200), st.integers(0, 3)),
        min_size=1,
        max_size=30,
    )
)
def test_only_sources_past_the_threshold_are_blocked_and_never_more_than_8(
    bursts: list[tuple[int, int, int]],
) -> None:
    """Bursts of refusals (source, how many, which second): a source is blocked only after
    BLOCK_AFTER_REFUSALS of its own within one second, at most BLOCKED_SOURCES at once."""
    watch = FloodWatch()
    per_second: Counter[tuple[int, int]] = Counter()
    now = 0
    for source, count, skip in sorted(bursts, key=lambda b: b[2]):
        now = max(now, skip * NS_PER_S)
        addr = (f"10.1.0.{source}", 1)
        for _ in range(count):
            watch.refused(addr, now)
            per_second[(source, now // NS_PER_S)] += 1
            now += 1000
        blocked = watch.blocked(now)
        assert len(blocked) <= BLOCKED_SOURCES
        for host, _ in blocked:
            n = int(host.rsplit(".", 1)[1])
            assert any(c >= BLOCK_AFTER_REFUSALS for (s, _), c in per_second.items() if s == n)


def _udp(host: str = "127.0.0.1") -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((host, 0))
    return sock


def _read(sock: socket.socket) -> tuple[list[bytes], int]:
    """What waits on ``sock``, and its SO_RXQ_OVFL drop count."""
    got: list[bytes] = []
    drops = 0
    sock.setblocking(False)
    while True:
        try:
            data, ancillary, _, _ = sock.recvmsg(256, 64)
        except BlockingIOError:
            return got, drops
        got.append(data)
        for _, _, value in ancillary:
            drops = int.from_bytes(value[:4], "little")


def test_the_socket_filter_drops_the_blocked_sources_and_counts_them() -> None:
    rx, a, b = _udp(), _udp(), _udp()
    try:
        rx.setsockopt(socket.SOL_SOCKET, 40, 1)  # SO_RXQ_OVFL
        a_addr = a.getsockname()
        assert sockfilter.block(rx, [("127.0.0.9", 9), (a_addr[0], a_addr[1])])
        for n in range(5):
            a.sendto(b"a%d" % n, rx.getsockname())
            b.sendto(b"b%d" % n, rx.getsockname())
        got, drops = _read_until(rx, 5)
        assert got == [b"b%d" % n for n in range(5)] and drops == 5, "dropped, and counted"
        assert sockfilter.block(rx, [])  # the filter goes: everything passes again
        a.sendto(b"again", rx.getsockname())
        assert _read_until(rx, 1)[0] == [b"again"]
    finally:
        for sock in (rx, a, b):
            sock.close()


def _read_until(sock: socket.socket, count: int) -> tuple[list[bytes], int]:
    """Read until ``count`` datagrams came (loopback delivers at once; bounded wait)."""
    got: list[bytes] = []
    drops = 0
    deadline = time.monotonic() + 5
    while len(got) < count and time.monotonic() < deadline:
        more, drops = _read(sock)
        got += more
        time.sleep(0.001)
    time.sleep(0.01)  # anything more that should not have come
    more, later = _read(sock)
    return got + more, max(drops, later)


def test_an_ipv6_socket_keeps_no_block_list() -> None:
    try:
        six = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)
    except OSError:
        return  # no IPv6 here: nothing to hold
    with six:
        assert not sockfilter.block(six, [("::1", 5)])
