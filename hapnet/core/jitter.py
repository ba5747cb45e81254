"""Jitter buffer: sender samples to local ticks with a fixed offset (DESIGN.md §4).

``playout_tick = first_sample + offset``. The offset is fixed at the end of a warm-up window
(``warmup_ns``, 200 ms from the first frame's arrival) as the lowest transit seen in it (arrival
time minus the sender sample's nominal time on our timeline, which includes the unknown clock
offset between the hosts; no clock sync is needed) plus the jitter margin, rounded up to whole
ticks. It is then held. The first version took the first frame's transit: with jitter, the offset
then depended on which frame happened to come first (a slow first frame: more delay; a fast one:
more late frames), and two runs of one link differed. The lowest transit of a window is the
link's own delay, so the delay is that plus the margin whichever frame comes first: jitter up to
the margin gives no late frame and no extra delay, and beyond it the late frames are the link's,
not the first frame's luck (tests in ``tests/core/test_endpoint.py``). The price is playout
starting 200 ms after the first frame (the device is in its safe state until then).
``warmup_ns = 0`` is the first-frame rule.

Lateness that persists after a step *increase* of the delay (a route change) is not re-anchored
at once: the drift tracker below moves the offset by one tick per two windows, and meanwhile the
late frames' energy claims are kept and the ledger covers what plays, so the link stays passive; a
step re-anchor would be a step in the delay the hand feels. A counted re-anchor is future work.

Drift: the lowest transit seen in each window of ``drift_window_ticks`` is smoothed
(exponentially, weight ``DRIFT_SMOOTHING`` per window). Its value after ``DRIFT_WARMUP_WINDOWS``
windows is the reference (not the first frame's transit, which carries its own jitter, nor one
window's minimum). When the smoothed value has moved from the reference by more than
``DRIFT_THRESHOLD_TICKS`` in two consecutive windows (the same way), the offset moves by one, a
single-sample slip: repeat a sample when the peer's clock is slow, skip one when it is fast; it
is reported as an event, and the reference moves by the tick.

Why so careful: a window's minimum is itself noisy. Under 20 ± 5 ms of normal jitter it moved by
more than a tick between 2 s windows, and the first rule (each window's raw minimum against the
first window's) slipped with no drift at all; the namespace lab found it, a test keeps it fixed.
The half tick of hysteresis also keeps quantized arrivals from slipping back and forth. The
tracker follows drift of up to 250 ppm at the default 2 s window (one slip per two windows), more
than twice a poor crystal's, after an 8 s warm-up; the price is lag: at 200 ppm the offset runs
up to about 3 ticks behind the drift (2 slips in 30 s for 6 ticks of drift), eating into the
playout margin; at a typical 20-50 ppm, by the same arithmetic (not measured), under 2 ticks.

Frames that miss their playout tick are late; the decoder's ledger decides what plays instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Generic, Protocol, TypeVar

from hapnet.core.codecs import Frame, ReceiveOutcome

DRIFT_SMOOTHING = 0.25
"""Weight of each new window's lowest transit in the smoothed drift estimate."""
DRIFT_WARMUP_WINDOWS = 4
"""Windows smoothed before the reference is taken."""
DRIFT_THRESHOLD_TICKS = 1.5
"""Drift beyond which (in two consecutive windows) a slip is made."""
WARMUP_NS = 200_000_000
"""The window whose lowest transit anchors the playout offset: 200 ms holds 20 frames at k = 10
and 200 at raw's 1 kHz (under the decoder's 256 frames ahead), enough to see a link's lowest
transit under jitter of a few ms, and short against a session."""


Played = TypeVar("Played", covariant=True)


class PlayoutDecoder(Protocol[Played]):
    """What a jitter buffer drives: :class:`~hapnet.core.codecs.Decoder` and the others with its
    interface (the tick kernel's :class:`~hapnet.core.tick.HoldDecoder`, mm's, a bank's)."""

    @property
    def next_sample(self) -> int:
        """The sender sample the next :meth:`play` outputs."""
        ...

    def receive(self, frame: Frame) -> ReceiveOutcome:
        """Take a frame from the network."""
        ...

    def seek(self, sample: int) -> None:
        """Continue from sender sample ``sample``."""
        ...

    def repeat(self) -> Played:
        """The held value once more, without advancing."""
        ...

    def play(self) -> Played:
        """The next sample."""
        ...


R = TypeVar("R")


@dataclass(slots=True)
class JitterBuffer(Generic[R]):
    """Playout scheduling in front of one decoder; times are integer ns on the local clock."""

    decoder: PlayoutDecoder[R]
    tick_ns: int
    margin_ns: int
    drift_window_ticks: int = 2000
    warmup_ns: int = WARMUP_NS
    offset_ticks: int | None = field(init=False, default=None)
    slips: int = field(init=False, default=0)
    _t0_ns: int | None = field(init=False, default=None)
    _base_transit_ns: float | None = field(init=False, default=None)
    """The smoothed lowest transit after the warm-up: the reference drift is measured against."""
    _window_min_ns: int | None = field(init=False, default=None)
    _window_start: int = field(init=False, default=0)
    _pending_slips: list[int] = field(init=False, default_factory=list)
    _smoothed_ns: float | None = field(init=False, default=None)
    _windows: int = field(init=False, default=0)
    _suspect: int = field(init=False, default=0)
    """The sign of the last window's drift beyond a tick (0: none): a slip needs two in a row."""
    _first_arrival_ns: int | None = field(init=False, default=None)
    _warmup_min_ns: int | None = field(init=False, default=None)
    _resume_excess_ns: int | None = field(init=False, default=None)

    def resume(self, excess_ns: int) -> None:
        """The next frame is known to travel ``excess_ns`` beyond the link's lowest transit (a
        new session of a peer whose clock this side already knows: :meth:`Endpoint` measures
        it against the last session's lowest transit): anchor at that frame, with no warm-up."""
        self._resume_excess_ns = max(0, excess_ns)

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
        if self.offset_ticks is None and self._resume_excess_ns is not None:
            self._warmup_min_ns = transit - self._resume_excess_ns
            self._resume_excess_ns = None
            self._anchor(next_tick)
        if self.offset_ticks is None:
            if self._first_arrival_ns is None:
                self._first_arrival_ns = now_ns
            if self._warmup_min_ns is None or transit < self._warmup_min_ns:
                self._warmup_min_ns = transit
            if now_ns - self._first_arrival_ns >= self.warmup_ns:
                self._anchor(next_tick)
        if self._window_min_ns is None or transit < self._window_min_ns:
            self._window_min_ns = transit
        return self.decoder.receive(frame)

    def _anchor(self, next_tick: int) -> None:
        """Fix the offset: the warm-up's lowest transit plus the margin, in whole ticks."""
        assert self._warmup_min_ns is not None
        self.offset_ticks = math.ceil((self._warmup_min_ns + self.margin_ns) / self.tick_ns)
        self._window_start = next_tick
        self.decoder.seek(max(0, next_tick - self.offset_ticks))

    def _track_drift(self, tick: int) -> None:
        if self._window_min_ns is None or tick - self._window_start < self.drift_window_ticks:
            return
        window_min, self._window_min_ns = self._window_min_ns, None
        self._window_start = tick
        self._windows += 1
        if self._smoothed_ns is None:
            self._smoothed_ns = float(window_min)
        else:
            self._smoothed_ns += DRIFT_SMOOTHING * (window_min - self._smoothed_ns)
        if self._base_transit_ns is None:
            if self._windows >= DRIFT_WARMUP_WINDOWS:
                self._base_transit_ns = self._smoothed_ns
            return
        drift = self._smoothed_ns - self._base_transit_ns
        if abs(drift) <= DRIFT_THRESHOLD_TICKS * self.tick_ns:
            self._suspect = 0
            return
        step = 1 if drift > 0 else -1
        if self._suspect != step:
            self._suspect = step  # confirm in the next window before slipping
            return
        self._suspect = 0
        assert self.offset_ticks is not None
        self.offset_ticks += step
        self._base_transit_ns += step * self.tick_ns
        self.slips += 1
        self._pending_slips.append(step)

    @property
    def buffering_ns(self) -> int | None:
        """The delay the buffer adds to the fastest frames: the playout offset minus the lowest
        transit (the margin, rounded up to a tick, as drift moves it); None before playout. The
        offset itself also holds the two hosts' timeline difference, which is no delay."""
        base = self._base_transit_ns if self._base_transit_ns is not None else self._warmup_min_ns
        if self.offset_ticks is None or base is None:
            return None
        return round(self.offset_ticks * self.tick_ns - base)

    def take_slips(self) -> Sequence[int]:
        """Slips made since the last call (+1 repeat, −1 skip)."""
        if not self._pending_slips:  # every tick asks: no new list
            return ()
        slips, self._pending_slips = self._pending_slips, []
        return slips

    def play(self, tick: int) -> R | None:
        """The wave for local ``tick``; None before playout has started."""
        if self.offset_ticks is None:
            if self._first_arrival_ns is None or self._t0_ns is None:
                return None
            if self._t0_ns + tick * self.tick_ns - self._first_arrival_ns < self.warmup_ns:
                return None
            self._anchor(tick)  # the warm-up ended between frames
        assert self.offset_ticks is not None
        self._track_drift(tick)
        sample = tick - self.offset_ticks
        if sample < 0:
            return None
        if sample < self.decoder.next_sample:
            return self.decoder.repeat()
        if sample > self.decoder.next_sample:
            self.decoder.seek(sample)
        return self.decoder.play()
