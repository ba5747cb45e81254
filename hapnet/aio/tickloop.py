"""The tick thread: it owns the sockets and runs every tick itself, at its deadline.

Why a thread and not the event loop (DESIGN.md §7, measured in docs/timing.md): asyncio's timers
work in whole milliseconds (uvloop) or round waits up, so ticks ran ~0.5 ms late at p50. The first
design had a thread sleep to each deadline and post the tick to the loop with
``call_soon_threadsafe``; the hop added 10-25 µs idle, and under load the loop fell seconds
behind: the ticker posted 1000 callbacks a second whatever the loop did, a queue with no bound,
and SIGTERM waited behind it. Here the thread that wakes at the deadline is the one that ticks:

1. Until the deadline it waits in ``select`` on the sockets, so a datagram is handled when it
   arrives (its receive time is its own, and a handshake is answered at once). Once a session
   has a peer, the peer's datagrams arrive on a socket of their own (``connect()``ed to it,
   :attr:`Service.peer_sock`), read first at every wake and never closed by a flood's budget;
   everything else (handshakes, floods) arrives on the listening socket and is handled up to a
   receive budget per tick (``RECEIVE_BUDGET`` datagrams, ``RECEIVE_BUDGET_FRACTION`` of the
   period; only the peer's DATA is not counted). A flood beyond it waits in the listening
   socket's buffer or is dropped there by the kernel, never in the tick nor in front of the
   peer's DATA (a flood that spoofs the peer's own address still shares its socket). The
   last ``spin_us`` before the deadline may be spent spinning on the clock (``--spin-us``):
   this VM wakes a sleeping thread 50-80 µs late at p50 and 250-400 µs at p99 even in C under
   SCHED_FIFO (docs/timing.md); a spin of 200 µs brought C's p99 to 63 µs.
2. At the deadline it reads the clock (nothing is read from a socket between the wake and the
   tick) and asks the :class:`~hapnet.core.pacing.Pacer` what is due: normally one
   tick; after a stall, up to two caught up, or all but the newest skipped (``TickOverrun``).
3. Each due tick runs the endpoint, sends and hands the log batch on (the sink never blocks).
4. After the tick, with time to spare, a young-generation garbage collection (the collector is
   otherwise off during the run, its long-lived objects frozen: no collection inside a tick).

asyncio supervises: signals, waiting for the end, and later a live view. Everything a tick
touches is touched only by this thread while it runs; the supervisor reads the services after
:meth:`TickLoop.stop` has joined it. The GIL switch interval is lowered while the thread runs
(``SWITCH_INTERVAL_S``), so a Python thread holding the GIL delays a deadline by at most that.
"""

from __future__ import annotations

import gc
import select
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence

from hapnet.aio import realtime
from hapnet.aio.notify import Notifier
from hapnet.aio.service import Service
from hapnet.core.histogram import LogHistogram
from hapnet.core.pacing import Pacer

RECEIVE_BUDGET = 256
"""Datagrams other than the peer's DATA handled per socket per tick at most (the peer's DATA is
bounded by the protocol; answered handshakes count, each may cost a DH). A rejection costs
~5-8 µs in a hot loop and 18-20 µs in the daemon (docs/timing.md), so the time budget below
usually stops a flood first."""
RECEIVE_BUDGET_FRACTION = 0.3
"""Of each period, the most spent on the listening sockets' datagrams other than the peer's DATA
(the rest is the tick's and the session socket's). Counting the peer's DATA too let cold-cache
raw datagrams use the budget up (docs/findings.md)."""
SWITCH_INTERVAL_S = 2e-4
"""The GIL switch interval while the tick thread runs (Python's default is 5 ms)."""
GC_EVERY_TICKS = 100
"""A young-generation collection every 100 ticks, after a tick with time to spare."""
GC_FULL_EVERY_TICKS = 60_000
"""And a full one every minute (objects that survive young collections)."""
GC_SLACK_NS = 300_000
"""The time to the next deadline a collection needs (a young one takes tens of µs)."""
START_LEAD_NS = 2_000_000
"""The first deadline, after the thread is ready: two periods, so tick 0 is not already late."""


class _ReceiveBudget:
    """What one tick may still spend on datagrams other than the peer's DATA: a count per socket,
    and time in all for the listening sockets (:meth:`Service.drain_socket`).

    The sockets are every service's, the session sockets first (:meth:`Service.sockets`): a
    session socket holds only what arrives from its peer's address, so it has a count of its own
    but no share of the time budget, and a flood on the listening socket never closes it."""

    __slots__ = (
        "budget_ns", "counts", "epoch", "open_sockets", "owner", "peer", "services", "spent_ns",
    )  # fmt: skip

    def __init__(self, services: Sequence[Service], budget_ns: int) -> None:
        self.services = services
        self.budget_ns = budget_ns
        self.epoch = -1
        self.owner: dict[socket.socket, Service] = {}
        self.peer: set[socket.socket] = set()
        self.counts: dict[socket.socket, int] = {}
        """Datagrams counted this tick, per socket."""
        self.open_sockets: list[socket.socket] = []
        self.spent_ns = 0
        """Time spent this tick on the listening sockets' datagrams."""
        self.refresh()

    def refresh(self) -> None:
        """Re-read the services' sockets if any changed (a session socket opened or moved)."""
        epoch = sum(s.sockets_epoch for s in self.services)
        if epoch == self.epoch:
            return
        self.epoch = epoch
        self.owner = {sock: s for s in self.services for sock in s.sockets()}
        self.peer = {s.peer_sock for s in self.services if s.peer_sock is not None}
        ordered = [sock for sock in self.owner if sock in self.peer]
        ordered += [sock for sock in self.owner if sock not in self.peer]
        self.counts = {sock: self.counts.get(sock, 0) for sock in ordered}
        self.open_sockets = [sock for sock in ordered if self._open(sock)]

    def _open(self, sock: socket.socket) -> bool:
        if self.counts[sock] >= RECEIVE_BUDGET:
            return False
        return sock in self.peer or not self.spent()

    def reset(self) -> None:
        """A fresh budget for the next tick (one object for the run: nothing allocated a tick)."""
        for sock in self.counts:
            self.counts[sock] = 0
        self.open_sockets[:] = self.counts
        self.spent_ns = 0

    def spent(self) -> bool:
        """The listening sockets' time budget is used up."""
        return self.spent_ns >= self.budget_ns

    def drain(self, ready: list[socket.socket], until_ns: int = 1 << 62) -> None:
        """Handle what waits on the ``ready`` sockets (in ``open_sockets`` order: sessions
        first), within the budget; the listening sockets' drains also stop by ``until_ns`` (the
        wake before the next deadline), so a flood read just before a deadline cannot make the
        tick late (what is left waits for the next wait, or the kernel drops it)."""
        for sock in ready:
            owner = self.owner.get(sock)
            if owner is None or not self._open(sock):
                continue
            peer = sock in self.peer
            if peer:
                left_ns = 1 << 62
            else:
                left_ns = min(self.budget_ns - self.spent_ns, until_ns - time.monotonic_ns())
                if left_ns <= 0:
                    continue
            counted, counted_ns = owner.drain_socket(
                sock, RECEIVE_BUDGET - self.counts[sock], left_ns, until_ns
            )
            self.counts[sock] += counted
            if not peer:
                self.spent_ns += counted_ns
            if self.epoch != sum(s.sockets_epoch for s in self.services):
                break  # a session socket opened or moved: re-read before any more
        self.refresh()
        self.open_sockets[:] = [sock for sock in self.counts if self._open(sock)]

    def run_deferred(self, until_ns: int) -> None:
        """Handshake messages kept from the last wait, now that the tick is done (the most time
        before the next deadline): counted on their listening socket."""
        ran = False
        for service in self.services:
            if service.sock is None or not service.has_deferred:
                continue
            ran = True
            counted, counted_ns = service.run_deferred(until_ns)
            if service.sock in self.counts:
                self.counts[service.sock] += counted
            self.spent_ns += counted_ns
        if ran:  # a handshake may have opened or moved a session socket, closing the old one
            self.refresh()
            self.open_sockets[:] = [sock for sock in self.counts if self._open(sock)]

    def account(self) -> None:
        """Count a deferral on every socket whose budget ran out this tick."""
        for sock, count in self.counts.items():
            if count >= RECEIVE_BUDGET or (sock not in self.peer and self.spent()):
                self.owner[sock].deferred_ticks += 1


class TickLoop:
    """One real-time thread ticking its services at their deadlines (a daemon's one; each of
    loopback's two sides has its own)."""

    def __init__(
        self, request: realtime.RealtimeRequest, spin_us: int = 0, phase_ns: int = 0
    ) -> None:
        self.request = request
        self.spin_ns = spin_us * 1000
        """The last part of each wait spent spinning on the clock instead of sleeping."""
        self.phase_ns = phase_ns
        """Where in the period this thread's deadlines fall, from its start: ``loopback`` puts
        its two sides' threads half a period apart, so they do not wake into one GIL at once
        (two hosts' clocks have some phase; none is the same instant)."""
        self.state: realtime.RealtimeState | None = None
        self.gc_pause = LogHistogram()
        """Duration of each collection run off the tick path."""
        self.thread_cpu_ns = 0
        """The thread's CPU time while ticking: waits, wakes, receives, ticks, the log's
        hand-off (what the machine pays for the loop, not only for the tick)."""
        self.ticks_run = 0
        """Loop iterations' ticks run (caught-up ones included, skipped ones not)."""
        self.error: BaseException | None = None
        """An unexpected exception that ended the thread (the supervisor reports it)."""
        self.notifier: Notifier | None = None
        """systemd's watchdog, pinged from this thread after its ticks (:mod:`~hapnet.aio.notify`):
        a thread that dies or hangs stops the pings."""
        self._services: Sequence[Service] = ()
        self._on_finished: Callable[[], None] = lambda: None
        self._go = threading.Event()
        self._applied = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, name="hapnet-tick", daemon=True)

    def start(self) -> realtime.RealtimeState:
        """Start the thread and make it real-time; returns what it got.

        Raises :class:`~hapnet.aio.realtime.RealtimeRefusedError` in ``on`` mode if refused."""
        self._thread.start()
        self._applied.wait()
        if self.error is not None:
            self._thread.join()
            raise self.error
        assert self.state is not None
        return self.state

    def run(self, services: Sequence[Service], on_finished: Callable[[], None]) -> None:
        """Begin ticking ``services``; ``on_finished`` is called (on this thread) once every
        service is done or one has failed."""
        self._services = services
        self._on_finished = on_finished
        self._go.set()

    def stop(self) -> None:
        """End the thread (within one period) and wait for it."""
        self._stop.set()
        self._go.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def close(self) -> None:
        """:meth:`stop`, and undo the process-wide part of real time (locked memory), also when
        the run never began (an error between :meth:`start` and :meth:`run`)."""
        self.stop()
        if self.state is not None:
            realtime.release(self.state)

    # --- the thread ---------------------------------------------------------------------------

    def _main(self) -> None:
        realtime.name_thread(b"hapnet-tick")
        try:
            self.state = realtime.apply(self.request)
        except BaseException as exc:  # refused in "on" mode, or a bug: start() raises it
            self.error = exc
            self._applied.set()
            return
        self._applied.set()
        self._go.wait()
        if self._stop.is_set():
            return
        try:
            self._ticks()
        except BaseException as exc:  # reported by the supervisor, never lost
            self.error = exc
            self._on_finished()

    def _ticks(self) -> None:
        services = list(self._services)
        periods = {s.endpoint.config.tick_ns for s in services}
        if len(periods) != 1:
            raise ValueError("one tick thread ticks services of one rate only")
        period = periods.pop()
        t0 = time.monotonic_ns() + START_LEAD_NS + self.phase_ns
        pacer = Pacer(t0, period)
        for service in services:
            service.endpoint.start_clock(t0)
        budget = _ReceiveBudget(services, round(period * RECEIVE_BUDGET_FRACTION))
        cpu_start_ns = time.thread_time_ns()
        try:
            self._loop(services, pacer, budget)
        finally:
            self.thread_cpu_ns = time.thread_time_ns() - cpu_start_ns

    def cpu_per_tick_us(self) -> float | None:
        """The thread's CPU time per tick run, µs (None before a tick)."""
        return self.thread_cpu_ns / self.ticks_run / 1e3 if self.ticks_run else None

    def _loop(self, services: Sequence[Service], pacer: Pacer, budget: _ReceiveBudget) -> None:
        finished = False
        while not self._stop.is_set():
            deadline = pacer.next_deadline_ns
            self._receive_until(deadline, budget)
            now = time.monotonic_ns()
            plan = pacer.plan(now)
            for service in services:
                if plan.overrun:
                    service.overrun(plan.late_ns, plan.run - 1, plan.skip)
                if plan.skip:
                    service.skip(plan.skip, now)
                for tick in range(
                    plan.first_tick + plan.skip, plan.first_tick + plan.skip + plan.run
                ):
                    service.tick(pacer.deadline_ns(tick))
            self.ticks_run += plan.run
            budget.account()  # after the tick: bookkeeping is off the critical path
            budget.refresh()  # a tick may have opened a session socket
            budget.reset()
            for service in services:
                service.refresh_filter(now)
            if not finished and (all(s.done for s in services) or any(s.failure for s in services)):
                finished = True
                self._on_finished()
            if self.notifier is not None:
                self.notifier.ping(now)
            self._collect(pacer)

    def _receive_until(self, deadline_ns: int, budget: _ReceiveBudget) -> None:
        """Handle datagrams as they arrive until ``deadline_ns`` (the last ``spin_ns`` of it
        spinning on the clock), within the tick's budget.

        Nothing is read between the wake and the tick: a datagram that arrives after the wait
        timed out (or during the spin) is handled at the start of the next wait, right after the
        tick, so the tick reads its clock at once (an empty drain of every socket cost 22-28 µs
        at p50 here, all of it on the critical path). A loop already behind its deadline, with no
        wait to make, looks at its sockets once without waiting."""
        wake_ns = deadline_ns - self.spin_ns
        budget.run_deferred(wake_ns)
        waited = False
        while not self._stop.is_set():
            remaining = wake_ns - time.monotonic_ns()
            if remaining <= 0:
                break
            waited = True
            if not budget.open_sockets:
                time.sleep(remaining / 1e9)  # the rest waits in the socket buffers
                break
            ready, _, _ = select.select(budget.open_sockets, [], [], remaining / 1e9)
            if ready:
                budget.drain(ready, wake_ns)
        if not waited and budget.open_sockets:
            # Behind already (no deadline ahead to wait for): look once without waiting, or a
            # loop that stays behind would never read its socket. Late anyway, so off the
            # critical path of an on-time tick.
            ready, _, _ = select.select(budget.open_sockets, [], [], 0)
            if ready:
                budget.drain(ready)
        while time.monotonic_ns() < deadline_ns:  # the spin: no wake-up latency
            pass

    def _collect(self, pacer: Pacer) -> None:
        """A garbage collection off the tick path, when due and the next deadline is far."""
        tick = pacer.next_tick
        if tick % GC_EVERY_TICKS or pacer.next_deadline_ns - time.monotonic_ns() < GC_SLACK_NS:
            return
        started = time.perf_counter_ns()
        gc.collect(2 if tick % GC_FULL_EVERY_TICKS == 0 else 0)
        self.gc_pause.add(time.perf_counter_ns() - started)


def run_prepared(
    runs: Sequence[tuple[TickLoop, Sequence[Service]]], on_finished: Callable[[], None]
) -> Callable[[], None]:
    """Freeze the collector's long-lived objects, turn it off, lower the switch interval (all of
    it process-wide, once) and start each loop ticking its services; returns the function that
    undoes all of it (call after every loop's :meth:`~TickLoop.stop`)."""
    gc.collect()
    gc.freeze()
    was_enabled = gc.isenabled()
    gc.disable()
    interval = sys.getswitchinterval()
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    for loop, services in runs:
        loop.run(services, on_finished)

    def undo() -> None:
        sys.setswitchinterval(interval)
        gc.unfreeze()
        if was_enabled:
            gc.enable()
        for loop, _ in runs:
            if loop.state is not None:
                realtime.release(loop.state)

    return undo
