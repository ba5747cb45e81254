"""Exit summaries and replay reports as a text table, one column per side."""

from __future__ import annotations

from collections.abc import Callable, Mapping

from hapnet.results import Percentiles
from hapnet.summary import DaemonSummary, SideBase


def _triple(p: Percentiles, fmt: str) -> str:
    return "/".join("-" if q is None else format(q, fmt) for q in (p.p50, p.p99, p.max))


def _sessions(side: SideBase) -> str:
    if not isinstance(side, DaemonSummary):  # a replay report: the log has them as events
        return "-"
    s = side.session
    return f"{s.sessions} ({s.hellos_sent}/{s.hellos_answered})"


def _socket_errors(side: SideBase) -> str:
    if not isinstance(side, DaemonSummary):
        return "-"
    if not side.socket_errors_by_errno:
        return str(side.socket_errors)
    return ", ".join(f"{name} {n}" for name, n in sorted(side.socket_errors_by_errno.items()))


def _device(side: SideBase) -> str:
    device = getattr(side, "device", None)
    if device is None:
        return "-"
    return f"{sum(device.faults.values())}/{device.clipped_ticks}"


def _link(side: SideBase) -> str:
    if not isinstance(side, DaemonSummary) or side.link is None:
        return "-"
    return side.link.state + (" (peer stopped)" if side.link.peer_closed else "")


def _buffering(side: SideBase) -> str:
    """The delay the jitter buffer adds (its offset less the lowest transit); a replay report
    has only the offset, which also holds the hosts' timeline difference."""
    link = getattr(side, "link", None)
    if link is None:
        offset = side.rx.playout_offset_ticks
        return "-" if offset is None else f"offset {offset} ticks"
    return "-" if link.buffering_ms is None else f"{link.buffering_ms:.2f}"


def _addresses(side: SideBase) -> str:
    if not isinstance(side, DaemonSummary) or side.link is None:
        return "-"
    return f"{side.link.roams}/{side.session.from_other_address}"


def _log_counts(side: SideBase) -> str:
    log = getattr(side, "log", None)
    if log is None:
        return "-"
    return f"{log.written}/{log.dropped}" + (" (failed)" if log.failure else "")


def _tick_cpu(side: SideBase) -> str:
    """The tick thread's CPU per tick (a daemon's summary; a replay has none)."""
    cpu = getattr(side, "tick_thread_cpu_us", None)
    return "-" if cpu is None else f"{cpu:.0f}"


ROWS: list[tuple[str, Callable[[SideBase], object]]] = [
    ("tx path", lambda s: s.names[0]),
    ("  sent", lambda s: s.tx.sent),
    ("  bit rate kbit/s", lambda s: f"{s.tx.bitrate_bps / 1e3:.1f}"),
    ("  CR", lambda s: f"{s.tx.cr:g}"),
    ("  min margin J", lambda s: f"{min(s.tx.min_margin_j, default=0.0):.3g}"),
    ("rx path", lambda s: s.names[1]),
    ("  received", lambda s: s.rx.received),
    ("  late", lambda s: s.rx.late),
    ("  lost", lambda s: s.rx.lost),
    ("  rejected", lambda s: s.rx.rejected),
    ("  bit rate kbit/s", lambda s: f"{s.rx.bitrate_bps / 1e3:.1f}"),
    ("  min margin J", lambda s: f"{min(s.rx.min_margin_j, default=0.0):.3g}"),
    ("  buffering ms", _buffering),
    ("  slips", lambda s: s.rx.slips),
    ("RTT ms p50/p99/max", lambda s: _triple(s.rtt_ms, ".3f")),
    ("tick lateness µs p50/p99/max", lambda s: _triple(s.tick_lateness_us, ".0f")),
    ("tick thread CPU µs per tick", _tick_cpu),
    ("link (at the end)", _link),
    ("watchdog trips", lambda s: s.watchdog_trips),
    ("sessions (hellos sent/answered)", _sessions),
    ("peer moves/from other address", _addresses),
    ("socket errors", _socket_errors),
    ("device faults/clipped ticks", _device),
    ("log messages written/dropped", _log_counts),
]


def format_summaries(sides: Mapping[str, SideBase]) -> str:
    """Exit summaries (or replay reports) as a table, one column per side."""
    names = list(sides)
    first = next(iter(sides.values()))
    lines = [
        f"{first.codec} k={first.k}, {first.seconds:g} s",
        f"{'':30}" + "".join(f"{n:>22}" for n in names),
    ]
    for label, get in ROWS:
        lines.append(f"{label:30}" + "".join(f"{get(sides[n])!s:>22}" for n in names))
    return "\n".join(lines)
