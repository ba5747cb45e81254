"""Event codecs: a frame when the signal says so (beyond the paper, issue 8).

The paper's codecs send one frame per ``k`` samples whatever the signal does. Its §VI names the
limit (eDS low-pass filters a free-space-to-wall impact) and the remedy: "an event-based
extrapolation, where the extrapolation horizon can be triggered by fast changes". Three codecs:

* ``db`` - the rival, **perceptual deadband** coding in the wave domain (Hinterseer et al. 2008):
  send the sample when it departs from the last one sent by more than ``δ·|last|`` (Weber's law,
  ``δ = k`` percent) or by more than an absolute floor near zero (and, as a keep-alive, after 100
  samples without a frame); the decoder holds the last value. It has no rate guarantee: a burst
  of changes sends a burst of packets (guaranteed CR 1:1).
* ``dbp`` - the **passive deadband**: the same trigger as ``db``, but the decoder is sent the
  band's inner edge (:func:`band_edge`: the least magnitude a sample inside the band can have),
  and a frame also goes when the decoder's ledger could not pay the held edge's next sample.
  Every sample the band holds is at least as large as what plays, so each hold banks energy for
  the next, and the ledger never has to cut a hold of frames that all arrived in time (a lost or
  late frame's hold is cut as any codec's). ``db``'s cuts are what make it buzz in the
  closed loop (docs/findings.md). It has no rate guarantee either.
* ``edsev`` - **event-triggered eDS under a hard budget**. A token bucket per path (rate ``1/k``
  frames per sample, burst ``BURST`` frames) admits a frame when the signal departs from the
  current extrapolation by more than the trigger threshold, when the decoder's ledger could not
  pay for the next sample of it (energy), or at the end of the longest horizon ``H = 2k``;
  otherwise nothing is sent. Any window of ``W`` samples carries at most ``BURST + W/k`` frames,
  by construction.
* ``edslin`` - the same with a **linear predictor**: each frame carries a value and a slope (two
  values, so at the same ``k`` its CR is half eDS's), extrapolated for up to ``H`` samples and held
  after that.

Passivity, for ``edsev`` and ``edslin`` as for eDS: criterion (15). With ``A = E_in − E_out``
(energy received minus energy the decoder will have output), a frame's planned output over its
horizon must have energy ``≤ A``, else it is scaled down (``PASSIVATED``). The horizon is ``k``
samples, as eDS's, or longer (up to ``H``) when the bucket cannot admit the next frame within
``k``; over one sample only, the passivation never acts and the closed loop limit-cycles in free
space (docs/findings.md, event codecs, finding 2). If a frame plays longer than that, the decoder's
ledger cuts it, as it cuts the deadband's hold. A hold can therefore last only as long as the
energy banked by earlier frames (finding 1). The encoder knows ``E_out`` exactly because it runs a
replica of the decoder and feeds it its own frames, in the decoder's order (grant, then play).
Frames start at any sample (framing granularity 1); a frame plays until the next one arrives
(:class:`Decoder` ``event``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from hapnet.core.codecs.base import (
    Decoder,
    Emission,
    Encoder,
    Frame,
    FrameMode,
    HoldPolicy,
    hold_values,
)
from hapnet.core.energy import FloatArray, fit_hold

BURST = 5
"""Token-bucket depth in frames: room for an impact's few quick frames."""
TRIGGER_FRACTION = 0.05
"""``edsev``/``edslin`` send early when ``|x − x̂| > 0.05·|x|`` ..."""
TRIGGER_FLOOR = 0.005
"""... or ``> 0.005 √W`` near zero (about 0.045 N of force at b = 40 N·s/m)."""
DEADBAND_FLOOR = 0.01
"""The deadband's absolute floor near zero, in √W (about 0.09 N at b = 40 N·s/m)."""
HORIZON_FACTOR = 2
"""The longest horizon is ``H = 2k`` samples (keep it under the watchdog, 250 ms by default)."""
KEEPALIVE_SAMPLES = 100
"""The deadband resends its value after 100 samples without a frame, so that the peer's watchdog
(250 ms by default) never takes a quiet signal for a dead link."""


def horizon(k: int) -> int:
    """The longest horizon ``H`` for budget ``k``."""
    return HORIZON_FACTOR * k


def linear_values(horizon_samples: int) -> Callable[[Frame, npt.NDArray[np.int64]], FloatArray]:
    """Reconstruction of a (value, slope) frame: ``v + s·j`` for ``j < H``, then held."""

    def reconstruct(frame: Frame, offsets: npt.NDArray[np.int64]) -> FloatArray:
        j = np.minimum(offsets, horizon_samples - 1).astype(np.float64)
        shape = (offsets.shape[0],) + (1,) * (frame.values.ndim - 1)
        result: FloatArray = frame.values[0] + frame.values[1] * j.reshape(shape)
        return result

    return reconstruct


class TokenBucket:
    """``tokens`` refill by ``rate`` per sample up to ``burst``; a frame takes one whole token."""

    def __init__(self, rate_per_sample: float, burst: float) -> None:
        self.rate = rate_per_sample
        self.burst = burst
        self.tokens = burst

    def refill(self) -> None:
        """One sample passes."""
        self.tokens = min(self.burst, self.tokens + self.rate)

    def take(self) -> bool:
        """Spend a token if there is one."""
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class DeadbandEncoder(Encoder):
    """Perceptual deadband in the wave domain; ``k`` is the Weber threshold in percent. ``db``
    holds the sample itself; :class:`PassiveDeadbandEncoder` changes what is held and when the
    ledger calls for a frame (:meth:`_hold_value`, :meth:`_unpaid`)."""

    lead = 0

    def __init__(self, k: int, channels: tuple[int, ...], ts_s: float) -> None:
        super().__init__(k, channels, ts_s)
        self.fraction = self.k / 100.0
        self._sent: FloatArray | None = None
        """The sample the last frame was sent at (the band is around it)."""
        self._held: FloatArray = np.zeros(self.channels)
        """What the decoder holds since that frame."""
        self._sent_at = 0
        # A replica of the decoder keeps energy_out_j, the mirror the endpoint reports margins by.
        self.replica = Decoder(1, self.channels, ts_s, event=True)

    def _hold_value(self, sample: FloatArray) -> FloatArray:
        """What a frame sent at ``sample`` carries for the decoder to hold: the sample."""
        return sample.copy()

    def _unpaid(self) -> bool:
        """Whether the decoder's ledger calls for a frame now, whatever the band (never)."""
        return False

    def _absorb(self, x: FloatArray, energies_j: FloatArray) -> list[Emission]:
        emissions = []
        for i in range(x.shape[0]):
            n = self.samples_in + i
            mode = FrameMode.DEADBAND
            if self._sent is not None:
                band = np.maximum(self.fraction * np.abs(self._sent), DEADBAND_FLOOR)
                if n - self._sent_at >= KEEPALIVE_SAMPLES:
                    mode = FrameMode.HORIZON
                elif self._unpaid():
                    mode = FrameMode.EVENT
                elif not np.any(np.abs(x[i] - self._sent) > band):
                    self.replica.play(1)
                    continue
            self._sent = x[i].copy()
            self._sent_at = n
            self._held = self._hold_value(x[i])
            modes = np.full(self.channels, mode, dtype=np.uint8)
            frame = Frame(n, self._held[np.newaxis].copy(), energies_j[i].copy(), modes)
            self.replica.receive(frame)  # lead 0: the frame plays at this very sample
            self.replica.play(1)
            emissions.append(Emission(n, frame))
        self.energy_out_j = self.replica.ledger.debit_j.copy()
        return emissions


def band_edge(sample: FloatArray, fraction: float) -> FloatArray:
    """The inner edge of the deadband around ``sample``: its sign, and its magnitude less the
    band (``max(fraction·|sample|, DEADBAND_FLOOR)``), or 0 where the band reaches zero. Any
    value within the band of ``sample`` is at least this large in magnitude."""
    band = np.maximum(fraction * np.abs(sample), DEADBAND_FLOOR)
    edge: FloatArray = np.sign(sample) * np.maximum(np.abs(sample) - band, 0.0)
    return edge


class PassiveDeadbandEncoder(DeadbandEncoder):
    """``dbp``: ``db``'s trigger, the band's inner edge held, and a frame when the held edge's
    next sample would be more than the decoder's ledger holds (mode ``EVENT``).

    Passivity: the decoder plays ``p = band_edge(s)`` from the sample ``s`` a frame was sent at
    until the next frame, and every input ``u`` of those samples lies within ``s``'s band, so
    ``|p| ≤ |u|``. The energy played never exceeds the energy put in, sample by sample, and a
    frame's claim, ``E_in`` with its own sample, covers what has played and its own sample's edge.
    Between frames the ledger pays the hold from what earlier holds left over. When it could not
    pay the next sample, a frame goes instead, with the claim that refills it."""

    def _hold_value(self, sample: FloatArray) -> FloatArray:
        return band_edge(sample, self.fraction)

    def _unpaid(self) -> bool:
        held = self._held
        return bool(np.any(self.ts_s * held * held > self.replica.ledger.available_j))


class TriggeredEncoder(Encoder):
    """Event-triggered eDS under a token bucket; ``linear`` adds the slope predictor."""

    lead = 1

    def __init__(
        self, k: int, channels: tuple[int, ...], ts_s: float, linear: bool = False
    ) -> None:
        super().__init__(k, channels, ts_s)
        self.linear = linear
        self.horizon = horizon(self.k)
        self.bucket = TokenBucket(1.0 / self.k, BURST)
        reconstruct = linear_values(self.horizon) if linear else hold_values
        self.replica = Decoder(1, self.channels, ts_s, reconstruct=reconstruct, event=True)
        self._anchor: Frame | None = None
        # The last SLOPE_WINDOW inputs, oldest first, for the least-squares slope.
        self._recent: FloatArray = np.zeros((0, *self.channels))

    def _prediction(self, n: int) -> FloatArray:
        """What the decoder will play at sample ``n`` before its ledger (0 before any frame)."""
        if self._anchor is None:
            return np.zeros(self.channels)
        offset = np.array([n - self._anchor.first_sample], dtype=np.int64)
        result: FloatArray = self.replica.reconstruct(self._anchor, offset)[0]
        return result

    def _trigger(self, n: int, sample: FloatArray) -> FrameMode | None:
        """Why a frame should start at ``n + 1``, if it should."""
        if self._anchor is None:
            return FrameMode.EVENT  # the first sample, whatever it is: the peer hears us
        now = self._prediction(n)
        if np.any(
            np.abs(sample - now) > np.maximum(TRIGGER_FRACTION * np.abs(sample), TRIGGER_FLOOR)
        ):
            return FrameMode.EVENT
        # Energy: after sample n the ledger could not pay for the prediction at n + 1.
        then = self._prediction(n + 1)
        after_n = self.replica.ledger.available_j - self.ts_s * now * now
        if np.any(self.ts_s * then * then > after_n):
            return FrameMode.EVENT
        if n + 1 - self._anchor.first_sample >= self.horizon:
            return FrameMode.HORIZON
        return None

    def _guaranteed_samples(self) -> int:
        """The horizon criterion (15) is applied over: ``k`` samples, as eDS's (which is what damps
        the loop: over 1 sample the passivation never acts, and in free space the waves limit-cycle
        at ±8 N), or longer, up to ``H``, when the bucket cannot allow a frame within ``k``."""
        missing = max(0.0, 1.0 - self.bucket.tokens)
        until_token = 1 + int(np.ceil(missing / self.bucket.rate - 1e-9))
        return min(self.horizon, max(self.k, until_token))

    def _remember(self, sample: FloatArray) -> None:
        """Keep the k - 1 inputs before the next one (none at k = 1: ``[-0:]`` would keep all)."""
        keep = self.k - 1
        recent = np.concatenate([self._recent, sample[np.newaxis]])
        self._recent = recent[-keep:] if keep else recent[:0]

    def _slope(self, sample: FloatArray) -> FloatArray:
        """Least-squares slope per sample over the last ``k`` inputs (noise-robust)."""
        window = np.concatenate([self._recent, sample[np.newaxis]])
        m = window.shape[0]
        if m < 2:
            return np.zeros(self.channels)
        t = np.arange(m, dtype=np.float64) - (m - 1) / 2.0
        t = t.reshape((-1,) + (1,) * len(self.channels))
        # A sequential sum (accumulate), so that a channel's slope does not depend on how many
        # channels share the array (numpy sums a lone column pairwise): the bank of independent
        # channels (:mod:`hapnet.core.codecs.bank`) computes the same bits.
        result: FloatArray = np.add.accumulate(t * window, axis=0)[-1] / np.sum(t * t)
        return result

    def _plan(self, sample: FloatArray, count: int) -> tuple[FloatArray, FloatArray]:
        """The frame's values and where criterion (15) over ``count`` samples cut them."""
        ledger = self.replica.ledger
        if not self.linear:
            value, _ = fit_hold(sample, ledger.debit_j, ledger.credit_j, count, self.ts_s)
            return value[np.newaxis], value != sample
        slope = self._slope(sample)
        start = sample + slope
        j = np.minimum(np.arange(count), self.horizon - 1).astype(np.float64)
        planned = start + slope * j.reshape((-1,) + (1,) * len(self.channels))
        energy = self.ts_s * np.add.accumulate(planned * planned, axis=0)[-1]  # sequential
        available = ledger.available_j
        # Scale (value, slope) together so the planned output's energy fits A; a hair under, so
        # the decoder's sequential sums of the same samples stay within it.
        over = energy > available
        ratio = np.sqrt(available / np.where(over, energy, 1.0)) * (1.0 - 1e-12)
        scale = np.where(over, ratio, 1.0)
        return np.stack([start * scale, slope * scale]), over

    def _absorb(self, x: FloatArray, energies_j: FloatArray) -> list[Emission]:
        emissions = []
        for i in range(x.shape[0]):
            n = self.samples_in + i
            self.bucket.refill()
            mode = self._trigger(n, x[i])
            if mode is not None and self.bucket.take():
                # The decoder grants the claim, then plays sample n, then the frame starts at n+1.
                self.replica.ledger.grant(energies_j[i])
                self.replica.play(1)
                values, cut = self._plan(x[i], self._guaranteed_samples())
                modes = np.where(cut, FrameMode.PASSIVATED, mode).astype(np.uint8)
                frame = Frame(n + 1, values, energies_j[i].copy(), modes)
                self.replica.receive(frame)
                self._anchor = frame
                emissions.append(Emission(n, frame))
            else:
                self.replica.play(1)
            if self.linear:
                self._remember(x[i])
        self.energy_out_j = self.replica.ledger.debit_j.copy()
        return emissions


def linear_decoder(k: int, channels: tuple[int, ...], ts_s: float, policy: HoldPolicy) -> Decoder:
    """edslin's decoder: its reconstruction depends on the horizon, hence on ``k``."""
    return Decoder(
        1, channels, ts_s, reconstruct=linear_values(horizon(k)), policy=policy, event=True
    )
