"""The tick thread's shell on real loopback sockets: bounded receive work, kernel drops counted,
the real-time request granted or refused clearly, and a stall handled by the overload policy."""

from __future__ import annotations

import asyncio
import os
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from hapnet.admission import BLOCK_AFTER_REFUSALS
from hapnet.aio import realtime
from hapnet.aio.service import DEFER_MAX_NS, HANDSHAKE_WORK_NS, Service, attach_log
from hapnet.aio.tickloop import RECEIVE_BUDGET, TickLoop, _ReceiveBudget, run_prepared
from hapnet.results import to_json
from hapnet.session import HANDSHAKES_PER_TICK, SOURCE_COOKIE_BURST, SOURCE_HELLO_BURST
from hapnet.sim.faithful import make_pair, run_pair


def _service(ticks: int | None = None) -> Service:
    pair = make_pair("eds", 10)
    service = Service(pair.op, pair.hsi, ("127.0.0.1", 0), ticks_limit=ticks)
    service.open()
    return service


def _flood(port: int, count: int, size: int = 60) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        for _ in range(count):
            sender.sendto(os.urandom(size), ("127.0.0.1", port))


def test_drain_stops_at_its_budget_of_rejections_and_leaves_the_rest() -> None:
    service = _service()
    try:
        _flood(service.listen[1], 300)
        assert service.drain(256, 10**12)[0] == 256
        assert service.drain(256, 10**12)[0] == 44
        assert service.drain(256, 10**12) == (0, 0)
        statuses = service.endpoint.statuses
        assert statuses["malformed"] + statuses["bad_version"] == 300
        assert service.kernel_drops == 0 and service.rcvbuf_bytes >= 1 << 20
    finally:
        service.close()


def test_the_peers_datagrams_never_count_against_the_budget() -> None:
    pair = make_pair("raw", 1)
    run_pair(pair, 300)  # a session, and the teleoperator's replies to come
    service = Service(pair.op, pair.hsi, ("127.0.0.1", 0))
    service.open()
    try:
        replies = []
        for n in range(300, 340):
            pair.to.tick(n * 1_000_000, pair.robot)
            replies += [data for data, _ in pair.to.datagrams_to_send()]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
            for data in replies:
                peer.sendto(data, service.listen)
        _flood(service.listen[1], 5)
        received = pair.op.rx.datagrams
        # A budget of one rejection: every authentic datagram is still handled.
        assert service.drain(1, 10**12)[0] == 1
        assert pair.op.rx.datagrams - received == len(replies) == 40
    finally:
        service.close()


def test_the_kernels_drops_on_a_full_buffer_are_read_and_counted() -> None:
    service = _service()
    try:
        assert service.sock is not None
        service.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a tiny buffer
        _flood(service.listen[1], 500, size=500)
        received = 0
        while (n := service.drain(64, 10**12)[0]) > 0:
            received += n
        assert 0 < received < 500
        # A datagram carries the socket's drop count when it was queued: the drops show at the
        # next datagram that gets through, and then every one lost is counted.
        _flood(service.listen[1], 1)
        assert service.drain(64, 10**12)[0] == 1
        assert service.kernel_drops > 0
        assert service.kernel_drops + received + 1 == 501
        socket_summary: Any = to_json(service.summary())["socket"]
        assert socket_summary["kernel_drops"] == service.kernel_drops
    finally:
        service.close()


def test_the_receive_budget_stops_at_its_count_per_socket() -> None:
    a, b = _service(), _service()
    try:
        _flood(a.listen[1], RECEIVE_BUDGET + 10)
        _flood(b.listen[1], 5)
        assert a.sock is not None and b.sock is not None
        budget = _ReceiveBudget([a, b], budget_ns=10**12)
        budget.drain([a.sock, b.sock])
        assert budget.counts == {a.sock: RECEIVE_BUDGET, b.sock: 5}
        assert budget.open_sockets == [b.sock]  # a is done for this tick
        budget.account()
        assert (a.deferred_ticks, b.deferred_ticks) == (1, 0)
        budget.reset()  # the next tick: both open again, nothing counted
        assert budget.open_sockets == [a.sock, b.sock] and budget.counts[a.sock] == 0
        assert a.drain(100, 10**12)[0] == 10  # the rest waited in the socket, none was lost
    finally:
        a.close()
        b.close()


def test_a_listening_drain_stops_by_the_wake_before_the_deadline() -> None:
    """A flood read just before a deadline would make the tick late: the listening socket's
    drain stops by the wake (what is left waits, or the kernel drops it)."""
    a = _service()
    try:
        _flood(a.listen[1], 20)
        assert a.sock is not None
        budget = _ReceiveBudget([a], budget_ns=10**12)
        budget.drain([a.sock], until_ns=time.monotonic_ns())  # the wake is now: read nothing
        assert budget.counts[a.sock] == 0 and not budget.spent()
        budget.drain([a.sock], until_ns=time.monotonic_ns() + 10**9)
        assert budget.counts[a.sock] == 20, "with time before the wake, all of it"
    finally:
        a.close()


def test_a_handshake_read_close_to_the_wake_waits_for_the_next_tick_start(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Its Noise work (a read, a DH: ~400 µs here) would make the tick late: it is kept and
    handled once the tick is done, or after DEFER_MAX_NS whatever the time left."""
    from tests.test_session import old_hello

    pair = make_pair("eds", 10)
    to = Service(pair.to, pair.robot, ("127.0.0.1", 0))
    to.open()
    try:
        assert to.sock is not None
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
            sender.sendto(old_hello(7100), to.listen)
            sender.sendto(old_hello(7101), to.listen)
        _settle()
        to.endpoint.start_clock(time.monotonic_ns())
        soon = time.monotonic_ns() + HANDSHAKE_WORK_NS // 2
        assert to.drain_socket(to.sock, 256, 10**12, until_ns=soon)[0] == 2
        assert to.has_deferred and to.endpoint.statuses["handshake"] == 0
        assert to.run_deferred(time.monotonic_ns() + HANDSHAKE_WORK_NS // 2) == (0, 0)
        counted, _ = to.run_deferred(time.monotonic_ns() + 10**9)  # after a tick: time enough
        assert counted == 2 and to.endpoint.statuses["handshake"] == 2 and not to.has_deferred
        # Kept past DEFER_MAX_NS, it is answered even with no time to spare.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
            sender.sendto(old_hello(7102), to.listen)
        _settle()
        to.drain_socket(to.sock, 256, 10**12, until_ns=time.monotonic_ns())
        assert to.has_deferred
        real = time.monotonic_ns
        monkeypatch.setattr(time, "monotonic_ns", lambda: real() + DEFER_MAX_NS)
        assert to.run_deferred(real())[0] == 1 and to.endpoint.statuses["handshake"] == 3
    finally:
        to.close()


class _MovingService:
    """A service whose kept handshake moves its session socket (closing the old one), as a new
    session's RESPONSE does: all ``_ReceiveBudget`` asks of a service."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.peer_sock: socket.socket | None = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sockets_epoch = 0
        self.has_deferred = True

    def sockets(self) -> list[socket.socket]:
        return [s for s in (self.peer_sock, self.sock) if s is not None]

    def run_deferred(self, until_ns: int) -> tuple[int, int]:
        assert self.peer_sock is not None
        self.peer_sock.close()
        self.peer_sock, self.has_deferred = None, False
        self.sockets_epoch += 1
        return 1, 1000


def test_handshakes_kept_for_the_tick_start_may_move_a_socket_and_the_wait_never_sees_it() -> None:
    """The netns roaming test once died of "file descriptor cannot be a negative integer": the
    moved session socket's closed predecessor stayed in the wait's select."""
    service = _MovingService()
    try:
        budget = _ReceiveBudget([service], budget_ns=10**12)  # type: ignore[list-item]
        old = service.peer_sock
        assert old in budget.open_sockets
        budget.run_deferred(time.monotonic_ns() + 10**9)
        assert budget.open_sockets == [service.sock] and all(
            s.fileno() >= 0 for s in budget.open_sockets
        )
        assert budget.counts[service.sock] == 1
    finally:
        service.sock.close()


def test_the_receive_budget_stops_at_its_time(monkeypatch: pytest.MonkeyPatch) -> None:
    a = _service()
    try:
        _flood(a.listen[1], 20)
        assert a.sock is not None
        clock = iter(range(0, 10**9, 400_000))  # every reading 0.4 ms later: 0.8 ms a drain
        monkeypatch.setattr(time, "monotonic_ns", lambda: next(clock))
        budget = _ReceiveBudget([a], budget_ns=300_000)
        budget.drain([a.sock])
        assert budget.spent()
        budget.drain([a.sock])  # nothing more this tick
        # One rejection took the whole budget (0.4 ms); the other 19 waited for the next tick.
        assert budget.counts[a.sock] == 1 and a.drain(100, 10**12)[0] == 19
        budget.account()
        assert a.deferred_ticks == 1
    finally:
        a.close()


def _udp_pair() -> tuple[Service, Service]:
    """An operator and a teleoperator service on loopback sockets, a session up between them
    (driven by hand: ticks and drains, no thread)."""
    pair = make_pair("eds", 10)
    op = Service(pair.op, pair.hsi, ("127.0.0.1", 0))
    to = Service(pair.to, pair.robot, ("127.0.0.1", 0))
    op.open(), to.open()
    pair.op.set_peer(to.listen)
    now = time.monotonic_ns()
    for service in (op, to):
        service.endpoint.start_clock(now)
    for tick in range(40):  # HELLO, RESPONSE, then DATA both ways
        for service in (op, to):
            service.tick(now + tick * 1_000_000)
            _settle()
            service.drain(RECEIVE_BUDGET, 10**12)
    assert pair.op.session.established and pair.to.session.established
    return op, to


def _settle() -> None:
    time.sleep(0.002)  # loopback delivers within microseconds; this only makes it certain


def test_the_peers_datagrams_arrive_on_a_socket_of_their_own_apart_from_a_flood() -> None:
    op, to = _udp_pair()
    try:
        assert to.peer_sock is not None and op.peer_sock is not None
        assert to.peer_sock.getpeername()[:2] == op.listen
        assert to.peer_sock.getsockname()[:2] == to.listen  # the same port: one address
        _flood(to.listen[1], 2000)
        before = to.endpoint.rx.datagrams
        now = time.monotonic_ns()
        for n in range(30):
            op.tick(now + n * 1_000_000)
        _settle()
        # The session socket holds the operator's 3 frames and nothing of the flood: read
        # alone, it stops at its first rejection, and there is none.
        assert to.drain_socket(to.peer_sock, 1, 10**12) == (0, 0)
        assert to.endpoint.rx.datagrams - before == 3
        assert sum(to.endpoint.statuses[s] for s in ("malformed", "bad_version")) == 0
        assert to.drain(RECEIVE_BUDGET, 10**12)[0] == RECEIVE_BUDGET  # the flood waits apart
        summary: Any = to_json(to.summary())["socket"]
        assert summary["peer_sockets"] == 1
    finally:
        op.close()
        to.close()


def test_the_tick_threads_budget_serves_the_session_socket_first_and_never_closes_it() -> None:
    op, to = _udp_pair()
    try:
        assert to.peer_sock is not None and to.sock is not None
        budget = _ReceiveBudget([to], budget_ns=10**12)
        assert budget.open_sockets == [to.peer_sock, to.sock]
        _flood(to.listen[1], RECEIVE_BUDGET + 50)
        _settle()
        budget.drain([to.sock])
        assert budget.open_sockets == [to.peer_sock], "the flood spent the listening budget"
        before = to.endpoint.rx.datagrams
        now = time.monotonic_ns()
        for n in range(10):
            op.tick(now + n * 1_000_000)
        _settle()
        budget.drain([to.peer_sock])
        assert to.endpoint.rx.datagrams - before == 1
        budget.account()
        assert to.deferred_ticks == 1
    finally:
        op.close()
        to.close()


def test_a_session_socket_follows_its_peer_and_loses_nothing_queued_on_the_old_one() -> None:
    op, to = _udp_pair()
    try:
        assert to.peer_sock is not None
        old_peer = to.peer_sock.getpeername()[:2]
        # The operator moves (a NAT rebinding): a new socket, the same session.
        assert op.sock is not None
        moved = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        moved.bind(("127.0.0.1", 0))
        op.sock.close()
        op.sock = moved
        op.sock.setblocking(False)
        now = time.monotonic_ns()
        for n in range(10):
            op.tick(now + n * 1_000_000)
        _settle()
        before = to.endpoint.rx.datagrams
        to.drain(RECEIVE_BUDGET, 10**12)  # the listening socket: the newest DATA, a roam
        assert to.endpoint.rx.datagrams - before == 1
        assert to.peer_sock is not None and to.peer_sock.getpeername()[:2] == moved.getsockname()
        assert to.peer_sock.getpeername()[:2] != old_peer and to.peer_sockets_opened == 2
    finally:
        op.close()
        to.close()


def test_drain_ready_reads_only_when_a_socket_or_a_kept_handshake_has_work(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """hapnet.Link.step's receive: one poll of the sockets; a drain only when it says so, or
    when a handshake was kept for the tick's start. The polled set follows the session's
    socket as it moves."""
    from tests.test_session import old_hello

    op, to = _udp_pair()
    drains: list[int] = []
    drain = to.drain

    def counted(budget: int, budget_ns: int) -> tuple[int, int]:
        drains.append(1)
        return drain(budget, budget_ns)

    monkeypatch.setattr(to, "drain", counted)
    try:
        assert to.drain_ready(RECEIVE_BUDGET, 10**12) == (0, 0) and drains == []
        _flood(to.listen[1], 5)
        assert to.drain_ready(RECEIVE_BUDGET, 10**12)[0] == 5 and len(drains) == 1
        # A kept handshake is run though no socket has anything.
        assert to.sock is not None
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
            sender.sendto(old_hello(7300), to.listen)
        _settle()
        to.drain_socket(to.sock, 256, 10**12, until_ns=time.monotonic_ns())
        assert to.has_deferred
        handshakes = to.endpoint.statuses["handshake"]
        to.drain_ready(RECEIVE_BUDGET, 10**12)
        assert not to.has_deferred and to.endpoint.statuses["handshake"] == handshakes + 1
        # The operator moves: its DATA arrives on the listening socket, then on the new
        # session socket, which the next poll watches.
        assert op.sock is not None
        moved = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        moved.bind(("127.0.0.1", 0))
        moved.setblocking(False)
        op.sock.close()
        op.sock = moved
        now = time.monotonic_ns()
        for n in range(10):
            op.tick(now + n * 1_000_000)
        _settle()
        to.drain_ready(RECEIVE_BUDGET, 10**12)
        assert to.peer_sock is not None and to.peer_sock.getpeername()[:2] == moved.getsockname()
        before = to.endpoint.rx.datagrams
        for n in range(10, 30):
            op.tick(now + n * 1_000_000)
        _settle()
        to.drain_ready(RECEIVE_BUDGET, 10**12)
        assert to.endpoint.rx.datagrams - before == 2
        drains.clear()  # nothing left: the closed old socket is no longer polled either
        assert to.drain_ready(RECEIVE_BUDGET, 10**12) == (0, 0) and drains == []
    finally:
        op.close()
        to.close()


def test_a_hello_flood_over_budget_is_refused_unread_counted_and_replayed_exactly(
    tmp_path: Path,
) -> None:
    from hapnet.config import DaemonConfig
    from hapnet.record.reader import read_log
    from hapnet.record.report import side_report
    from hapnet.summary import RxPath
    from tests.test_session import old_hello  # authentic HELLOs of this link's key and params

    pair = make_pair("eds", 10)
    to = Service(pair.to, pair.robot, ("127.0.0.1", 0))
    log = tmp_path / "to.mcap"
    attach_log(to, log, DaemonConfig(role="teleoperator", codec="eds", k=10).log_values(log))
    to.open()
    try:
        hellos = [old_hello(7000 + n) for n in range(300)]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as flooder:
            for hello in hellos:
                flooder.sendto(hello, to.listen)
        _settle()
        to.endpoint.start_clock(time.monotonic_ns())
        while to.drain(RECEIVE_BUDGET, 10**12)[0]:
            pass
        to.tick(time.monotonic_ns())  # one tick: the log batch, with the unread count
        statuses = to.endpoint.statuses
        refused = statuses["cookie"] + statuses["rate_limited"]
        assert statuses["handshake"] + refused == len(hellos)
        # One source: its bucket's burst, and what it refilled while the drains ran (< 1 s);
        # beyond it, cookies (the source's real owner may prove itself), within its own bucket.
        assert HANDSHAKES_PER_TICK <= statuses["handshake"] <= SOURCE_HELLO_BURST + 8
        assert statuses["cookie"] >= SOURCE_COOKIE_BURST
        # The bulk was refused unread: no event (and no /hapnet/rx record) for each; a cookie
        # reply was read, and has its event.
        events = to.event_counts["DatagramRejected"]
        assert events - statuses["cookie"] < statuses["rate_limited"] / 10
    finally:
        to.close()
    command = side_report(read_log(log)).command  # the teleoperator receives the command path
    assert isinstance(command, RxPath)
    replayed = command.statuses
    assert replayed["rate_limited"] == statuses["rate_limited"]
    assert replayed["handshake"] == statuses["handshake"]
    assert replayed["cookie"] == statuses["cookie"]
    live: Any = to_json(to.summary())["command"]
    assert live["rejected"] == refused


def test_a_source_flooding_hellos_is_dropped_in_the_kernel_and_counted() -> None:
    """Past BLOCK_AFTER_REFUSALS refusals in a second (copies of one HELLO), the listening
    socket's filter drops that source's datagrams before they queue (counted as kernel drops);
    every other source is still read."""
    from tests.test_session import old_hello

    pair = make_pair("eds", 10)
    to = Service(pair.to, pair.robot, ("127.0.0.1", 0))
    to.open()
    hello = old_hello(7300)
    try:
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as flooder,
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other,
        ):
            to.endpoint.start_clock(time.monotonic_ns())
            # Bursts the socket buffer holds, drained as they come: 1,200 in all, so one
            # second of the watch's own clock holds 500 of them even if a second ends midway.
            for _ in range(4):
                for _ in range(BLOCK_AFTER_REFUSALS * 3 // 5):
                    flooder.sendto(hello, to.listen)
                _settle()
                while to.drain(RECEIVE_BUDGET, 10**12)[0]:
                    pass
            to.refresh_filter(time.monotonic_ns())  # after a tick, as the tick loop does
            summary = to.summary().socket
            assert summary is not None and summary.sources_blocked == 1
            for _ in range(50):
                flooder.sendto(hello, to.listen)
            other.sendto(b"\xff" * 40, to.listen)
            _settle()
            before = dict(to.endpoint.statuses)
            assert to.drain(RECEIVE_BUDGET, 10**12)[0] == 1, "only the other source's"
            assert to.endpoint.statuses["malformed"] == before.get("malformed", 0) + 1
            assert to.kernel_drops >= 50
            # Drops that no later datagram reports are still counted: the summary asks the
            # socket itself (SO_MEMINFO).
            dropped = to.kernel_drops
            for _ in range(30):
                flooder.sendto(hello, to.listen)
            _settle()
            summary = to.summary().socket
            assert summary is not None and summary.kernel_drops == dropped + 30
    finally:
        to.close()


def test_a_port_in_use_is_still_refused_though_the_port_is_shared() -> None:
    service = _service()
    try:
        twin = Service(service.endpoint, service.device, service.listen)
        with pytest.raises(OSError) as refused:
            twin.open()
        assert refused.value.errno == 98  # EADDRINUSE, as before SO_REUSEPORT
    finally:
        service.close()


def test_realtime_off_asks_for_nothing() -> None:
    state = realtime.apply(realtime.RealtimeRequest("off"))
    assert (state.policy, state.memory_locked, state.refused) == ("other", False, [])


def _in_thread(request: realtime.RealtimeRequest) -> realtime.RealtimeState | BaseException:
    result: list[realtime.RealtimeState | BaseException] = []

    def run() -> None:
        try:
            state = realtime.apply(request)
            result.append(state)
            realtime.release(state)
        except realtime.RealtimeRefusedError as exc:
            result.append(exc)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return result[0]


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling only")
def test_realtime_on_is_granted_to_root_and_refused_by_name_otherwise() -> None:
    got = _in_thread(realtime.RealtimeRequest("on", priority=10))
    if os.geteuid() == 0:
        assert isinstance(got, realtime.RealtimeState)
        assert (got.policy, got.priority, got.memory_locked, got.refused) == ("fifo", 10, True, [])
    else:  # an ordinary user without LimitRTPRIO
        assert isinstance(got, realtime.RealtimeRefusedError)
        assert "SCHED_FIFO" in str(got) or "mlockall" in str(got)


def test_auto_reports_what_was_refused_and_on_fails_with_the_reason(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def refuse(*args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse, raising=False)
    state = _in_thread(realtime.RealtimeRequest("auto"))
    assert isinstance(state, realtime.RealtimeState)
    assert state.policy == "other" and "LimitRTPRIO" in state.refused[0]
    assert "LimitRTPRIO" in str(state.as_dict()["refused"])
    refused = _in_thread(realtime.RealtimeRequest("on"))
    assert isinstance(refused, realtime.RealtimeRefusedError)
    assert str(refused).startswith("--realtime on: SCHED_FIFO: not permitted")


def test_pinning_to_a_cpu_outside_the_allowed_set_is_refused() -> None:
    if not hasattr(os, "sched_getaffinity"):
        pytest.skip("no CPU affinity on this platform")
    state = _in_thread(realtime.RealtimeRequest("auto", cpu=4096))
    assert isinstance(state, realtime.RealtimeState)
    assert state.cpu is None and any("--cpu 4096" in r for r in state.refused)


def _run_with_tick(
    ticks: int, wrap: Callable[[int], None], meanwhile: Callable[[Service], None] = lambda s: None
) -> Service:
    """An operator service ticked ``ticks`` times by a real tick thread, each tick after
    ``wrap(tick)`` (a stall, a slow tick); ``meanwhile`` runs on this thread during the run."""
    pair = make_pair("eds", 10)
    service = Service(pair.op, pair.hsi, ("127.0.0.1", 0), ticks_limit=ticks)
    service.open()
    done = threading.Event()
    loop = TickLoop(realtime.RealtimeRequest("off"))
    loop.start()
    original = pair.op.tick

    def wrapped_tick(now_ns: int, dev: object) -> object:
        wrap(pair.op.ticks)
        return original(now_ns, dev)  # type: ignore[arg-type]

    pair.op.tick = wrapped_tick  # type: ignore[method-assign, assignment]
    undo = run_prepared([(loop, [service])], done.set)
    try:
        meanwhile(service)
        assert done.wait(10)
    finally:
        loop.stop()
        undo()
        service.close()
    return service


def test_a_stall_is_skipped_not_queued_and_the_tick_count_holds() -> None:
    def stall(tick: int) -> None:
        if tick == 100:
            time.sleep(0.05)  # 50 ms inside tick 100: at least 48 deadlines pass

    service = _run_with_tick(400, stall)
    summary: dict[str, Any] = to_json(service.summary())
    overruns = summary["overruns"]
    assert summary["ticks"] == 400  # the timeline: skipped ticks count
    assert overruns["count"] >= 1 and overruns["skipped_ticks"] >= 47
    assert service.lateness.count == 400 - overruns["skipped_ticks"]
    assert service.event_counts["TickOverrun"] == overruns["count"]


def test_start_raises_whatever_stopped_the_thread_and_never_hangs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def broken(request: realtime.RealtimeRequest) -> realtime.RealtimeState:
        raise RuntimeError("no scheduler here")

    monkeypatch.setattr(realtime, "apply", broken)
    with pytest.raises(RuntimeError, match="no scheduler here"):
        TickLoop(realtime.RealtimeRequest("auto")).start()


def test_a_skip_never_runs_past_the_tick_limit() -> None:
    service = _service(ticks=10)
    try:
        for n in range(8):
            service.tick(n * 1_000_000)
        service.overrun(5_000_000, 0, 5)
        service.skip(5, 13_000_000)  # 5 due, 2 left before the limit
        assert service.endpoint.ticks == 10 and service.done
        service.overrun(1_000_000, 0, 3)  # after the run: nothing is counted
        service.skip(3, 14_000_000)
        service.tick(15_000_000)
        summary: dict[str, Any] = to_json(service.summary())
        assert summary["ticks"] == 10 and summary["overruns"]["count"] == 1
        assert summary["overruns"]["skipped_ticks"] == 2
        assert summary["events"]["TickOverrun"] == 1  # reported though no tick followed
    finally:
        service.close()


def test_a_loop_always_behind_its_deadlines_still_reads_its_socket() -> None:
    """Every tick takes longer than the period, so no deadline is ever ahead and the loop never
    waits: what arrives must still be read between ticks (CI beside the whole suite saw a
    loopback whose link never carried data both ways when it was not)."""

    def slow(tick: int) -> None:
        time.sleep(0.0015)  # 1.5 periods

    def flood_once_behind(service: Service) -> None:
        while service.endpoint.ticks < 5:  # it runs, behind: now send it something
            time.sleep(0.001)
        _flood(service.listen[1], 20)

    service = _run_with_tick(60, slow, flood_once_behind)
    statuses = service.endpoint.statuses
    assert statuses["malformed"] + statuses["bad_version"] == 20


def test_serve_ticks_each_group_on_a_thread_of_its_own() -> None:
    """``loopback``'s shape: two services, one tick thread each, both run to their limit."""
    from hapnet.aio.run import run, serve

    services = [_service(ticks=50), _service(ticks=50)]
    threads: list[set[int]] = [set(), set()]
    for service, seen in zip(services, threads, strict=True):
        original = service.tick

        def tick(deadline_ns: int, original: Any = original, seen: set[int] = seen) -> Any:
            seen.add(threading.get_ident())
            return original(deadline_ns)

        service.tick = tick  # type: ignore[method-assign]
    loops = [TickLoop(realtime.RealtimeRequest("off")) for _ in services]
    for loop in loops:
        loop.start()

    async def main() -> int:
        return await serve([(loop, [s]) for loop, s in zip(loops, services, strict=True)])

    assert run(main) == 0
    assert [s.endpoint.ticks for s in services] == [50, 50]
    assert all(len(seen) == 1 for seen in threads) and threads[0] != threads[1]


def test_a_stop_signal_before_serve_stops_the_run_at_once_and_handlers_come_back() -> None:
    import signal

    from hapnet.aio.run import hold_stop_signals, release_stop_signals, run, serve

    before = signal.getsignal(signal.SIGTERM)
    service = _service()  # no tick limit: only the signal ends it
    loop = TickLoop(realtime.RealtimeRequest("off"))
    loop.start()
    hold_stop_signals()
    try:
        os.kill(os.getpid(), signal.SIGTERM)  # held: this process goes on

        async def main() -> int:
            return await asyncio.wait_for(serve([(loop, [service])]), timeout=30)

        assert run(main) == 0
    finally:
        release_stop_signals()
    assert service.done and signal.getsignal(signal.SIGTERM) == before
