"""The two paths of the model-mediated link ``mm`` (DESIGN.md §10).

* **Command path** (operator → teleoperator): frames of ``(x, v)`` per channel, the HSI's
  position and velocity (:data:`COMMAND_WIDTH` values), sent whenever the byte budget allows
  (:mod:`hapnet.core.mm.budget`): the whole budget, so as often as the cap permits. The decoder
  extrapolates ``x + v·j·T`` for ``j`` samples after the frame, for at most
  :data:`EXTRAPOLATION_S`, then holds the position.
* **Reflection path** (teleoperator → operator): frames of ``(x̂_w, K̂, B̂)`` per channel
  (:data:`~hapnet.core.mm.estimator.MODEL_WIDTH`), sent when the estimate has moved from the
  model last sent by a perceptible step (:class:`Steps`; mode ``MODEL``), or, as a repeat of the
  last model (``REFRESH``), when :data:`REFRESH_S` passed without a frame, and always within the
  byte budget. The decoder holds the newest model.

Frames are framed like the event codecs' (first sample at any index, a frame plays until a newer
one starts). Neither path carries power variables, so no energy ledger applies: each frame's
``energy_in_j`` is 0 and the decoder spends nothing; passivity is each side's own
(:mod:`hapnet.core.mm.render`). A frame's channels whose mode is ``KEEP`` carry nothing new (a
batch of independent runs shares frames; each run keeps its own bucket).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hapnet.core.codecs.base import (
    DecoderStats,
    Emission,
    Frame,
    FrameMode,
    PlayResult,
    ReceiveOutcome,
    check_channels,
    check_sample_period,
)
from hapnet.core.energy import EnergyLedger, FloatArray
from hapnet.core.mm.budget import Budget, ByteBucket
from hapnet.core.mm.estimator import DAMPING, MODEL_WIDTH, STIFFNESS, WALL
from hapnet.errors import InputError

COMMAND_WIDTH = 2
"""Values per channel of a command sample: position (m), velocity (m/s)."""
EXTRAPOLATION_S = 0.1
"""The longest the command is extrapolated; then the position is held (velocity 0), so a link
gone quiet stops the robot where the hand last was heading, within 0.1 s of motion."""
REFRESH_S = 0.1
"""A model unchanged for 100 ms is sent again: a lost update is repaired within that, and the
operator's watchdog (250 ms by default) hears from the peer at least twice in its window."""


@dataclass(frozen=True, slots=True)
class Steps:
    """What counts as a perceptible change of the model: half of each just-noticeable
    difference hapnet's observer judges by (docs/perceive.md), so the operator's model never
    lags the estimate by a noticeable step, and never moves by one it could not notice."""

    compliance_fraction: float = 0.10
    """Half the compliance Weber fraction 0.20 (Jones & Hunter 1990 report 0.23 for stiffness)
    ..."""
    compliance_floor_m_per_n: float = 1e-3
    """... of at least the observer's rigid floor, 1 mm/N (hapnet's own,
    :mod:`hapnet.perceive.observer`; near the 0.8-1.0 N/mm Choi & Tan 2004 give as the least a
    rendering needs to feel hard), so a plate's estimate wandering between 60 and 130 kN/m
    (0.008-0.017 mm/N) is one rigid model, not an update a tick."""
    wall_m: float = 0.5e-3
    """Half of the 1 mm JND of a finger-span length near 10-20 mm (Durlach et al. 1989,
    *Manual discrimination and identification of length by the finger-span method*)."""
    damping_fraction: float = 0.17
    """Half the viscosity Weber fraction 0.34 (Jones & Hunter 1993) ..."""
    damping_floor_n_s_per_m: float = 2.5
    """... or half the observer's 5 N·s/m floor near zero."""

    def changed(self, model: FloatArray, sent: FloatArray) -> npt.NDArray[np.bool_]:
        """Per channel, whether ``model`` differs perceptibly from ``sent``."""
        k, k_sent = model[STIFFNESS], sent[STIFFNESS]
        appeared = (k > 0) != (k_sent > 0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            c, c_sent = 1.0 / k, 1.0 / k_sent
            softer = np.abs(c - c_sent) > self.compliance_fraction * np.maximum(
                c_sent, self.compliance_floor_m_per_n
            )
        moved = np.abs(model[WALL] - sent[WALL]) > self.wall_m
        b, b_sent = model[DAMPING], sent[DAMPING]
        damped = np.abs(b - b_sent) > np.maximum(
            self.damping_fraction * b_sent, self.damping_floor_n_s_per_m
        )
        known = (k > 0) & (k_sent > 0)
        result: npt.NDArray[np.bool_] = appeared | (known & (softer | moved | damped))
        return result


class MmEncoder:
    """The sending half of one ``mm`` path; ``push`` takes samples ``(n, width, *channels)``.

    ``independent``: each channel is its own run with its own bucket (``hapnet perceive``);
    otherwise the channels are one device's DoF and share each datagram and one bucket.
    """

    lead = 0

    def __init__(
        self,
        width: int,
        budget: Budget,
        channels: tuple[int, ...],
        ts_s: float,
        independent: bool = False,
        steps: Steps | None = None,
    ) -> None:
        self.width = width
        self.k = budget.k
        self.channels = check_channels(channels)
        self.ts_s = check_sample_period(ts_s)
        self.independent = independent
        self.steps = steps
        """None: the command path (send at every chance); else the reflection path's rule."""
        self.bucket = ByteBucket(budget, self.channels if independent else ())
        self.samples_in = 0
        self.energy_in_j: FloatArray = np.zeros(self.channels)
        self.energy_out_j: FloatArray = np.zeros(self.channels)
        """No power variables cross: both stay 0 (the endpoint's margin reads them)."""
        self.sent: FloatArray = np.zeros((width, *self.channels))
        self._sent_at = np.full(self.channels, -(10**9), dtype=np.int64)
        self._refresh_ticks = max(1, round(REFRESH_S / self.ts_s))

    def push(self, samples: npt.ArrayLike) -> list[Emission]:
        """Absorb ``(n, width, *channels)`` samples; the frames emitted, in order."""
        x = np.asarray(samples, dtype=np.float64)
        if x.shape[1:] != (self.width, *self.channels) or not np.all(np.isfinite(x)):
            raise InputError(
                f"mm samples have shape {x.shape}; expected (n, {self.width}, "
                f"{', '.join(map(str, self.channels))}), finite"
            )
        emissions = []
        for sample in x:
            frame = self._absorb(sample)
            if frame is not None:
                emissions.append(Emission(frame.first_sample, frame))
            self.samples_in += 1
        return emissions

    def step(self, sample: npt.ArrayLike) -> Frame | None:
        """Absorb one sample ``(width, *channels)``; the frame emitted, if any."""
        emissions = self.push(np.asarray(sample, dtype=np.float64)[np.newaxis])
        return emissions[0].frame if emissions else None

    def _absorb(self, sample: FloatArray) -> Frame | None:
        n = self.samples_in
        cost = self.bucket.refill(n)
        fits = self.bucket.can_send(cost) > 0
        if self.steps is None:
            wanted = np.ones(self.channels, dtype=np.bool_)
            changed = wanted
        else:
            changed = self.steps.changed(sample, self.sent)
            wanted = changed | (n - self._sent_at >= self._refresh_ticks)
        go = (
            (fits & wanted)
            if self.independent
            else np.broadcast_to(fits & wanted.any(), wanted.shape)
        )
        if not go.any():
            return None
        if self.steps is None:
            modes = np.full(self.channels, FrameMode.STATE, dtype=np.uint8)
            values = sample.copy()
        else:
            # Unchanged channels repeat what they last sent, so the operator's model moves
            # only by perceptible steps.
            values = np.where(changed, sample, self.sent)
            modes = np.where(changed, FrameMode.MODEL, FrameMode.REFRESH).astype(np.uint8)
        modes = np.where(go, modes, FrameMode.KEEP).astype(np.uint8)
        self.sent = np.where(go, values, self.sent)
        self._sent_at = np.where(go, n, self._sent_at)
        self.bucket.spend(cost, go.astype(np.float64) if self.independent else np.ones(()))
        return Frame(n, values, np.zeros(self.channels), modes)


def command_values(
    horizon_samples: int, ts_s: float
) -> Callable[[FloatArray, npt.NDArray[np.int64]], FloatArray]:
    """Reconstruction of a command frame ``j`` samples on: ``(x + v·min(j, H)·T, v or 0)``."""

    def reconstruct(values: FloatArray, offsets: npt.NDArray[np.int64]) -> FloatArray:
        j = np.minimum(offsets, horizon_samples).astype(np.float64)
        out = values.copy()
        out[0] = values[0] + values[1] * j * ts_s
        out[1] = np.where(offsets < horizon_samples, values[1], 0.0)
        return out

    return reconstruct


def model_values(values: FloatArray, offsets: npt.NDArray[np.int64]) -> FloatArray:
    """Reconstruction of a model frame: the model, held."""
    return values.copy()


class MmFrameStore:
    """What both mm decoders do with a frame before it plays (this module's on arrays,
    :class:`hapnet.core.mm.tick.TickMmDecoder` in floats): keep it for its sample, adopt it at
    once if it is late and newer, and refuse a duplicate, or one too far ahead or beyond the
    store. Subclasses say how a frame's values are adopted (``_adopt``)."""

    stats: DecoderStats
    next_sample: int
    max_samples_ahead: int
    max_frames: int
    _frames: dict[int, Frame]
    _seen: set[int]
    _seen_order: deque[int]

    def _sample_shape(self) -> tuple[int, ...]:
        raise NotImplementedError

    def _adopt(self, frame: Frame) -> None:
        raise NotImplementedError

    @property
    def frames_buffered(self) -> int:
        """Frames held for samples not yet played."""
        return len(self._frames)

    def receive(self, frame: Frame) -> ReceiveOutcome:
        """Take a decoded frame: stored for its sample, adopted at once if late and newer."""
        expected, shape = self._sample_shape(), frame.shapes[0]
        if shape != expected:
            raise InputError(f"mm frame of shape {shape}; expected {expected}")
        n = frame.first_sample
        if n in self._frames or n in self._seen:
            self.stats.frames_duplicate += 1
            return ReceiveOutcome.DUPLICATE
        self._seen.add(n)
        self._seen_order.append(n)
        if len(self._seen_order) > 1024:
            self._seen.discard(self._seen_order.popleft())
        if n < self.next_sample:
            self.stats.frames_late += 1
            self._adopt(frame)  # information, not energy: newer news is still news
            return ReceiveOutcome.LATE
        if n - self.next_sample > self.max_samples_ahead or len(self._frames) >= self.max_frames:
            self.stats.frames_too_early += 1
            return ReceiveOutcome.TOO_EARLY
        self._frames[n] = frame
        self.stats.frames_stored += 1
        return ReceiveOutcome.STORED

    def seek(self, sample: int) -> None:
        """Continue from ``sample``; frames for skipped samples are adopted in order."""
        if sample < 0:
            raise InputError(f"cannot seek to sample {sample}")
        for n in sorted(i for i in self._frames if i < sample):
            self._adopt(self._frames.pop(n))
        self.next_sample = sample


@dataclass(slots=True)
class MmDecoder(MmFrameStore):
    """The receiving half of an ``mm`` path, with the interface the jitter buffer drives
    (``receive``, ``seek``, ``play``, ``repeat``). Output per sample: ``(width, *channels)``,
    zeros before the first frame (no wall; a command the robot never acts on, since the
    teleoperator is safe until its first command frame).
    """

    width: int
    channels: tuple[int, ...]
    ts_s: float
    command: bool
    max_samples_ahead: int = 4096
    max_frames: int = 256
    ledger: EnergyLedger = field(init=False)
    stats: DecoderStats = field(init=False)
    next_sample: int = field(init=False, default=0)
    _frames: dict[int, Frame] = field(init=False)
    _values: FloatArray = field(init=False)
    _first: npt.NDArray[np.int64] = field(init=False)
    _seen: set[int] = field(init=False)
    """First samples of the last 1,024 frames received (duplicates), with their order."""
    _seen_order: deque[int] = field(init=False)
    _last: FloatArray = field(init=False)
    _reconstruct: Callable[[FloatArray, npt.NDArray[np.int64]], FloatArray] = field(init=False)

    def __post_init__(self) -> None:
        self.channels = check_channels(self.channels)
        self.ts_s = check_sample_period(self.ts_s)
        self.ledger = EnergyLedger.empty(self.channels)
        """Never granted, never spent: no power variables on this path."""
        self.stats = DecoderStats()
        self._frames = {}
        self._values = np.zeros((self.width, *self.channels))
        self._first = np.full(self.channels, -1, dtype=np.int64)
        self._seen = set()
        self._seen_order = deque()
        self._last = np.zeros((self.width, *self.channels))
        horizon = round(EXTRAPOLATION_S / self.ts_s)
        self._reconstruct = command_values(horizon, self.ts_s) if self.command else model_values

    def _sample_shape(self) -> tuple[int, ...]:
        return (self.width, *self.channels)

    def _adopt(self, frame: Frame) -> None:
        """Channels the frame carries (not ``KEEP``) that it is newer for take its values."""
        take = (frame.modes != FrameMode.KEEP) & (frame.first_sample > self._first)
        if take.any():
            self._values = np.where(take, frame.values, self._values)
            self._first = np.where(take, frame.first_sample, self._first)

    def play(self, count: int = 1) -> PlayResult:
        """The next ``count`` samples, shape ``(count, width, *channels)``."""
        out = np.empty((count, self.width, *self.channels))
        held = np.zeros(count, dtype=np.bool_)
        for i in range(count):
            n = self.next_sample
            frame = self._frames.pop(n, None)
            if frame is not None:
                self._adopt(frame)
            known = self._first >= 0
            if not known.any():
                held[i] = True
                out[i] = 0.0
            else:
                offsets = np.where(known, n - self._first, 0)
                out[i] = np.where(known, self._reconstruct(self._values, offsets), 0.0)
                if frame is None:
                    self.stats.samples_extrapolated += 1
            self.next_sample = n + 1
        self._last = out[-1].copy()
        self.stats.samples_played += count
        self.stats.samples_held += int(held.sum())
        return PlayResult(out, np.zeros(out.shape, dtype=np.bool_), held)

    def repeat(self) -> PlayResult:
        """The last output once more without advancing (a backward slip)."""
        self.stats.samples_held += 1
        return PlayResult(
            self._last[np.newaxis].copy(),
            np.zeros((1, self.width, *self.channels), dtype=np.bool_),
            np.ones(1, dtype=np.bool_),
        )


PATHS = ("command", "reflection")


def mm_width(path: str) -> int:
    """Values per channel on ``path``: 2 on the command path, 3 on the reflection path."""
    if path not in PATHS:
        raise ValueError(f"mm path {path!r}: one of {', '.join(PATHS)}")
    return COMMAND_WIDTH if path == "command" else MODEL_WIDTH


def make_encoder(
    path: str, budget: Budget, channels: tuple[int, ...], ts_s: float, independent: bool = False
) -> MmEncoder:
    """The encoder of ``path`` under ``budget`` (``hapnet.wire.mm_budget`` sizes it)."""
    steps = None if path == "command" else Steps()
    return MmEncoder(mm_width(path), budget, channels, ts_s, independent, steps)
