"""The daemons' results: one side's exit summary, loopback's two, the relay's and the lab's (pure).

A side's summary is built by the pure :class:`~hapnet.endpoint.Endpoint` (what its paths and its
session did) and completed by the shell (tick lateness, the socket, real time, the log). A replay
report (:mod:`hapnet.record.report`) has the same :class:`SideBase`, so a replay and the live
summary of one run are compared key by key. Printed by :func:`hapnet.results.to_json`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal

from hapnet.results import Percentiles, Spread


@dataclass(frozen=True, slots=True)
class TxPath:
    """The path this side sends: its encoder's side of the passivity margin."""

    direction: Literal["tx"]
    sent: Annotated[int, "DATA datagrams sent"]
    bitrate_bps: Annotated[float, "mean bit rate on the wire, IPv4 and UDP headers included"]
    cr: Annotated[float, "compression ratio the codec guarantees at this k"]
    min_margin_j: Annotated[tuple[float, ...], "smallest E_in minus the mirrored E_out, per DoF"]
    energy_in_j: Annotated[tuple[float, ...], "E_in at the end, per DoF"]
    bitrate_per_second_bps: Annotated[Spread | None, "per whole second (replay only; null live)"]
    cr_measured: Annotated[float | None, "samples over values sent (replay only; null live)"]


@dataclass(frozen=True, slots=True)
class RxPath:
    """The path this side receives: its ledger's side of the passivity margin."""

    direction: Literal["rx"]
    received: Annotated[int, "authentic DATA datagrams of the session"]
    late: Annotated[int, "DATA that arrived after its playout tick"]
    lost: Annotated[int, "sequence numbers of the session that never arrived"]
    reordered: Annotated[int, "DATA that arrived after a later one"]
    duplicate: Annotated[int, "DATA the jitter buffer already held"]
    rejected: Annotated[int, "datagrams dropped before the jitter buffer (forged, replayed...)"]
    statuses: Annotated[dict[str, int], "datagrams by receive status (PROTOCOL.md)"]
    bitrate_bps: Annotated[float, "mean bit rate of accepted datagrams on the wire"]
    cr: Annotated[float, "compression ratio the codec guarantees at this k"]
    min_margin_j: Annotated[tuple[float, ...], "smallest ledger balance (credit - debit), per DoF"]
    energy_out_j: Annotated[tuple[float, ...], "E_out at the end, per DoF"]
    playout_offset_ticks: Annotated[int | None, "null: playout never started"]
    slips: Annotated[int, "single-sample clock slips made"]
    enforced_ticks: Annotated[int, "ticks where the ledger scaled the output"]
    bitrate_per_second_bps: Annotated[Spread | None, "per whole second (replay only; null live)"]


Path = TxPath | RxPath


@dataclass(frozen=True, slots=True)
class SideBase:
    """What a live summary and a replay report both say about one side."""

    role: str
    codec: str
    k: int
    ticks: Annotated[int, "ticks run, skipped ones included"]
    seconds: float
    command: Annotated[Path, "operator to teleoperator"]
    reflection: Annotated[Path, "teleoperator to operator"]
    rtt_ms: Annotated[Percentiles, "round trips from the echoed send times"]
    tick_lateness_us: Annotated[Percentiles, "how late each tick ran after its deadline"]
    watchdog_trips: int
    events: Annotated[dict[str, int], "events by kind"]

    @property
    def tx(self) -> TxPath:
        """The path this side sends."""
        path = self.command if isinstance(self.command, TxPath) else self.reflection
        assert isinstance(path, TxPath)
        return path

    @property
    def rx(self) -> RxPath:
        """The path this side receives."""
        path = self.command if isinstance(self.command, RxPath) else self.reflection
        assert isinstance(path, RxPath)
        return path

    @property
    def names(self) -> tuple[str, str]:
        """The names of the (tx, rx) paths."""
        return ("command", "reflection") if self.role == "operator" else ("reflection", "command")


@dataclass(frozen=True, slots=True)
class Overruns:
    """Wake-ups with more than one tick due, and what the overload policy did."""

    count: int
    caught_up_ticks: int
    skipped_ticks: int


@dataclass(frozen=True, slots=True)
class SessionSummary:
    """The session layer's counters."""

    state: Annotated[
        str,
        "established (data flowed both ways), keyed (a handshake, no data "
        "back), handshaking, idle or refused",
    ]
    session_id: int
    sessions: Annotated[int, "sessions established (1 without restarts)"]
    first_session_tick: Annotated[int, "-1: none"]
    hellos_sent: int
    hellos_answered: int
    unsent_no_session: Annotated[int, "frames produced while no session could seal them"]
    from_other_address: int
    refused: Annotated[str, "why a handshake was refused, if one was"]


@dataclass(frozen=True, slots=True)
class SocketSummary:
    """The UDP socket."""

    rcvbuf_bytes: int
    kernel_drops: Annotated[
        int, "datagrams the kernel dropped: a full buffer, or a blocked source (SO_RXQ_OVFL)"
    ]
    deferred_ticks: Annotated[int, "ticks whose receive budget was spent on rejected datagrams"]
    peer_sockets: Annotated[
        int, "session sockets opened, connect()ed to the peer (its datagrams apart from a flood's)"
    ] = 0
    sources_blocked: Annotated[
        int, "times a source flooding HELLOs was dropped in the kernel for 2 s (a socket filter)"
    ] = 0


@dataclass(frozen=True, slots=True)
class RealtimeSummary:
    """What real-time scheduling was asked for and granted."""

    mode: str
    policy: str
    priority: int
    memory_locked: bool
    cpu: Annotated[int, "-1: not pinned"]
    timer_slack_lowered: bool
    refused: str


@dataclass(frozen=True, slots=True)
class LogSummary:
    """The MCAP log."""

    written: int
    dropped: Annotated[int, "messages dropped because the writer could not keep up"]
    failure: str


@dataclass(frozen=True, slots=True)
class DeviceSummary:
    """A measured device behind its port adapter (docs/devices.md)."""

    faults: Annotated[dict[str, int], "times the side went safe, by kind"]
    clipped_ticks: Annotated[int, "ticks whose command was clipped to its limit"]


@dataclass(frozen=True, slots=True)
class LinkSummary:
    """Whether data flowed both ways (PROTOCOL.md §Link state), from this side."""

    state: Annotated[str, "at the end: both_ways, one_way_in, one_way_out or down"]
    both_ways_seen: Annotated[bool, "data flowed both ways at some tick"]
    peer_closed: Annotated[bool, "the peer said it was stopping (the silence after is expected)"]
    changes: Annotated[int, "state changes"]
    seconds: Annotated[dict[str, float], "time spent in each state"]
    roams: Annotated[int, "times the peer moved to the newest authentic DATA's source"]
    expected_watchdog_trips: Annotated[int, "trips after the peer said it was stopping"]
    late_network: Annotated[int, "late frames that travelled longer than the margin holds"]
    late_peer_loop: Annotated[int, "late frames the peer sent late (its loop fell behind)"]
    late_transit_max_ms: Annotated[
        float, "the most a network-late frame travelled beyond the lowest transit"
    ]
    margin_ms: Annotated[float, "the playout margin (--margin-ms)"]
    buffering_ms: Annotated[
        float | None, "playout offset minus the lowest transit: the delay the buffer adds"
    ]
    stall_frames_dropped: Annotated[int, "frames of skipped ticks not sent after a long stall"]
    resumed_sessions: Annotated[int, "new sessions anchored from the last one's transit"]


@dataclass(frozen=True, slots=True)
class DaemonSummary(SideBase):
    """One daemon side's exit summary."""

    SCHEMA: ClassVar[str] = "hapnet.daemon-summary/2"

    overruns: Overruns
    socket_errors: int
    socket_errors_by_errno: dict[str, int]
    session: SessionSummary
    socket: Annotated[SocketSummary | None, "null: the pure endpoint, with no shell"]
    realtime: Annotated[RealtimeSummary | None, "null: the pure endpoint, with no shell"]
    gc_pause_us: Annotated[Percentiles | None, "young collections after ticks with slack"]
    log: Annotated[LogSummary | None, "null: no --log"]
    device: Annotated[DeviceSummary | None, "null: the simulated plant (--device sim)"] = None
    link: Annotated[LinkSummary | None, "null: a summary without an endpoint"] = None
    tick_thread_cpu_us: Annotated[
        float | None,
        "the tick thread's CPU time per tick, µs: waits, wakes, receives and ticks (null: no "
        "tick thread)",
    ] = None


@dataclass(frozen=True, slots=True)
class LoopbackSummary:
    """Both sides of ``hapnet loopback``."""

    SCHEMA: ClassVar[str] = "hapnet.loopback-summary/2"

    operator: DaemonSummary
    teleoperator: DaemonSummary


@dataclass(frozen=True, slots=True)
class RelayDirection:
    """One direction of ``hapnet impair``."""

    received: int
    forwarded: int
    lost: int
    overflowed: int
    duplicated: int
    reordered: int
    send_errors: int
    receive_errors: int
    unroutable: int
    bytes_received: int


@dataclass(frozen=True, slots=True)
class RelayLink:
    """The impairments ``hapnet impair`` applies in each direction."""

    delay_ms: float
    jitter_range_ms: float
    jitter_distribution: str
    loss: float
    loss_burst: float
    duplicate: float
    reorder: float
    rate_bps: float
    queue_limit_bytes: int


@dataclass(frozen=True, slots=True)
class ImpairSummary:
    """``hapnet impair``'s exit counters."""

    SCHEMA: ClassVar[str] = "hapnet.impair/1"

    listen: str
    forward: str
    seed: int
    link: RelayLink
    up: Annotated[RelayDirection, "client to --forward"]
    down: Annotated[RelayDirection, "--forward to client"]


@dataclass(frozen=True, slots=True)
class LabResult:
    """``hapnet lab``: both daemons' printed summaries and the relay's, as they printed them."""

    SCHEMA: ClassVar[str] = "hapnet.lab/1"

    profile: str
    notes: Annotated[tuple[str, ...], "how the lab was made (a relay where there is no netem)"]
    operator: Annotated[dict[str, Any], "hapnet.daemon-summary/2"]
    teleoperator: Annotated[dict[str, Any], "hapnet.daemon-summary/2"]
    relay: Annotated[dict[str, Any] | None, "hapnet.impair/1; null: netem did it all"]
