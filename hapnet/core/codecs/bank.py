"""A bank of independent event codecs: one ``db``, ``dbp``, ``edsev`` or ``edslin`` per channel,
in arrays.

An event codec decides *when* to send from all of its channels together: one DoF departing from
its extrapolation sends a frame for every DoF, as one packet must. That is right for the DoF of
one device and wrong for ``hapnet perceive``, whose channels are independent stimuli (one per
trial): there, one trial's event would send a frame for all 360, and each trial's codec would
run at the batch's rate, not its own. A bank runs each channel as its own codec, with its own
token bucket, trigger, horizon and ledger, over numpy arrays (one pass per sample for all the
channels, not one Python codec per channel), and holds each channel to the bit of the streaming
codec run on that channel alone (``tests/core/test_bank.py``).

What goes on the link is one :class:`BankFrame` per step at most: the frames that the channels
which sent at that step would each have sent, all starting at the same sample (a frame's
start is its sending step plus the codec's lead, the same for every channel), with a mask of
which channels sent. :class:`BankDecoder` takes them as each channel's own decoder would take its
own frame; it has the interface of :class:`~hapnet.core.codecs.base.Decoder` that the jitter
buffer uses, so the simulator's receive core runs unchanged in front of it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from hapnet.core.codecs.base import (
    DecoderStats,
    Emission,
    Encoder,
    Frame,
    FrameMode,
    HoldPolicy,
    PlayResult,
    ReceiveOutcome,
)
from hapnet.core.codecs.event import (
    BURST,
    DEADBAND_FLOOR,
    KEEPALIVE_SAMPLES,
    TRIGGER_FLOOR,
    TRIGGER_FRACTION,
    band_edge,
    horizon,
)
from hapnet.core.energy import EnergyLedger, FloatArray, fit_hold
from hapnet.errors import ConfigError

BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]
NONE = 255
"""No mode: the channel does not send at this step."""


class BankFrame(Frame):
    """The frames the channels in ``sent`` sent at one step (values elsewhere are 0 and claim
    no energy)."""

    __slots__ = ("_sent",)

    def __init__(
        self,
        first_sample: int,
        values: FloatArray,
        energy_in_j: FloatArray,
        modes: npt.NDArray[np.uint8],
        sent: BoolArray,
    ) -> None:
        super().__init__(first_sample, values, energy_in_j, modes)
        self._sent = sent

    @property
    def sent(self) -> BoolArray:
        """Which channels sent at this step."""
        return self._sent

    def __reduce__(self) -> tuple[object, ...]:
        state = (self.first_sample, self.values, self.energy_in_j, self.modes, self.sent)
        return (BankFrame, state)


def predict(
    first: IntArray, values: FloatArray, sample: int, linear_horizon: int | None
) -> FloatArray:
    """What each channel's frame (starting at ``first``, ``-1``: none) reconstructs at
    ``sample``: its value held, or ``v + s·min(j, H − 1)`` for the linear codec; 0 without one."""
    if linear_horizon is None:
        held: FloatArray = np.where(first >= 0, values[0], 0.0)
        return held
    j = np.minimum(sample - first, linear_horizon - 1).astype(np.float64)
    result: FloatArray = np.where(first >= 0, values[0] + values[1] * j, 0.0)
    return result


class BankDecoder:
    """One event decoder per channel: a frame plays, on the channels that sent it, until the
    next one does; each channel's ledger is its own (:class:`~hapnet.core.codecs.base.Decoder`
    with ``event=True``, channel by channel)."""

    def __init__(
        self,
        channels: tuple[int, ...],
        ts_s: float,
        values_per_frame: int = 1,
        linear_horizon: int | None = None,
        policy: HoldPolicy = HoldPolicy.HOLD,
        max_frames_ahead: int = 256,
    ) -> None:
        if len(channels) != 1:
            raise ConfigError("channels", channels, "one dimension for a bank of codecs")
        self.k = 1
        self.channels = channels
        self.ts_s = ts_s
        self.policy = policy
        self.linear_horizon = linear_horizon
        self.max_frames_ahead = max_frames_ahead
        self.ledger = EnergyLedger.empty(channels)
        self.stats = DecoderStats()
        self.next_sample = 0
        self._frames: dict[int, BankFrame] = {}
        self._last: FloatArray = np.zeros(channels)
        self.anchor_first: IntArray = np.full(channels, -1, dtype=np.int64)
        self.anchor_values: FloatArray = np.zeros((values_per_frame, *channels))

    def prediction(self, sample: int) -> FloatArray:
        """What each channel's anchor reconstructs at ``sample`` (0 without one)."""
        return predict(self.anchor_first, self.anchor_values, sample, self.linear_horizon)

    def receive(self, frame: Frame) -> ReceiveOutcome:
        """Take a bank frame from the network."""
        assert isinstance(frame, BankFrame)
        self.ledger.grant(frame.energy_in_j)
        index = frame.first_sample
        if index in self._frames:
            self.stats.frames_duplicate += 1
            return ReceiveOutcome.DUPLICATE
        if index < self.next_sample:
            self.stats.frames_late += 1
            self._adopt(frame)  # an event frame covers every sample until the next one
            return ReceiveOutcome.LATE
        if index > self.next_sample + self.max_frames_ahead:
            self.stats.frames_too_early += 1
            return ReceiveOutcome.TOO_EARLY
        self._frames[index] = frame
        self.stats.frames_stored += 1
        return ReceiveOutcome.STORED

    @property
    def frames_buffered(self) -> int:
        """Frames held for samples not yet played."""
        return len(self._frames)

    def _adopt(self, frame: BankFrame) -> None:
        newer = frame.sent & (frame.first_sample > self.anchor_first)
        self.anchor_first = np.where(newer, frame.first_sample, self.anchor_first)
        self.anchor_values = np.where(newer, frame.values, self.anchor_values)

    def seek(self, sample: int) -> None:
        """Continue from ``sample``; frames that start before it become anchors."""
        self.next_sample = sample
        for index in sorted(i for i in self._frames if i < sample):
            self._adopt(self._frames.pop(index))

    def play(self, count: int = 1) -> PlayResult:
        """Output the next sample (``count`` must be 1: the simulator plays one per tick)."""
        if count != 1:
            raise ConfigError("count", count, "1 (a bank plays one sample per tick)")
        n = self.next_sample
        frame = self._frames.pop(n, None)
        if frame is not None:
            self._adopt(frame)
        anchored = self.anchor_first >= 0
        fill = self._last if self.policy is HoldPolicy.HOLD else np.zeros(self.channels)
        candidate = np.where(anchored, self.prediction(n), fill)
        self._last = np.where(anchored, candidate, self._last)
        allowed, clipped = self.ledger.spend_run(candidate[np.newaxis], self.ts_s)
        self.next_sample = n + 1
        held = not bool(anchored.any())
        self.stats.samples_played += 1
        self.stats.samples_held += int(held)
        self.stats.samples_enforced += int(clipped.any())
        return PlayResult(allowed, clipped, np.array([held]))

    def repeat(self) -> PlayResult:
        """Play the held value once more without advancing (a backward slip)."""
        allowed, clipped = self.ledger.spend_run(self._last[np.newaxis].copy(), self.ts_s)
        self.stats.samples_held += 1
        self.stats.samples_enforced += int(clipped.any())
        return PlayResult(allowed, clipped, np.ones(1, dtype=np.bool_))


class BankEncoder(Encoder):
    """``edsev`` (``linear`` False) or ``edslin`` per channel: each channel its own token bucket,
    trigger, horizon, plan and replica decoder (:class:`hapnet.core.codecs.event.TriggeredEncoder`
    channel by channel)."""

    lead = 1

    def __init__(
        self, k: int, channels: tuple[int, ...], ts_s: float, linear: bool = False
    ) -> None:
        super().__init__(k, channels, ts_s)
        self.linear = linear
        self.horizon = horizon(self.k)
        self.rate = 1.0 / self.k
        self.tokens: FloatArray = np.full(self.channels, float(BURST))
        self.replica = BankDecoder(
            self.channels, ts_s, 2 if linear else 1, self.horizon if linear else None
        )
        self._recent: FloatArray = np.zeros((0, *self.channels))
        # Each channel's last frame sent (the replica adopts it only when it starts playing).
        self._first: IntArray = np.full(self.channels, -1, dtype=np.int64)
        self._values: FloatArray = np.zeros((2 if linear else 1, *self.channels))

    def _prediction(self, sample: int) -> FloatArray:
        return predict(self._first, self._values, sample, self.horizon if self.linear else None)

    def _trigger(self, n: int, sample: FloatArray) -> npt.NDArray[np.uint8]:
        """Per channel, why a frame should start at ``n + 1`` (:data:`NONE`: it should not)."""
        replica = self.replica
        now = self._prediction(n)
        then = self._prediction(n + 1)
        departed = np.abs(sample - now) > np.maximum(
            TRIGGER_FRACTION * np.abs(sample), TRIGGER_FLOOR
        )
        after_n = replica.ledger.available_j - self.ts_s * now * now
        unpaid = self.ts_s * then * then > after_n
        fresh = self._first < 0
        event = fresh | departed | unpaid
        due = n + 1 - self._first >= self.horizon
        mode = np.where(event, FrameMode.EVENT, np.where(due, FrameMode.HORIZON, NONE))
        return mode.astype(np.uint8)

    def _guaranteed_samples(self) -> IntArray:
        missing = np.maximum(0.0, 1.0 - self.tokens)
        until = 1 + np.ceil(missing / self.rate - 1e-9).astype(np.int64)
        return np.minimum(self.horizon, np.maximum(self.k, until))

    def _slope(self, sample: FloatArray) -> FloatArray:
        window = np.concatenate([self._recent, sample[np.newaxis]])
        m = window.shape[0]
        if m < 2:
            return np.zeros(self.channels)
        t = (np.arange(m, dtype=np.float64) - (m - 1) / 2.0).reshape(-1, 1)
        result: FloatArray = np.add.accumulate(t * window, axis=0)[-1] / np.sum(t * t)
        return result

    def _plan(
        self, sample: FloatArray, counts: IntArray, who: npt.NDArray[np.intp]
    ) -> tuple[FloatArray, BoolArray]:
        """Values (``(values per frame, len(who))``) and cuts of the channels ``who`` sending."""
        ledger = self.replica.ledger
        x = sample[who]
        if not self.linear:
            value, _ = fit_hold(x, ledger.debit_j[who], ledger.credit_j[who], counts, self.ts_s)
            return value[np.newaxis], value != x
        slope = self._slope(sample)[who]
        start = x + slope
        longest = int(counts.max())
        j = np.minimum(np.arange(longest), self.horizon - 1).astype(np.float64).reshape(-1, 1)
        planned = start + slope * j
        sums = np.add.accumulate(planned * planned, axis=0)
        energy = self.ts_s * sums[counts - 1, np.arange(who.size)]
        available = ledger.available_j[who]
        over = energy > available
        ratio = np.sqrt(available / np.where(over, energy, 1.0)) * (1.0 - 1e-12)
        scale = np.where(over, ratio, 1.0)
        return np.stack([start * scale, slope * scale]), over

    def _remember(self, sample: FloatArray) -> None:
        keep = self.k - 1
        recent = np.concatenate([self._recent, sample[np.newaxis]])
        self._recent = recent[-keep:] if keep else recent[:0]

    def _absorb(self, x: FloatArray, energies_j: FloatArray) -> list[Emission]:
        emissions = []
        for i in range(x.shape[0]):
            n = self.samples_in + i
            self.tokens = np.minimum(float(BURST), self.tokens + self.rate)
            mode = self._trigger(n, x[i])
            send = (mode != NONE) & (self.tokens >= 1.0)
            self.tokens = np.where(send, self.tokens - 1.0, self.tokens)
            if send.any():
                claims = np.where(send, energies_j[i], 0.0)
                self.replica.ledger.grant(claims)
                self.replica.play(1)
                who = np.flatnonzero(send)
                values, cut = self._plan(x[i], self._guaranteed_samples()[who], who)
                full = np.zeros((values.shape[0], *self.channels))
                full[:, who] = values
                modes = np.full(self.channels, NONE, dtype=np.uint8)
                modes[who] = np.where(cut, FrameMode.PASSIVATED, mode[who])
                frame = BankFrame(n + 1, full, claims, modes, send)
                self.replica.receive(frame)
                self._first = np.where(send, n + 1, self._first)
                self._values = np.where(send, full, self._values)
                emissions.append(Emission(n, frame))
            else:
                self.replica.play(1)
            if self.linear:
                self._remember(x[i])
        self.energy_out_j = self.replica.ledger.debit_j.copy()
        return emissions


class DeadbandBankEncoder(Encoder):
    """``db`` per channel (:class:`hapnet.core.codecs.event.DeadbandEncoder` channel by
    channel): each channel sends when it leaves its own deadband, or its keep-alive is due.
    :class:`PassiveDeadbandBankEncoder` changes what is held and when the ledger calls for a
    frame (:meth:`_hold_values`, :meth:`_unpaid`)."""

    lead = 0

    def __init__(self, k: int, channels: tuple[int, ...], ts_s: float) -> None:
        super().__init__(k, channels, ts_s)
        self.fraction = self.k / 100.0
        self._sent: FloatArray = np.zeros(self.channels)
        self._held: FloatArray = np.zeros(self.channels)
        """What each channel's decoder holds since its last frame."""
        self._sent_at: IntArray = np.full(self.channels, -1, dtype=np.int64)
        self.replica = BankDecoder(self.channels, ts_s)

    def _hold_values(self, sample: FloatArray) -> FloatArray:
        """What a frame sent at ``sample`` carries per channel for the decoder to hold."""
        return sample

    def _unpaid(self, has_sent: BoolArray) -> BoolArray:
        """The channels whose ledger calls for a frame now, whatever the band (none)."""
        return np.zeros(self.channels, dtype=np.bool_)

    def _absorb(self, x: FloatArray, energies_j: FloatArray) -> list[Emission]:
        emissions = []
        for i in range(x.shape[0]):
            n = self.samples_in + i
            has_sent = self._sent_at >= 0
            band = np.maximum(self.fraction * np.abs(self._sent), DEADBAND_FLOOR)
            keepalive = has_sent & (n - self._sent_at >= KEEPALIVE_SAMPLES)
            unpaid = self._unpaid(has_sent)
            departed = np.abs(x[i] - self._sent) > band
            send = ~has_sent | keepalive | unpaid | departed
            if send.any():
                held = self._hold_values(x[i])
                self._sent = np.where(send, x[i], self._sent)
                self._sent_at = np.where(send, n, self._sent_at)
                self._held = np.where(send, held, self._held)
                why = np.where(unpaid, FrameMode.EVENT, FrameMode.DEADBAND)
                mode = np.where(keepalive, FrameMode.HORIZON, why)
                modes = np.where(send, mode, NONE).astype(np.uint8)
                claims = np.where(send, energies_j[i], 0.0)
                values = np.where(send, held, 0.0)[np.newaxis]
                frame = BankFrame(n, values, claims, modes, send)
                self.replica.receive(frame)  # lead 0: the frame plays at this very sample
                emissions.append(Emission(n, frame))
            self.replica.play(1)
        self.energy_out_j = self.replica.ledger.debit_j.copy()
        return emissions


class PassiveDeadbandBankEncoder(DeadbandBankEncoder):
    """``dbp`` per channel (:class:`hapnet.core.codecs.event.PassiveDeadbandEncoder` channel by
    channel): each channel sends its band's inner edge when it leaves its own deadband, when its
    ledger could not pay its held edge's next sample, or when its keep-alive is due."""

    def _hold_values(self, sample: FloatArray) -> FloatArray:
        return band_edge(sample, self.fraction)

    def _unpaid(self, has_sent: BoolArray) -> BoolArray:
        held = self._held
        unpaid: BoolArray = has_sent & (self.ts_s * held * held > self.replica.ledger.available_j)
        return unpaid


def bank_of(
    codec: str, k: int, channels: tuple[int, ...], ts_s: float, policy: HoldPolicy
) -> tuple[Encoder, BankDecoder]:
    """The bank encoder and decoder of event codec ``codec``."""
    if codec in ("db", "dbp"):
        make = DeadbandBankEncoder if codec == "db" else PassiveDeadbandBankEncoder
        return make(k, channels, ts_s), BankDecoder(channels, ts_s, policy=policy)
    if codec in ("edsev", "edslin"):
        linear = codec == "edslin"
        encoder = BankEncoder(k, channels, ts_s, linear)
        decoder = BankDecoder(
            channels, ts_s, 2 if linear else 1, encoder.horizon if linear else None, policy
        )
        return encoder, decoder
    raise ConfigError("codec", codec, "an event codec: db, dbp, edsev or edslin")


__all__ = [
    "BankDecoder",
    "BankEncoder",
    "BankFrame",
    "DeadbandBankEncoder",
    "PassiveDeadbandBankEncoder",
    "bank_of",
]
