"""An endpoint's exit summary, from its counters (its reporting, apart from its state machine).

Read-only: the functions read what :class:`~hapnet.endpoint.Endpoint` counted and build the
summary types of :mod:`hapnet.summary`; the shell completes them (tick lateness, the socket,
real time, the log).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from hapnet.core.linkstate import Link
from hapnet.results import Percentiles
from hapnet.session import State
from hapnet.status import RECEIVE_STATUSES, ReceiveStatus
from hapnet.summary import (
    DaemonSummary,
    LinkSummary,
    Overruns,
    RxPath,
    SessionSummary,
    TxPath,
)

if TYPE_CHECKING:
    from hapnet.endpoint import Endpoint, PathCounters


def session_state(endpoint: Endpoint) -> str:
    """``established`` only once data has flowed both ways; ``keyed`` when the handshake
    completed but it never did (a one-way link from the start)."""
    state = endpoint.session.state
    if state is State.ESTABLISHED and not endpoint.link.both_ways_seen:
        return "keyed"
    return str(state)


def summarize(endpoint: Endpoint) -> DaemonSummary:
    """Counters for the daemon's exit summary (the shell adds tick lateness, the socket,
    real time and the log).

    ``min_margin_j`` of the outgoing path is the encoder's ``E_in`` minus its mirror of the
    peer decoder's output; of the incoming path, the ledger's smallest available energy
    (credit − debit). Credit never exceeds the peer's true ``E_in``, so the incoming figure is a
    lower bound of that path's passivity margin. ``lost`` counts sequence numbers of this peer
    session that never arrived; ``rejected`` the datagrams dropped before the jitter buffer.
    """
    seconds = endpoint.ticks * endpoint.ts_s
    rejected = sum(endpoint.statuses[s] for s in RECEIVE_STATUSES if not s.accepted)
    cr = endpoint.spec.compression_ratio(endpoint.config.k)

    def rate(counters: PathCounters) -> float:
        return counters.bytes_wire * 8 / seconds if seconds else 0.0

    tx = TxPath(
        "tx",
        sent=endpoint.tx.datagrams,
        bitrate_bps=rate(endpoint.tx),
        cr=cr,
        min_margin_j=tuple(float(v) for v in endpoint.tx_min_margin_j),
        energy_in_j=tuple(float(v) for v in endpoint.encoder.energy_in_j),
        bitrate_per_second_bps=None,
        cr_measured=None,
    )
    rx = RxPath(
        "rx",
        received=endpoint.rx.datagrams,
        late=endpoint.statuses[ReceiveStatus.LATE],
        lost=endpoint.lost,
        reordered=endpoint.reordered,
        duplicate=endpoint.statuses[ReceiveStatus.DUPLICATE],
        rejected=rejected,
        statuses={str(k): v for k, v in endpoint.statuses.items()},
        bitrate_bps=rate(endpoint.rx),
        cr=cr,
        min_margin_j=tuple(float(v) if math.isfinite(v) else 0.0 for v in endpoint.rx_min_margin_j),
        energy_out_j=tuple(float(v) for v in endpoint.rx_energy_out_j),
        playout_offset_ticks=endpoint.jitter.offset_ticks,
        slips=endpoint.slips,
        enforced_ticks=endpoint.enforced_samples,
        bitrate_per_second_bps=None,
    )
    command, reflection = (tx, rx) if endpoint.config.role == "operator" else (rx, tx)
    nothing = Percentiles(None, None, None)
    return DaemonSummary(
        role=endpoint.config.role,
        codec=endpoint.config.codec,
        k=endpoint.config.k,
        ticks=endpoint.ticks,
        seconds=seconds,
        command=command,
        reflection=reflection,
        rtt_ms=Percentiles.of(endpoint.rtt.percentiles(1e6)),
        tick_lateness_us=nothing,
        watchdog_trips=endpoint.watchdog_trips,
        events={},
        overruns=Overruns(endpoint.overruns, endpoint.caught_up_ticks, endpoint.skipped_ticks),
        socket_errors=sum(endpoint.socket_errors.values()),
        socket_errors_by_errno=dict(endpoint.socket_errors),
        session=SessionSummary(
            state=session_state(endpoint),
            session_id=endpoint.session_id,
            sessions=endpoint.sessions,
            first_session_tick=endpoint.first_session_tick,
            hellos_sent=endpoint.session.hellos_sent,
            hellos_answered=endpoint.session.hellos_answered,
            unsent_no_session=endpoint.unsent,
            from_other_address=endpoint.session.from_other_address,
            refused=endpoint.refusal or "",
        ),
        socket=None,
        realtime=None,
        gc_pause_us=None,
        log=None,
        link=summarize_link(endpoint),
    )


def summarize_link(endpoint: Endpoint) -> LinkSummary:
    """Whether data flowed both ways, and what the link did (:mod:`hapnet.core.linkstate`)."""
    link = endpoint.link
    buffering = endpoint.jitter.buffering_ns
    return LinkSummary(
        state=str(link.state),
        both_ways_seen=link.both_ways_seen,
        peer_closed=link.peer_closed,
        changes=link.changes,
        seconds={str(state): link.ticks[state] * endpoint.ts_s for state in Link},
        roams=endpoint.session.roams,
        expected_watchdog_trips=endpoint.expected_trips,
        late_network=endpoint.late_network,
        late_peer_loop=endpoint.late_peer_loop,
        late_transit_max_ms=endpoint.late_transit_max_ns / 1e6,
        margin_ms=endpoint.config.margin_ms,
        buffering_ms=None if buffering is None else buffering / 1e6,
        stall_frames_dropped=endpoint.stall_frames_dropped,
        resumed_sessions=endpoint.resumed_sessions,
    )
