"""The health verdict of a daemon's run, from its exit summary (pure).

A haptic loop that falls behind is felt: a late frame plays as a hold or a ledger-scaled sample
(vibration, a wall that gives), a watchdog trip as the safe state. The summary has the counters;
this says in one line whether the user should worry, and ``--fail-on-late N`` turns it into an
exit status for scripts and CI.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

LATENESS_WARN_US = 1_000.0
"""A tick p99 later than one period (1 ms at 1 kHz) is worth a line even without late frames."""


@dataclass(frozen=True, slots=True)
class Health:
    """What a run's summary says about its timing."""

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
    model_mediated: bool = False
    """The link is mm: a skipped tick repeats the last sample sent, not a zero wave."""

    @property
    def fell_behind(self) -> bool:
        """Late frames, overruns, or ticks later than a period at p99."""
        slow = self.tick_p99_us is not None and self.tick_p99_us > LATENESS_WARN_US
        return self.late_frames > 0 or self.overruns > 0 or slow

    def headlines(self, role: str) -> list[str]:
        """Lines for stderr (none when all is well). Watchdog trips get their own line: the peer
        going silent (or stopping first) is not this loop falling behind."""
        lines = []
        timing = ""
        if self.tick_p99_us is not None and self.tick_max_us is not None:
            timing = (
                f"tick lateness p99 {self.tick_p99_us / 1e3:.2f} ms, "
                f"max {self.tick_max_us / 1e3:.1f} ms"
            )
        if self.late_frames:
            lines.append(
                f"{role}: the loop fell behind: {self.late_frames} late frame(s); {timing}"
            )
        elif self.fell_behind and not self.overruns:
            lines.append(f"{role}: ticks ran late ({timing}), but no frame was late")
        if self.overruns:
            sent = "the last sample" if self.model_mediated else "a zero wave"
            lines.append(
                f"{role}: the loop woke more than a period late {self.overruns} time(s): "
                f"{self.caught_up_ticks} tick(s) caught up, {self.skipped_ticks} skipped (the "
                f"device paused, {sent} sent; the timeline kept)"
            )
        if self.realtime_refused:
            lines.append(f"{role}: ran without real-time scheduling: {self.realtime_refused}")
        if self.watchdog_trips:
            lines.append(
                f"{role}: {self.watchdog_trips} watchdog trip(s): the peer was silent for the "
                "watchdog time (or stopped first); the device was held in its safe state"
            )
        return lines


def health(summary: Mapping[str, Any]) -> Health:
    """The verdict of one side's exit summary."""
    rx = next(p for p in (summary["command"], summary["reflection"]) if p["direction"] == "rx")
    lateness = summary.get("tick_lateness_us") or {}
    overruns = summary.get("overruns") or {}
    realtime = summary.get("realtime") or {}
    return Health(
        int(rx["late"]),
        int(summary["watchdog_trips"]),
        lateness.get("p99"),
        lateness.get("max"),
        int(overruns.get("count", 0)),
        int(overruns.get("skipped_ticks", 0)),
        int(overruns.get("caught_up_ticks", 0)),
        str(realtime.get("refused", "")),
        summary.get("codec") == "mm",
    )
