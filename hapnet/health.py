"""The health verdict of a daemon's run, from its exit summary (pure).

A haptic loop that falls behind is felt: a late frame plays as a hold or a ledger-scaled sample
(vibration, a wall that gives), a watchdog trip as the safe state. The summary has the counters;
this says in a line per cause what the user should worry about, naming the cause: frames lost on
the way (and on which path), frames late because the network's transit exceeded the playout
margin (with the margin that would have held them), the tick loop itself falling behind, a
device clipped or faulted, a link that carried data one way only. A peer that said it was
stopping is not a warning. ``--fail-on-late N`` turns late frames into an exit status.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

LATENESS_WARN_US = 1_000.0
"""A tick p99 later than one period (1 ms at 1 kHz) is worth a line even without late frames."""
LOSS_WARN = 0.01
"""Loss above 1 % of a path's datagrams is worth a line (a frame lost is a hold or a ledger-
scaled sample, felt as a wall that gives)."""


@dataclass(frozen=True, slots=True)
class Health:
    """What a run's summary says about its timing, its network and its device."""

    late_frames: int
    """Frames of the incoming path that arrived after their playout tick."""
    watchdog_trips: int
    tick_p99_us: float | None
    tick_max_us: float | None
    overruns: int = 0
    """Wake-ups with more than one tick due (the overload policy caught up or skipped)."""
    skipped_ticks: int = 0
    caught_up_ticks: int = 0
    realtime_refused: str = ""
    """What real-time scheduling asked for and did not get (``--realtime auto``)."""
    skipped_sends: str = "a zero wave"
    """What a skipped tick sends on this link (its codec's path kind says: a zero wave, or
    mm's last sample)."""
    rx_path: str = "reflection"
    received: int = 0
    lost: int = 0
    """Datagrams of the incoming path that never arrived (by sequence number)."""
    margin_ms: float | None = None
    late_network: int | None = None
    """Late frames that travelled longer than the margin holds (None: not known, all are)."""
    late_peer_loop: int = 0
    """Late frames the peer sent late (its loop fell behind)."""
    late_transit_max_ms: float = 0.0
    """The most a network-late frame travelled beyond the lowest transit."""
    link_state: str = "both_ways"
    both_ways_seen: bool = True
    peer_closed: bool = False
    expected_trips: int = 0
    """Watchdog trips after the peer said it was stopping."""
    one_way_s: float = 0.0
    """Time the link carried data one way only."""
    device_faults: int = 0
    device_fault_kinds: tuple[tuple[str, int], ...] = ()
    """The faults by kind, those that happened."""
    clipped_ticks: int = 0
    ticks: int = 0
    stale_hellos: int = 0
    """HELLOs refused as ``stale_hello``: replays, or an operator whose clock runs behind."""
    sessions: int = 0

    @property
    def loop_behind(self) -> bool:
        """Whether the tick loop itself fell behind (overruns, or ticks later than a period)."""
        slow = self.tick_p99_us is not None and self.tick_p99_us > LATENESS_WARN_US
        return self.overruns > 0 or slow

    @property
    def fell_behind(self) -> bool:
        """Late frames, overruns, or ticks later than a period at p99."""
        return self.late_frames > 0 or self.loop_behind

    @property
    def loss(self) -> float:
        """The incoming path's loss, as a fraction of what the peer sent."""
        sent = self.received + self.lost
        return self.lost / sent if sent else 0.0

    def headlines(self, role: str) -> list[str]:
        """Lines for stderr (none when all is well), one per cause."""
        lines = [*self._network(role), *self._loop(role), *self._device(role)]
        lines += self._link(role)
        if self.realtime_refused:
            lines.append(f"{role}: ran without real-time scheduling: {self.realtime_refused}")
        return lines

    def _timing(self) -> str:
        if self.tick_p99_us is None or self.tick_max_us is None:
            return ""
        p99_ms, max_ms = self.tick_p99_us / 1e3, self.tick_max_us / 1e3
        return f"tick lateness p99 {p99_ms:.2f} ms, max {max_ms:.1f} ms"

    def _network(self, role: str) -> list[str]:
        lines = []
        if self.loss > LOSS_WARN:
            lines.append(
                f"{role}: {self.loss:.0%} of the {self.rx_path} path's datagrams were lost on the "
                f"way ({self.lost} of {self.received + self.lost}): a cap below the bit rate, or "
                "a lossy link"
            )
        network = self.late_frames if self.late_network is None else self.late_network
        if network:
            needed = ""
            if self.margin_ms is not None and self.late_transit_max_ms > 0:
                margin = math.ceil(self.late_transit_max_ms)
                needed = f"; --margin-ms {margin} would have held them (now {self.margin_ms:g})"
            lines.append(
                f"{role}: {network} late frame(s) on the {self.rx_path} path: the network's "
                f"transit exceeded the playout margin, by up to {self.late_transit_max_ms:.1f} ms "
                f"over the lowest transit{needed}"
            )
        if self.late_peer_loop:
            lines.append(
                f"{role}: {self.late_peer_loop} late frame(s) on the {self.rx_path} path were "
                "sent late by the peer (its loop fell behind)"
            )
        return lines

    def _loop(self, role: str) -> list[str]:
        lines = []
        if self.loop_behind and not self.overruns:
            lines.append(f"{role}: ticks ran late ({self._timing()})")
        if self.overruns:
            sent = self.skipped_sends
            lines.append(
                f"{role}: the loop woke more than a period late {self.overruns} time(s): "
                f"{self.caught_up_ticks} tick(s) caught up, {self.skipped_ticks} skipped (the "
                f"device paused, {sent} sent; the timeline kept); {self._timing()}"
            )
        return lines

    def _device(self, role: str) -> list[str]:
        lines = []
        if self.clipped_ticks:
            share = self.clipped_ticks / self.ticks if self.ticks else 0.0
            lines.append(
                f"{role}: the device's command was clipped to its limit on {self.clipped_ticks} "
                f"tick(s) ({share:.0%}): the device's limit may be too low "
                "(--max-force-n / --max-velocity-m-per-s) or the loop unstable (docs/devices.md)"
            )
        if self.device_faults:
            kinds = ", ".join(f"{kind} {n}" for kind, n in self.device_fault_kinds)
            lines.append(
                f"{role}: the device faulted {self.device_faults} time(s) ({kinds}) and was held "
                "in its safe state (the log's DeviceFaulted events say why; docs/devices.md "
                "§Safety)"
            )
        return lines

    def _link(self, role: str) -> list[str]:
        lines = []
        if not self.both_ways_seen:
            lines.append(f"{role}: the link never carried data both ways ({self.link_state})")
        elif self.one_way_s > 0:
            lines.append(
                f"{role}: the link carried data one way only for {self.one_way_s:.2f} s; the "
                "device was held in its safe state meanwhile"
            )
        if self.stale_hellos and not self.sessions:
            lines.append(
                f"{role}: {self.stale_hellos} HELLO(s) refused as stale and no session began: "
                "replayed HELLOs, or an operator whose clock runs more than 2 minutes behind this "
                "host's (the log's DatagramRejected events give the skew; keep the clocks in step "
                "with NTP)"
            )
        trips = self.watchdog_trips - self.expected_trips
        if trips > 0:
            lines.append(
                f"{role}: {trips} watchdog trip(s): the peer was silent for the watchdog time; "
                "the device was held in its safe state"
            )
        return lines


def _skipped_sends(codec: str) -> str:
    """What a skipped tick of ``codec``'s link sends (:attr:`hapnet.core.paths.CodecPath.
    skipped_sends`); a codec this hapnet does not know (a newer one's summary) is said so."""
    from hapnet.core.codecs import get_codec  # the codecs import numpy; only a verdict needs it
    from hapnet.core.paths import path_kind
    from hapnet.errors import ConfigError

    try:
        return path_kind(get_codec(codec)).skipped_sends
    except ConfigError:
        return f"the fill of codec {codec!r}"


def health(summary: Mapping[str, Any]) -> Health:
    """The verdict of one side's exit summary (a printed ``hapnet.daemon-summary``)."""
    rx_name = "reflection" if summary["reflection"]["direction"] == "rx" else "command"
    rx = summary[rx_name]
    lateness = summary.get("tick_lateness_us") or {}
    overruns = summary.get("overruns") or {}
    realtime = summary.get("realtime") or {}
    link = summary.get("link") or {}
    device = summary.get("device") or {}
    seconds = link.get("seconds") or {}
    return Health(
        late_frames=int(rx["late"]),
        watchdog_trips=int(summary["watchdog_trips"]),
        tick_p99_us=lateness.get("p99"),
        tick_max_us=lateness.get("max"),
        overruns=int(overruns.get("count", 0)),
        skipped_ticks=int(overruns.get("skipped_ticks", 0)),
        caught_up_ticks=int(overruns.get("caught_up_ticks", 0)),
        realtime_refused=str(realtime.get("refused", "")),
        skipped_sends=_skipped_sends(str(summary.get("codec", ""))),
        rx_path=rx_name,
        received=int(rx.get("received", 0)),
        lost=int(rx.get("lost", 0)),
        margin_ms=link.get("margin_ms"),
        late_network=None if "late_network" not in link else int(link["late_network"]),
        late_peer_loop=int(link.get("late_peer_loop", 0)),
        late_transit_max_ms=float(link.get("late_transit_max_ms", 0.0)),
        link_state=str(link.get("state", "both_ways")),
        both_ways_seen=bool(link.get("both_ways_seen", True)),
        peer_closed=bool(link.get("peer_closed", False)),
        expected_trips=int(link.get("expected_watchdog_trips", 0)),
        one_way_s=float(seconds.get("one_way_in", 0.0)),
        device_faults=sum(int(v) for v in (device.get("faults") or {}).values()),
        device_fault_kinds=tuple(
            (str(kind), int(n)) for kind, n in (device.get("faults") or {}).items() if n
        ),
        clipped_ticks=int(device.get("clipped_ticks", 0)),
        ticks=int(summary.get("ticks", 0)),
        stale_hellos=int((rx.get("statuses") or {}).get("stale_hello", 0)),
        sessions=int((summary.get("session") or {}).get("sessions", 0)),
    )
