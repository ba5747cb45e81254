"""The per-tick kernel in Python floats: one side's codec, ledger and wave filter at 1 kHz.

A daemon's tick (and ``hapnet.Link.step()``) handles one sample of ``dof`` channels, mostly one.
On arrays that is ~30 numpy calls on one-element arrays, each costing more than the arithmetic it
does; here the same arithmetic runs on a list of floats per path. Frames go out and come in as
floats too (:meth:`Frame.of_floats <hapnet.core.codecs.Frame.of_floats>`): numpy appears only
where a reader asks a frame for its arrays (the log, a batch path).

The batch paths (``hapnet.core.offline``, the simulator's trials, ``perceive``, ``replay
--recode``) keep the arrays of :mod:`hapnet.core.codecs` and :mod:`hapnet.core.energy`. The two
are one arithmetic: every float operation here is the operation numpy performs there, in the
same order (IEEE-754 double either way), so the kernel's frames, output and ledger equal the
array path's to the bit (``tests/core/test_tick.py`` holds them equal under hypothesis). Codecs
without a float encoder here (the deadband, the event codecs) run their array encoder and
decoder behind the same interface (:class:`ArrayEncoder`, :class:`ArrayDecoder`); mm's kernel
in floats is :mod:`hapnet.core.mm.tick`.

Energy conventions are :mod:`hapnet.core.energy`'s (DESIGN.md §3): one sample of wave ``x``
carries ``(Ts·x)·x`` J, and every sum is formed sample by sample, left to right.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from hapnet.core.codecs.base import (
    MAX_ABS_WAVE,
    CodecSpec,
    Decoder,
    DecoderStats,
    Encoder,
    Frame,
    FrameMode,
    HoldPolicy,
    PlayResult,
    ReceiveOutcome,
    check_ratio,
    check_sample_period,
    check_samples,
    hold_values,
)
from hapnet.core.energy import MAX_SHRINK_STEPS, EnergyLedger, FloatArray
from hapnet.errors import ConfigError, InputError

Floats = list[float]


def repeat_add(start_j: float, step_j: float, count: int) -> float:
    """``start + step + step + …`` (``count`` additions, left to right):
    :func:`hapnet.core.energy.repeat_add` for one channel."""
    total = start_j
    for _ in range(count):
        total = total + step_j
    return total


def fit_hold(
    value: float, spent_j: float, limit_j: float, count: int, ts_s: float
) -> tuple[float, float]:
    """The largest-magnitude value, with ``value``'s sign and no larger, that plays ``count``
    samples without ``spent`` exceeding ``limit`` (criterion 15 in the decoder's arithmetic):
    :func:`hapnet.core.energy.fit_hold` for one channel. Returns ``(p, spent_after)``."""
    if spent_j > limit_j:
        raise AssertionError("ledger invariant broken: spent energy above its limit")
    p = value
    after = repeat_add(spent_j, (ts_s * p) * p, count)
    if not after > limit_j:
        return p, after
    exact = math.sqrt(max(limit_j - spent_j, 0.0) / (count * ts_s))
    p = math.copysign(min(abs(p), exact), p)  # eDS's active passivation, eq. (20)
    for step in range(MAX_SHRINK_STEPS):
        after = repeat_add(spent_j, (ts_s * p) * p, count)
        if not after > limit_j:
            return p, after
        p = p * (1.0 - 2.0 ** (step - 52))
    return 0.0, repeat_add(spent_j, 0.0, count)


def _checked(wave: Floats | FloatArray, dof: int) -> Floats:
    """``wave`` (shape ``(dof,)``) as floats, with :func:`check_samples`'s refusals."""
    values: Floats = wave.tolist() if isinstance(wave, np.ndarray) else [float(v) for v in wave]
    if len(values) == dof:
        for v in values:  # a loop, not all() over a generator: half the cost at one DoF
            if not abs(v) <= MAX_ABS_WAVE:  # NaN too
                break
        else:
            return values
    check_samples(np.asarray(wave, dtype=np.float64), (dof,))  # raises InputError, the detail
    raise InputError(f"a tick's wave has {len(values)} channels; expected {dof}")


class TickEncoder(Protocol):
    """What an endpoint's outgoing path steps once per tick."""

    @property
    def k(self) -> int:
        """Samples per frame."""
        ...

    @property
    def samples_in(self) -> int:
        """Samples absorbed so far."""
        ...

    @property
    def energy_in_j(self) -> Floats:
        """``E_in`` per channel: what the device put in."""
        ...

    @property
    def energy_out_j(self) -> Floats:
        """The mirror of the peer decoder's output energy per channel (criterion 15)."""
        ...

    @property
    def margin_rises_between_frames(self) -> bool:
        """Whether ``E_out`` moves only when a frame is emitted, so ``E_in − E_out`` can only
        rise between frames (what lets the endpoint take its lowest at frames only)."""
        ...

    def step(self, wave: Floats | FloatArray) -> Frame | None:
        """Absorb one sample; return the frame emitted, if any."""
        ...

    def run(self, waves: FloatArray) -> list[Frame]:
        """Absorb ``waves.shape[0]`` samples (a skip); return the frames emitted, in order."""
        ...


class _FloatEncoder:
    """The state every float encoder keeps: ``E_in`` and the ``E_out`` mirror per channel."""

    lead = 1
    margin_rises_between_frames = True
    """``E_out`` moves only in :meth:`_hold` (or raw's copy), when a frame is sent."""

    def __init__(self, k: int, channels: tuple[int, ...], ts_s: float) -> None:
        if len(channels) != 1:
            raise ConfigError("dof", channels, "one channel dimension (dof,) on the tick path")
        self.k = check_ratio(k)
        self.dof = int(channels[0])
        self.ts_s = check_sample_period(ts_s)
        self.samples_in = 0
        self.energy_in_j: Floats = [0.0] * self.dof
        self.energy_out_j: Floats = [0.0] * self.dof

    def _take(self, wave: Floats | FloatArray) -> Floats:
        """Check the sample and add its energy to ``E_in`` (``Encoder.push``'s sum)."""
        x = _checked(wave, self.dof)
        ts = self.ts_s
        self.energy_in_j = [e + (ts * v) * v for e, v in zip(self.energy_in_j, x, strict=True)]
        return x

    def step(self, wave: Floats | FloatArray) -> Frame | None:
        """Absorb one sample; return the frame emitted, if any."""
        raise NotImplementedError

    def run(self, waves: FloatArray) -> list[Frame]:
        """Absorb each row of ``waves`` in turn; the frames emitted, in order."""
        frames = []
        for row in np.asarray(waves, dtype=np.float64):
            frame = self.step(row)
            if frame is not None:
                frames.append(frame)
        return frames

    def _hold(self, values: Floats) -> Floats:
        """Fit each channel's value to criterion (15) over the next ``k`` samples."""
        held = []
        for i, value in enumerate(values):
            p, self.energy_out_j[i] = fit_hold(
                value, self.energy_out_j[i], self.energy_in_j[i], self.k, self.ts_s
            )
            held.append(p)
        return held

    def _frame(self, first_sample: int, values: Floats, modes: Sequence[int]) -> Frame:
        """The frame to send, in floats (:meth:`Frame.of_floats`: no arrays unless a reader
        asks for them)."""
        return Frame.of_floats(first_sample, tuple(values), tuple(self.energy_in_j), bytes(modes))


class RawTick(_FloatEncoder):
    """raw (:class:`~hapnet.core.codecs.raw.RawEncoder`): every sample in its own frame."""

    lead = 0

    def __init__(self, k: int, channels: tuple[int, ...], ts_s: float) -> None:
        super().__init__(k, channels, ts_s)
        if self.k != 1:
            raise ConfigError("k", k, "1 for the raw codec (it sends every sample)")
        self._modes = [int(FrameMode.SAMPLE)] * self.dof

    def step(self, wave: Floats | FloatArray) -> Frame | None:
        x = self._take(wave)
        self.energy_out_j = list(self.energy_in_j)  # the decoder spends exactly what came in
        frame = self._frame(self.samples_in, x, self._modes)
        self.samples_in += 1
        return frame


class IdsTick(_FloatEncoder):
    """iDS (:class:`~hapnet.core.codecs.ids.IdsEncoder`): each frame's mean, eq. (18)."""

    def __init__(self, k: int, channels: tuple[int, ...], ts_s: float) -> None:
        super().__init__(k, channels, ts_s)
        self._sum: Floats = [0.0] * self.dof

    def step(self, wave: Floats | FloatArray) -> Frame | None:
        x = self._take(wave)
        self._sum = [s + v for s, v in zip(self._sum, x, strict=True)]
        step = self.samples_in
        self.samples_in += 1
        if (step + 1) % self.k:
            return None
        held = self._hold([s / self.k for s in self._sum])
        self._sum = [0.0] * self.dof
        return self._frame(step + 1, held, [int(FrameMode.MEAN)] * self.dof)


class EdsTick(_FloatEncoder):
    """eDS (:class:`~hapnet.core.codecs.eds.EdsEncoder`): the last sample, or its passivated
    value, eq. (20)."""

    def step(self, wave: Floats | FloatArray) -> Frame | None:
        x = self._take(wave)
        step = self.samples_in
        self.samples_in += 1
        if (step + 1) % self.k:
            return None
        held = self._hold(x)
        modes = [
            int(FrameMode.ELS if p == v else FrameMode.PASSIVATED)
            for p, v in zip(held, x, strict=True)
        ]
        return self._frame(step + 1, held, modes)


FLOAT_ENCODERS: dict[str, Callable[[int, tuple[int, ...], float], _FloatEncoder]] = {
    "raw": RawTick,
    "ids": IdsTick,
    "eds": EdsTick,
}
"""The codecs whose tick runs in floats; the others run their array encoder."""


class ArrayEncoder:
    """An array encoder (deadband, event codecs) behind :class:`TickEncoder`."""

    margin_rises_between_frames = False
    """Not claimed for every codec behind it: the endpoint takes its margin every tick."""

    def __init__(self, encoder: Encoder) -> None:
        self.encoder = encoder

    @property
    def k(self) -> int:
        return self.encoder.k

    @property
    def samples_in(self) -> int:
        return self.encoder.samples_in

    @property
    def energy_in_j(self) -> Floats:
        return list(self.encoder.energy_in_j.tolist())

    @property
    def energy_out_j(self) -> Floats:
        return list(self.encoder.energy_out_j.tolist())

    def step(self, wave: Floats | FloatArray) -> Frame | None:
        emissions = self.encoder.push(np.asarray(wave)[np.newaxis])
        return emissions[0].frame if emissions else None

    def run(self, waves: FloatArray) -> list[Frame]:
        return [emission.frame for emission in self.encoder.push(waves)]


class TickPlay(NamedTuple):
    """What one sample's playout gave: the wave, how many channels the ledger cut, whether no
    frame covered it (a tuple: built every tick, and a frozen dataclass costs 1.4 µs here)."""

    values: Floats
    """The wave per channel (an mm path's sample: its ``width`` rows of ``dof`` in turn)."""
    enforced: int
    """Channels the ledger scaled down this sample."""
    held: bool


class TickLedger:
    """:class:`~hapnet.core.energy.EnergyLedger` in floats: ``credit`` is the largest claimed
    ``E_in``, ``debit`` what was played, and ``debit ≤ credit`` always."""

    def __init__(self, dof: int) -> None:
        self.credit_j: Floats = [0.0] * dof
        self.debit_j: Floats = [0.0] * dof

    @property
    def available_j(self) -> Floats:
        """Energy that may still be played per channel (``credit − debit ≥ 0``)."""
        return [c - d for c, d in zip(self.credit_j, self.debit_j, strict=True)]

    def grant(self, energy_in_j: Sequence[float]) -> None:
        """Raise the credit to a claimed cumulative energy (a max, never a sum)."""
        self.credit_j = [e if e > c else c for c, e in zip(self.credit_j, energy_in_j, strict=True)]

    def spend(self, values: Floats, ts_s: float) -> tuple[Floats, int]:
        """Play one sample: ``(allowed, channels enforced)``; a value the credit does not cover
        is scaled down, keeping its sign (:func:`fit_hold` with ``count = 1``)."""
        allowed: Floats = []
        enforced = 0
        for i, value in enumerate(values):
            debit, credit = self.debit_j[i], self.credit_j[i]
            after = debit + (ts_s * value) * value
            if after > credit:
                fitted, after = fit_hold(value, debit, credit, 1, ts_s)
                enforced += fitted != value
                value = fitted
            self.debit_j[i] = after
            allowed.append(value)
        return allowed, enforced


class HoldDecoder:
    """:class:`~hapnet.core.codecs.Decoder` for the one-value codecs (raw, iDS, eDS) in floats:
    the same frame store, hold policy and ledger, one sample per call, as a jitter buffer plays."""

    def __init__(
        self,
        k: int,
        dof: int,
        ts_s: float,
        policy: HoldPolicy = HoldPolicy.HOLD,
        max_frames_ahead: int = 256,
    ) -> None:
        self.k = check_ratio(k)
        self.dof = dof
        self.ts_s = check_sample_period(ts_s)
        self.policy = policy
        self.max_frames_ahead = max_frames_ahead
        self.ledger = TickLedger(dof)
        self.stats = DecoderStats()
        self.next_sample = 0
        self._frames: dict[int, Floats] = {}
        self._last: Floats = [0.0] * dof

    @property
    def frames_buffered(self) -> int:
        """Frames held for samples not yet played."""
        return len(self._frames)

    def receive(self, frame: Frame) -> ReceiveOutcome:
        """Take an authenticated frame (:meth:`Decoder.receive`'s rules)."""
        energy = frame.energy_floats()
        if frame.first_sample % self.k != 0 or len(energy) != self.dof:
            raise InputError(
                f"frame at sample {frame.first_sample} with energy shape "
                f"{frame.energy_in_j.shape} does not fit k={self.k}, channels={(self.dof,)}"
            )
        self.ledger.grant(energy)
        index = frame.first_sample // self.k
        if index in self._frames:
            self.stats.frames_duplicate += 1
            return ReceiveOutcome.DUPLICATE
        if frame.first_sample < self.next_sample:
            self.stats.frames_late += 1
            if (index + 1) * self.k > self.next_sample:
                self._frames[index] = list(frame.flat_values()[: self.dof])
            return ReceiveOutcome.LATE
        if index > self.next_sample // self.k + self.max_frames_ahead:
            self.stats.frames_too_early += 1
            return ReceiveOutcome.TOO_EARLY
        self._frames[index] = list(frame.flat_values()[: self.dof])
        self.stats.frames_stored += 1
        return ReceiveOutcome.STORED

    def seek(self, sample: int) -> None:
        """Continue from sender sample ``sample``; frames wholly before it are dropped."""
        if sample < 0:
            raise InputError(f"cannot seek to sample {sample}")
        self.next_sample = sample
        for index in [i for i in self._frames if (i + 1) * self.k <= sample]:
            del self._frames[index]

    def repeat(self) -> TickPlay:
        """Play the held value once more without advancing (a backward slip)."""
        allowed, enforced = self.ledger.spend(list(self._last), self.ts_s)
        self.stats.samples_held += 1
        self.stats.samples_enforced += enforced > 0
        return TickPlay(allowed, enforced, True)

    def play(self) -> TickPlay:
        """Play the next sample of the sender's timeline."""
        n = self.next_sample
        index = n // self.k
        values = self._frames.get(index)
        held = values is None
        if values is not None:
            self._last = values
        else:
            values = self._last if self.policy is HoldPolicy.HOLD else [0.0] * self.dof
            self.stats.samples_held += 1
        allowed, enforced = self.ledger.spend(values, self.ts_s)
        self.next_sample = n + 1
        if self.next_sample % self.k == 0:
            self._frames.pop(index, None)
        self.stats.samples_played += 1
        self.stats.samples_enforced += enforced > 0
        return TickPlay(allowed, enforced, held)


@dataclass(frozen=True, slots=True)
class _LedgerView:
    """An array ledger read as floats (what an endpoint reads of :class:`TickLedger`)."""

    ledger: EnergyLedger

    @property
    def credit_j(self) -> Floats:
        return list(self.ledger.credit_j.tolist())

    @property
    def debit_j(self) -> Floats:
        return list(self.ledger.debit_j.tolist())

    @property
    def available_j(self) -> Floats:
        return list(self.ledger.available_j.tolist())


class ArrayDecoder:
    """An array decoder (deadband, event codecs) behind :class:`HoldDecoder`'s interface."""

    def __init__(self, decoder: Decoder) -> None:
        self.decoder = decoder

    @property
    def ledger(self) -> _LedgerView:
        return _LedgerView(self.decoder.ledger)

    @property
    def stats(self) -> DecoderStats:
        return self.decoder.stats

    @property
    def next_sample(self) -> int:
        return self.decoder.next_sample

    @property
    def frames_buffered(self) -> int:
        return self.decoder.frames_buffered

    def receive(self, frame: Frame) -> ReceiveOutcome:
        return self.decoder.receive(frame)

    def seek(self, sample: int) -> None:
        self.decoder.seek(sample)

    def repeat(self) -> TickPlay:
        return self._tick(self.decoder.repeat())

    def play(self) -> TickPlay:
        return self._tick(self.decoder.play(1))

    @staticmethod
    def _tick(result: PlayResult) -> TickPlay:
        values = result.values[0]
        enforced = int(np.count_nonzero(result.enforced[0]))
        return TickPlay(values.tolist(), enforced, bool(result.held[0]))


def tick_encoder(spec: CodecSpec, k: int, dof: int, ts_s: float) -> TickEncoder:
    """The outgoing path's encoder for a frame codec: in floats where :data:`FLOAT_ENCODERS`
    has it, else the codec's array encoder."""
    make = FLOAT_ENCODERS.get(spec.name)
    if make is not None:
        return make(k, (dof,), ts_s)
    return ArrayEncoder(spec.make_encoder(k, (dof,), ts_s))


def tick_decoder(
    spec: CodecSpec, k: int, dof: int, ts_s: float, policy: HoldPolicy
) -> HoldDecoder | ArrayDecoder:
    """The incoming path's decoder for a frame codec: :class:`HoldDecoder` for the one-value
    codecs, whose frames hold one value for ``k`` samples, else the codec's array decoder."""
    if spec.decoder_factory is None and not spec.event and spec.reconstruct is hold_values:
        return HoldDecoder(k, dof, ts_s, policy)
    return ArrayDecoder(spec.make_decoder(k, (dof,), ts_s, policy))
