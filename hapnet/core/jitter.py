"""Jitter buffer: sender samples to local ticks with a fixed offset (DESIGN.md §4).

``playout_tick = first_sample + offset``. The offset is fixed when the first frame arrives, as the
transit of that frame (arrival time minus the sender sample's nominal time on our timeline, which
includes the unknown clock offset between the hosts; no clock sync is needed) plus the jitter
margin, rounded up to whole ticks. It is then held.

Drift: the lowest transit seen in each window of ``drift_window_ticks`` is compared with a
reference, the lowest transit of the first full window (not the first frame's, which carries its
own jitter). When the hosts' clocks have drifted apart by a whole tick, the offset moves by one, a
single-sample slip: repeat a sample when the peer's clock is slow, skip one when it is fast; it is
reported as an event. One slip per window corrects up to 500 ppm at the default 2 s window.

Frames that miss their playout tick are late; the decoder's ledger decides what plays instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hapnet.core.codecs import Decoder, Frame, PlayResult, ReceiveOutcome


@dataclass(slots=True)
class JitterBuffer:
    """Playout scheduling in front of one decoder; times are integer ns on the local clock."""

    decoder: Decoder
    tick_ns: int
    margin_ns: int
    drift_window_ticks: int = 2000
    offset_ticks: int | None = field(init=False, default=None)
    slips: int = field(init=False, default=0)
    _t0_ns: int | None = field(init=False, default=None)
    _base_transit_ns: int | None = field(init=False, default=None)
    """The lowest transit of the first full window: the reference drift is measured against."""
    _window_min_ns: int | None = field(init=False, default=None)
    _window_start: int = field(init=False, default=0)
    _pending_slips: list[int] = field(init=False, default_factory=list)

    def start_clock(self, t0_ns: int) -> None:
        """Anchor local tick 0 at ``t0_ns``; tick ``n`` is nominally at ``t0 + n·tick_ns``."""
        self._t0_ns = t0_ns

    def _transit_ns(self, frame: Frame, now_ns: int) -> int:
        assert self._t0_ns is not None
        return now_ns - (self._t0_ns + frame.first_sample * self.tick_ns)

    def receive(self, frame: Frame, now_ns: int, next_tick: int) -> ReceiveOutcome:
        """A frame arrived at ``now_ns``; ``next_tick`` is the next local tick to play."""
        if self._t0_ns is None:
            raise AssertionError("start_clock() before the first receive")
        transit = self._transit_ns(frame, now_ns)
        if self.offset_ticks is None:
            self.offset_ticks = math.ceil((transit + self.margin_ns) / self.tick_ns)
            self._window_start = next_tick
            self.decoder.seek(max(0, next_tick - self.offset_ticks))
        if self._window_min_ns is None or transit < self._window_min_ns:
            self._window_min_ns = transit
        return self.decoder.receive(frame)

    def _track_drift(self, tick: int) -> None:
        if self._window_min_ns is None or tick - self._window_start < self.drift_window_ticks:
            return
        window_min, self._window_min_ns = self._window_min_ns, None
        self._window_start = tick
        if self._base_transit_ns is None:
            # The first frame's transit includes its own jitter; the first window's lowest
            # transit is the reference, so jitter alone never looks like drift.
            self._base_transit_ns = window_min
            return
        drift = window_min - self._base_transit_ns
        if abs(drift) < self.tick_ns:
            return
        step = 1 if drift > 0 else -1
        assert self.offset_ticks is not None
        self.offset_ticks += step
        self._base_transit_ns += step * self.tick_ns
        self.slips += 1
        self._pending_slips.append(step)

    def take_slips(self) -> list[int]:
        """Slips made since the last call (+1 repeat, −1 skip)."""
        slips, self._pending_slips = self._pending_slips, []
        return slips

    def play(self, tick: int) -> PlayResult | None:
        """The wave for local ``tick``; None before playout has started."""
        if self.offset_ticks is None:
            return None
        self._track_drift(tick)
        sample = tick - self.offset_ticks
        if sample < 0:
            return None
        if sample < self.decoder.next_sample:
            return self.decoder.repeat()
        if sample > self.decoder.next_sample:
            self.decoder.seek(sample)
        return self.decoder.play(1)
