"""What ``hapnet replay`` reports from one log, or from both sides' logs of one run (pure).

One log gives its side's view, computed the way the daemon's exit summary computes it so that the
two agree: datagrams sent and received, receive statuses, late and lost (sequence numbers of the
peer's last session that never arrived), bit rates with IPv4/UDP headers, the measured CR, the
passivity margins, RTT and tick lateness. ``min_margin_j`` of the outgoing path is
``E_in − E_out`` of the encoder's mirror of the peer decoder (eq. 8-9), never above zero at tick 0;
of the incoming path, the ledger's ``credit − debit`` over the ticks it played (eq. 15).
Percentiles here cover the whole log; the live summary keeps the last 4096 RTT samples and the
last ten minutes of tick lateness, so the two differ only on longer runs.

Two logs (an operator's and a teleoperator's) join each path end to end by session and sequence
number: what was sent against what arrived, one-way transit, whether every frame's claimed energy
arrived unchanged, and the path's true passivity margin (eq. 8): ``E_out`` at the receiver after
each tick against ``E_in`` at the sender when it sent the newest frame the receiver had by then.
That bound is causal and needs no clock sync: each side's times are compared only with its own.
Transit alone compares the two hosts' clocks (exact on one host, ``hapnet loopback``; across
hosts it includes their offset).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

import numpy as np

from hapnet.core.codecs import get_codec
from hapnet.core.histogram import LogHistogram, percentiles
from hapnet.record.reader import Columns, LogData
from hapnet.record.recode import RecodeResult
from hapnet.results import Percentiles, Spread
from hapnet.status import RECEIVE_STATUSES
from hapnet.summary import RxPath, SideBase, TxPath
from hapnet.wire import UDP_IP_HEADER_BYTES

ACCEPTED = ("ok", "late", "duplicate", "too_early")
"""Statuses of DATA datagrams that passed authentication, session and replay checks (handshake
messages are accepted too, but carry no frame)."""


@dataclass(frozen=True, slots=True)
class ReplayLog:
    """The log file itself."""

    written: Annotated[int, "messages in the file"]
    failure: str
    size_bytes: int
    bytes_per_minute: float
    dropped: Annotated[int, "messages the writer dropped, as it logged them"]


@dataclass(frozen=True, slots=True)
class SideReport(SideBase):
    """One side from its log, keyed as its live exit summary is."""

    path: Annotated[str, "the log file"]
    complete: Annotated[bool, "the file was closed properly (not cut by a crash)"]
    warning: str
    passive: Annotated[
        bool | None,
        "both ledgers' margins >= 0 at every logged tick; null (unknown): none < 0, but the log "
        "dropped records, so ticks are missing",
    ]
    log: ReplayLog


@dataclass(frozen=True, slots=True)
class PathEndToEnd:
    """One path joined from the sender's and the receiver's logs."""

    path: str
    sender: str
    receiver: str
    sent: int
    delivered: int
    lost: int
    sent_before_receiver_started: int
    sent_after_receiver_stopped: int
    receiver_statuses: dict[str, int]
    transit_ms: Annotated[Percentiles, "one-way; across hosts it includes their clock offset"]
    energy_claims_altered: Annotated[int, "frames whose energy claim differs on arrival"]
    min_margin_j: Annotated[tuple[float, ...], "E_in at the sender minus E_out at the receiver"]
    final_margin_j: Annotated[tuple[float, ...], "the energy still in the path at the end"]
    passive: Annotated[bool | None, "null (unknown): a log dropped records"]


@dataclass(frozen=True, slots=True)
class ReplayReport:
    """``hapnet replay``: one log's side, or both sides' and both paths end to end."""

    SCHEMA: ClassVar[str] = "hapnet.replay/1"

    sides: dict[str, SideReport]
    paths: Annotated[dict[str, PathEndToEnd], "empty with one log"]
    passive: Annotated[bool | None, "null (unknown): no margin < 0, but a log dropped records"]
    recode: Annotated[tuple[RecodeResult, ...], "--recode: each log's wave through a codec"] = ()


def _per_second(times_ns: np.ndarray, sizes: np.ndarray, start_ns: int, bins: int) -> Any:
    """Bits in each second from ``start_ns`` (= bit/s), from datagram times and wire sizes."""
    index = np.clip((times_ns - start_ns) // 1_000_000_000, 0, max(0, bins - 1))
    return np.bincount(index.astype(np.int64), weights=sizes * 8.0, minlength=bins)


def per_second_bitrate(log: LogData, start_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """The outgoing path's bit rate in each second from ``start_ns``: (second, bit/s)."""
    times = log.tx.times()
    if times.size == 0:
        return np.zeros(0), np.zeros(0)
    bins = int((times.max() - start_ns) // 1_000_000_000) + 1
    rates = _per_second(times, log.tx.array("wire_bytes"), start_ns, bins)
    return np.arange(bins, dtype=np.float64), rates


def _names(role: str) -> tuple[str, str]:
    return ("command", "reflection") if role == "operator" else ("reflection", "command")


def _accepted(rx: Columns) -> np.ndarray:
    statuses = rx.values.get("status", [])
    return np.array([s in ACCEPTED for s in statuses], dtype=bool)


def _lost(rx: Columns, accepted: np.ndarray) -> int:
    """Sequence numbers of the peer's last session that never arrived (as the endpoint counts)."""
    sessions = rx.array("session", np.int64)[accepted]
    if sessions.size == 0:
        return 0
    in_last = sessions == sessions[-1]
    seqs = rx.array("seq", np.int64)[accepted][in_last]
    return max(0, int(seqs.max() - seqs.min() + 1) - int(in_last.sum()))


def _reordered(rx: Columns, accepted: np.ndarray) -> int:
    """Accepted datagrams that arrived after a later one of the same session."""
    highest: dict[int, int] = {}
    count = 0
    sessions, seqs = rx.values.get("session", []), rx.values.get("seq", [])
    for ok, session, seq in zip(accepted, sessions, seqs, strict=True):
        if ok:
            count += seq < highest.get(session, -1)
            highest[session] = max(seq, highest.get(session, -1))
    return count


def _margins(log: LogData) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per tick: the outgoing path's ``E_in − E_out`` and the incoming ledger's available energy,
    and the minima the live summary reports for them."""
    energy = log.energy
    tx_margin = energy.array("enc_in_j") - energy.array("enc_out_j")
    rx_margin = energy.array("dec_credit_j") - energy.array("dec_out_j")
    dof = int(log.config.get("dof", 1))
    tx_min = np.minimum(0.0, tx_margin.min(axis=0)) if len(energy) else np.zeros(dof)
    playing = energy.array("playing", bool)
    rx_min = rx_margin[playing].min(axis=0) if playing.any() else np.zeros(dof)
    return tx_margin, rx_margin, tx_min, rx_min


def side_report(log: LogData) -> SideReport:
    """One side's report (``hapnet replay LOG``)."""
    config = log.config
    ts_s = 1.0 / float(config["fs_hz"])
    ticks = log.ticks_run(log.energy) if len(log.energy) else 0
    seconds = ticks * ts_s
    start_ns = int(log.energy.time_ns[0]) if ticks else 0
    k = int(config["k"])
    accepted = _accepted(log.rx)
    statuses = Counter(log.rx.values.get("status", []))
    statuses.update(log.rx_counted)  # a flood's bulk: counted, not copied
    tx_wire = log.tx.array("wire_bytes")
    rx_wire = log.rx.array("size_bytes")[accepted] + UDP_IP_HEADER_BYTES
    rx_times = log.rx.times()[accepted]
    tx_margin, rx_margin, tx_min, rx_min = _margins(log)
    values_sent = sum(len(v) for v in log.tx.values.get("values", [])) / int(config["dof"])
    events = Counter(e["kind"] for e in log.events)
    rtt = log.rx.array("rtt_ns", np.int64)
    # The live summary's histograms, built from the same samples in the same order: equal.
    rtt_hist = LogHistogram().add_all(rtt[rtt >= 0].tolist())
    lateness_hist = LogHistogram().add_all(log.signals.values.get("tick_lateness_ns", []))
    started = log.energy.array("playout_started", bool)
    offsets = log.energy.array("playout_offset_ticks", np.int64)
    last_offset = int(offsets[-1]) if started.size and started[-1] else None

    def rate(total_bytes: float) -> float:
        return total_bytes * 8 / seconds if seconds else 0.0

    def series(times: np.ndarray, sizes: np.ndarray) -> Spread:
        if not ticks:
            return Spread(0.0, 0.0, 0.0)
        whole_seconds = max(1, int(seconds))  # a last partial second would read low
        whole = _per_second(times, sizes, start_ns, whole_seconds + 1)[:whole_seconds]
        return Spread(float(whole.min()), float(whole.mean()), float(whole.max()))

    enc_in = log.energy.array("enc_in_j")
    dec_out = log.energy.array("dec_out_j")
    rejected = sum(statuses[s] for s in RECEIVE_STATUSES if not s.accepted)
    dropped = max((w["dropped"] for w in log.writer), default=0)
    passive = verdict(bool((tx_margin >= 0).all() and (rx_margin >= 0).all()), dropped)
    cr = get_codec(str(config["codec"])).compression_ratio(k)
    tx = TxPath(
        "tx",
        sent=len(log.tx),
        bitrate_bps=rate(float(tx_wire.sum())),
        cr=cr,
        min_margin_j=tuple(tx_min.tolist()),
        energy_in_j=tuple(enc_in[-1].tolist()) if ticks else (),
        bitrate_per_second_bps=series(log.tx.times(), tx_wire),
        cr_measured=ticks / values_sent if values_sent else None,
    )
    rx = RxPath(
        "rx",
        received=int(accepted.sum()),
        late=statuses["late"],
        lost=_lost(log.rx, accepted),
        reordered=_reordered(log.rx, accepted),
        duplicate=statuses["duplicate"],
        rejected=rejected,
        statuses=dict(statuses),
        bitrate_bps=rate(float(rx_wire.sum())),
        cr=cr,
        min_margin_j=tuple(rx_min.tolist()),
        energy_out_j=tuple(dec_out[-1].tolist()) if ticks else (),
        playout_offset_ticks=last_offset,
        slips=events["ClockSlipped"],
        enforced_ticks=events["PassivityEnforced"],
        bitrate_per_second_bps=series(rx_times, rx_wire),
    )
    command, reflection = (tx, rx) if log.role == "operator" else (rx, tx)
    return SideReport(
        role=log.role,
        codec=str(config["codec"]),
        k=k,
        ticks=ticks,
        seconds=seconds,
        command=command,
        reflection=reflection,
        rtt_ms=Percentiles.of(rtt_hist.percentiles(1e6)),
        tick_lateness_us=Percentiles.of(lateness_hist.percentiles(1e3)),
        watchdog_trips=events["WatchdogTripped"],
        events=dict(events),
        path=log.path,
        complete=log.complete,
        warning=log.warning,
        passive=passive,
        log=ReplayLog(
            written=log.messages,
            failure="",
            size_bytes=log.size_bytes,
            bytes_per_minute=log.size_bytes / seconds * 60 if seconds else 0.0,
            dropped=max((w["dropped"] for w in log.writer), default=0),
        ),
    )


def path_report(sender: LogData, receiver: LogData) -> PathEndToEnd:
    """One path end to end, from the sender's and the receiver's logs."""
    name = _names(sender.role)[0]
    sent_keys = list(
        zip(sender.tx.values.get("session", []), sender.tx.values.get("seq", []), strict=True)
    )
    accepted = _accepted(receiver.rx)
    rx_keys = list(
        zip(receiver.rx.values.get("session", []), receiver.rx.values.get("seq", []), strict=True)
    )
    arrivals: dict[tuple[int, int], int] = {}
    for i, key in enumerate(rx_keys):
        if accepted[i] and key not in arrivals:
            arrivals[key] = i
    tx_times, rx_times = sender.tx.times(), receiver.rx.times()
    start_ns = int(receiver.energy.time_ns[0]) if len(receiver.energy) else 0
    end_ns = int(receiver.energy.time_ns[-1]) if len(receiver.energy) else 0
    transit_ms: list[float] = []
    matched: list[tuple[int, int]] = []
    """(receiver time, sender time) of each datagram that arrived."""
    mismatched = 0
    missing = after_end = before_start = 0
    tx_energy = sender.tx.values.get("energy_in_j", [])
    rx_energy = receiver.rx.values.get("energy_in_j", [])
    for i, key in enumerate(sent_keys):
        j = arrivals.get(key)
        if j is None:
            if tx_times[i] > end_ns:
                after_end += 1
            elif tx_times[i] < start_ns:
                before_start += 1
            else:
                missing += 1
            continue
        transit_ms.append((rx_times[j] - tx_times[i]) / 1e6)
        matched.append((int(rx_times[j]), int(tx_times[i])))
        mismatched += tx_energy[i] != rx_energy[j]
    margin, final = _end_to_end_margin(sender, receiver, matched)
    return PathEndToEnd(
        path=name,
        sender=sender.role,
        receiver=receiver.role,
        sent=len(sent_keys),
        delivered=len(sent_keys) - missing - after_end - before_start,
        lost=missing,
        sent_before_receiver_started=before_start,
        sent_after_receiver_stopped=after_end,
        receiver_statuses=dict(Counter(receiver.rx.values.get("status", [])) + receiver.rx_counted),
        transit_ms=Percentiles.of(percentiles(np.asarray(transit_ms))),
        energy_claims_altered=int(mismatched),
        min_margin_j=tuple(margin.tolist()),
        final_margin_j=tuple(final.tolist()),
        passive=verdict(bool((margin >= 0).all()) and mismatched == 0, _dropped(sender, receiver)),
    )


def _dropped(*logs: LogData) -> int:
    """Records the logs' writers dropped (their ticks are missing from the logs)."""
    return sum(max((w["dropped"] for w in log.writer), default=0) for log in logs)


def verdict(holds: bool, dropped: int) -> bool | None:
    """A passivity verdict: False if a logged margin is < 0; unknown (None) if none is but the
    log dropped records (a negative margin may be in what is missing); else True."""
    if not holds:
        return False
    return None if dropped else True


def combined(verdicts: list[bool | None]) -> bool | None:
    """All of several verdicts: False if any is, unknown if any is, else True."""
    if any(v is False for v in verdicts):
        return False
    return None if any(v is None for v in verdicts) else True


def _end_to_end_margin(
    sender: LogData, receiver: LogData, matched: list[tuple[int, int]]
) -> tuple[np.ndarray, np.ndarray]:
    """``E_in`` at the sender (when it sent the newest frame received so far) − ``E_out`` at the
    receiver, after each receiver tick: its minimum, and its value at the last tick (the energy
    still in the path). ``matched`` pairs each arrival's receiver time with its send time."""
    dof = int(sender.config.get("dof", 1))
    if not len(sender.energy) or not len(receiver.energy):
        return np.zeros(dof), np.zeros(dof)
    dec_out = receiver.energy.array("dec_out_j")
    e_in = np.zeros_like(dec_out)
    if matched:
        arrivals = np.array(sorted(matched), dtype=np.int64)
        newest_sent = np.maximum.accumulate(arrivals[:, 1])
        # The newest frame the receiver had at each tick (receiver clock only) ...
        had = np.searchsorted(arrivals[:, 0], receiver.energy.times(), side="right") - 1
        # ... and the sender's E_in when it sent it (sender clock only; its tick logs the sent
        # frame and its energy at the same time, so side="right" takes that tick).
        tick = np.searchsorted(sender.energy.times(), newest_sent[np.maximum(had, 0)], "right") - 1
        enc_in = sender.energy.array("enc_in_j")
        known = (had >= 0) & (tick >= 0)
        e_in[known] = enc_in[tick[known]]
    margins: np.ndarray = e_in - dec_out
    return margins.min(axis=0), margins[-1]


def run_report(logs: list[LogData]) -> ReplayReport:
    """The report of one log, or of both sides of a run (with both paths end to end)."""
    sides = {log.role: side_report(log) for log in logs}
    if len(logs) == 1:
        return ReplayReport(sides, {}, sides[logs[0].role].passive)
    by_role = {log.role: log for log in logs}
    if set(by_role) != {"operator", "teleoperator"}:
        roles = ", ".join(log.role for log in logs)
        raise ValueError(f"two logs must be one operator's and one teleoperator's (got {roles})")
    op, to = by_role["operator"], by_role["teleoperator"]
    paths = {"command": path_report(op, to), "reflection": path_report(to, op)}
    passive = combined([s.passive for s in sides.values()] + [p.passive for p in paths.values()])
    return ReplayReport(sides, paths, passive)
