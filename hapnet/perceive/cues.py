"""What a hand can feel in one stimulus, measured from the operator side only.

The cues of one channel (one channel is one stimulus), from the HSI's position and velocity and
the force it displays, ``f_c``; the observer (:mod:`hapnet.perceive.observer`) turns them into
percepts, and docs/perceive.md gives their sources:

* **loading-phase compliance** (mm/N, :func:`loading_compliance_mm_per_n`): the least-squares
  coefficient of the kinesthetic force (``f_c`` low-passed at 30 Hz, zero phase) in HSI
  position, with the kinesthetic velocity regressed out, over the ticks in contact (that force
  above 0.5 N) where the force rises. The stiffness cue.
  :func:`displayed_compliance_mm_per_n` is the same over whole presses, as
  :mod:`hapnet.sim.metrics` has it.
* **hysteresis** (N·s/m, :func:`hysteresis_n_s_per_m`): the contact's equivalent viscosity,
  the loading-unloading loop's area per unit motion less the energy the spring stores (the
  velocity coefficient of a fit ``f = K·x + B·v + f₀`` in contact). The loss cue.
* **vibration** (µm, :func:`vibration_um`): the handle's displacement in 30-450 Hz weighted by
  a Pacinian threshold curve (:func:`pacinian_threshold_m`), as the peak of an equally
  detectable 175 Hz sine, away from contact onsets and releases (a 40 ms guard: the impact
  itself, which every stimulus has, is not an artifact). A physical quantity, compared with a
  published threshold.
* **force ripple** (N RMS, :func:`force_ripple_n`): ``f_c`` in 30-300 Hz with the same guard;
  reported beside the cues, no longer judged.

All are pure functions of ``(ticks, channels)`` arrays, vectorised over channels;
:func:`stimulus_cues` computes them together, each filter run once over the signals stacked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hapnet.core.energy import FloatArray
from hapnet.sim.metrics import CONTACT_THRESHOLD_N, MIN_CONTACT_TICKS, centred_on, contact_moments

RIPPLE_BAND_HZ = (30.0, 300.0)
KINESTHETIC_CUTOFF_HZ = 30.0
TRANSITION_GUARD_S = 0.040
COLLINEAR = 1e-9
"""The loading fit needs force and velocity to differ: ``1 − r²`` of the two above this."""


def displayed_compliance_mm_per_n(position_m: FloatArray, force_n: FloatArray) -> FloatArray:
    """Slope of HSI position over ``force_n`` in contact, per channel, in mm/N.

    ``force_n`` is the kinesthetic force (:func:`kinesthetic_force_n`). NaN for a channel with
    fewer than ``MIN_CONTACT_TICKS`` ticks in contact (no press).
    """
    covariance, variance, count = contact_moments(position_m, force_n, CONTACT_THRESHOLD_N)
    ok = (count >= MIN_CONTACT_TICKS) & (variance > 0.0)
    slope = np.divide(covariance, variance, out=np.full(covariance.shape, np.nan), where=ok)
    result: FloatArray = slope * 1e3
    return result


def _biquad(kind: str, cutoff_hz: float, ts_s: float) -> tuple[float, float, float, float, float]:
    """Second-order Butterworth section (bilinear transform): ``b0, b1, b2, a1, a2``."""
    w = math.tan(math.pi * cutoff_hz * ts_s)
    q = math.sqrt(2.0)
    norm = 1.0 / (1.0 + q * w + w * w)
    a1, a2 = 2.0 * (w * w - 1.0) * norm, (1.0 - q * w + w * w) * norm
    if kind == "low":
        b0 = w * w * norm
        return b0, 2.0 * b0, b0, a1, a2
    b0 = norm
    return b0, -2.0 * b0, b0, a1, a2


ROWS_FROM_CHANNELS = 32
"""From this many channels :func:`_filter` runs a numpy row per sample, below it a Python float
loop per channel: the crossover measured here (2,000 samples: 16 channels 7.9 ms in floats
against 13.7 in rows, 32 channels 16.4 against 14.6; perceive's batches of 84-720 channels
52-494 ms in floats against 14-23 in rows)."""


def _filter(x: FloatArray, coefficients: tuple[float, float, float, float, float]) -> FloatArray:
    """Direct form I along axis 0, started at rest on the first sample.

    The same operations in the same order on IEEE doubles whichever way it runs, so the same
    result to the bit (``tests/perceive/test_cues.py``): a numpy row per sample across many
    channels, Python floats per channel across few (:data:`ROWS_FROM_CHANNELS`; numpy's cost
    per call outweighs a few elements' arithmetic)."""
    b0, b1, b2, a1, a2 = coefficients
    gain = (b0 + b1 + b2) / (1.0 + a1 + a2)  # DC gain: 1 for low-pass, 0 for high-pass
    flat = np.asarray(x, dtype=np.float64).reshape(x.shape[0], -1)
    if flat.shape[1] >= ROWS_FROM_CHANNELS:
        return _filter_rows(flat, (b0, b1, b2, a1, a2), gain).reshape(x.shape)
    out = []
    for column in flat.T.tolist():
        x1 = x2 = column[0]
        y1 = y2 = column[0] * gain
        ys = []
        for xi in column:
            yi = b0 * xi + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
            x2, x1, y2, y1 = x1, xi, y1, yi
            ys.append(yi)
        out.append(ys)
    return np.array(out, dtype=np.float64).T.reshape(x.shape)


def _filter_rows(
    x: FloatArray, coefficients: tuple[float, float, float, float, float], gain: float
) -> FloatArray:
    """:func:`_filter` of ``(samples, channels)`` one numpy row per sample."""
    b0, b1, b2, a1, a2 = coefficients
    y = np.empty_like(x)
    x1 = x2 = x[0]
    y1 = y2 = x[0] * gain
    for n in range(x.shape[0]):
        xi = x[n]
        yi = b0 * xi + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
        x2, x1, y2, y1 = x1, xi, y1, yi
        y[n] = yi
    return y


def _zero_phase(
    x: FloatArray, coefficients: tuple[float, float, float, float, float]
) -> FloatArray:
    return np.ascontiguousarray(_filter(_filter(x, coefficients)[::-1], coefficients)[::-1])


def kinesthetic_force_n(force_n: FloatArray, ts_s: float) -> FloatArray:
    """``f_c`` low-passed at 30 Hz (zero-phase 2nd-order Butterworth) along axis 0."""
    return _zero_phase(force_n, _biquad("low", KINESTHETIC_CUTOFF_HZ, ts_s))


def band_pass(
    x: FloatArray, ts_s: float, band_hz: tuple[float, float] = RIPPLE_BAND_HZ
) -> FloatArray:
    """Zero-phase (forward-backward) 2nd-order Butterworth high- and low-pass along axis 0."""
    high = _biquad("high", band_hz[0], ts_s)
    low = _biquad("low", min(band_hz[1], 0.45 / ts_s), ts_s)
    return _zero_phase(_zero_phase(x, high), low)


def near_transitions(force_n: FloatArray, guard_ticks: int) -> npt.NDArray[np.bool_]:
    """Ticks within ``guard_ticks`` of a contact onset or release, per channel."""
    touching = force_n > CONTACT_THRESHOLD_N
    edges = np.zeros(touching.shape, dtype=np.int64)
    edges[1:] = touching[1:] != touching[:-1]
    counts = np.concatenate([np.zeros((1, *touching.shape[1:]), dtype=np.int64), edges.cumsum(0)])
    n = touching.shape[0]
    index = np.arange(n)
    low = np.clip(index - guard_ticks, 0, n)
    high = np.clip(index + guard_ticks + 1, 0, n)
    near: npt.NDArray[np.bool_] = (counts[high] - counts[low]) > 0
    return near


def force_ripple_n(force_n: FloatArray, ts_s: float) -> FloatArray:
    """RMS of ``f_c`` in the 30-300 Hz band away from contact transitions, per channel (N)."""
    return _rms_away_from_transitions(
        band_pass(force_n, ts_s), kinesthetic_force_n(force_n, ts_s), ts_s
    )


def _rms_away_from_transitions(
    x: FloatArray, kinesthetic_force_n: FloatArray, ts_s: float, seam: bool = False
) -> FloatArray:
    """RMS of ``x`` per channel over the ticks farther than the guard from a contact onset or
    release; with ``seam`` also from either end (a circular transform's)."""
    guard = round(TRANSITION_GUARD_S / ts_s)
    keep = ~near_transitions(kinesthetic_force_n, guard)
    if seam:
        keep[:guard] = keep[-guard:] = False
    count = np.maximum(keep.sum(axis=0), 1)
    result: FloatArray = np.sqrt(np.where(keep, x * x, 0.0).sum(axis=0) / count)
    return result


def loading_compliance_mm_per_n(
    position_m: FloatArray, force_n: FloatArray, velocity_m_per_s: FloatArray
) -> FloatArray:
    """The spring's compliance felt while pressing in, per channel, in mm/N: the coefficient of
    force in the least-squares fit ``x = c·f + d·v + e`` of HSI position over the kinesthetic
    force and velocity, on the ticks in contact where the force rises.

    Only the loading phase counts: people judge stiffness by pressing (Lawrence et al. 2000 show
    that what sets perceived hardness is how force grows as the surface is entered), and the
    unloading branch carries the hysteresis, a cue of its own (:func:`hysteresis_n_s_per_m`).
    The velocity term takes out the contact's damping: for ``f = K·x + B·v`` the fit gives
    ``c = 1/K`` whatever ``B`` and the press speed (the slope of ``x`` over ``f`` alone reads
    ``B·v`` as compliance: docs/findings.md). ``force_n`` and
    ``velocity_m_per_s`` are the kinesthetic (30 Hz low-passed) signals. NaN with fewer than
    ``MIN_CONTACT_TICKS`` loading ticks, or when force and velocity move together so closely
    that the fit cannot part them.
    """
    rising = np.zeros(force_n.shape, dtype=np.bool_)
    rising[1:] = force_n[1:] > force_n[:-1]
    loading = rising & (force_n > CONTACT_THRESHOLD_N)
    (dx, df, dv), count = centred_on(loading, position_m, force_n, velocity_m_per_s)
    slope = _coefficient(dx, df, dv, count)
    result: FloatArray = slope * 1e3
    return result


def hysteresis_n_s_per_m(
    position_m: FloatArray, velocity_m_per_s: FloatArray, force_n: FloatArray, ts_s: float
) -> FloatArray:
    """The contact's equivalent viscosity, per channel, in N·s/m: the coefficient ``B`` of the
    least-squares fit ``f = K·x + B·v + f₀`` over the ticks in contact, with the kinesthetic
    force and velocity (both low-passed at 30 Hz).

    Since the fit's residual is orthogonal to ``v``, ``B·∫v² dt = ∫f·v dt − K·∫x·v dt −
    f₀·∫v dt``: the work the hand put into the contact (the loading-unloading loop's area) less
    what the spring and the offset store, per unit motion. Over whole presses (``x`` and so
    ``∫x·v`` and ``∫v`` back where they started) it is ``∮ f·v dt / ∫ v² dt``, the loop
    area; over a stimulus that ends in mid-press (a press slower than the 2 s stimulus, as the
    published 0.3 Hz is) the loop area alone counts the spring's stored energy ``K·x²/2`` as
    loss, which the fit takes out. 0 for a pure spring, ``B`` for a spring-damper; a negative
    value is a contact that returned more than it got. NaN without ``MIN_CONTACT_TICKS`` ticks
    in contact or when position and velocity cannot be parted.
    """
    velocity = kinesthetic_force_n(velocity_m_per_s, ts_s)  # the same zero-phase 30 Hz low-pass
    return _hysteresis(position_m, velocity, force_n)


def _coefficient(
    target: FloatArray, wanted: FloatArray, other: FloatArray, count: npt.NDArray[np.int64]
) -> FloatArray:
    """Per channel, the coefficient of ``wanted`` in the least-squares fit of ``target`` on
    ``wanted`` and ``other`` (all centred): Cramer's rule on the 2×2 normal equations. NaN with
    fewer than ``MIN_CONTACT_TICKS`` ticks, or when the two regressors move together so closely
    (``1 − r² ≤`` :data:`COLLINEAR`) that the fit cannot part them."""
    s_ww, s_oo = (wanted * wanted).sum(axis=0), (other * other).sum(axis=0)
    s_wo = (wanted * other).sum(axis=0)
    s_wt, s_ot = (wanted * target).sum(axis=0), (other * target).sum(axis=0)
    determinant = s_ww * s_oo - s_wo * s_wo
    ok = (count >= MIN_CONTACT_TICKS) & (determinant > COLLINEAR * s_ww * s_oo)
    result: FloatArray = np.divide(
        s_oo * s_wt - s_wo * s_ot, determinant, out=np.full(determinant.shape, np.nan), where=ok
    )
    return result


def _hysteresis(
    position_m: FloatArray, velocity_m_per_s: FloatArray, force_n: FloatArray
) -> FloatArray:
    """:func:`hysteresis_n_s_per_m` of an already low-passed velocity."""
    (dx, dv, df), count = centred_on(
        force_n > CONTACT_THRESHOLD_N, position_m, velocity_m_per_s, force_n
    )
    return _coefficient(df, dv, dx, count)


VIBRATION_BAND_HZ = (30.0, 450.0)
"""The Pacinian range that a 1 kHz rig can carry: from where the P channel takes over from the
non-Pacinian ones (~30-40 Hz; Bolanowski et al. 1988) to just under Nyquist."""


def pacinian_threshold_m(frequency_hz: FloatArray, minimum_m: float, best_hz: float) -> FloatArray:
    """Displacement detection threshold (peak) of a grasped handle at each frequency.

    ``T(f) = T_min·((f₀/f)² + (f/f₀)²)/2``: the Pacinian U, −12 dB/octave below the most
    sensitive frequency ``f₀`` (Verrillo 1963's slope for large contactors; constant
    acceleration) and +12 dB/octave above it, minimum ``T_min`` at ``f₀``.
    """
    ratio = np.asarray(frequency_hz, dtype=np.float64) / best_hz
    with np.errstate(divide="ignore"):
        result: FloatArray = minimum_m * 0.5 * (ratio**-2 + ratio**2)
    return result


BEST_FREQUENCY_HZ = 175.0
"""``f₀``: where a grasped handle's vibration is felt best (Brisben et al. 1999: the threshold
curve's minimum lies between 150 and 200 Hz)."""


def vibration_um(position_m: FloatArray, force_n: FloatArray, ts_s: float) -> FloatArray:
    """The handle's vibration as the peak displacement of an equally detectable sine at
    :data:`BEST_FREQUENCY_HZ`, per channel, in µm: :func:`vibration_re_threshold` for a curve
    whose minimum is 1 µm. The observer divides by the published minimum (it scales linearly)."""
    result: FloatArray = vibration_re_threshold(position_m, force_n, ts_s, 1e-6, BEST_FREQUENCY_HZ)
    return result


def vibration_re_threshold(
    position_m: FloatArray,
    force_n: FloatArray,
    ts_s: float,
    minimum_m: float,
    best_hz: float,
) -> FloatArray:
    """How strongly the handle vibrates, in multiples of the detection threshold, per channel.

    The handle's displacement (HSI position) band-passed to :data:`VIBRATION_BAND_HZ`, each
    frequency weighted by ``1/T(f)`` (:func:`pacinian_threshold_m`, peak amplitude, so a sine at
    threshold weighs √2 in RMS), and the RMS of the result over the stimulus away from contact
    onsets and releases (as :func:`force_ripple_n`: the impact is not an artifact). The P channel
    sums energy over its band (Makous et al. 1995 found integration across frequency within a
    critical band; one band is assumed here), so the threshold-weighted power sum is the
    excitation; 1 is a sine at threshold. ``force_n`` only locates the transitions.
    """
    band = band_pass(position_m, ts_s, VIBRATION_BAND_HZ)
    weighted = _threshold_weighted(band, ts_s, minimum_m, best_hz)
    return _rms_away_from_transitions(weighted, kinesthetic_force_n(force_n, ts_s), ts_s, True)


def _threshold_weighted(
    band: FloatArray, ts_s: float, minimum_m: float, best_hz: float
) -> FloatArray:
    """``band`` with each frequency weighted by ``√2/T(f)`` (a sine at threshold → RMS 1)."""
    n = band.shape[0]
    frequency = np.fft.rfftfreq(n, ts_s)
    weight: FloatArray = np.zeros(frequency.shape)
    inside = frequency > 0
    at: FloatArray = np.asarray(frequency[inside], dtype=np.float64)
    weight[inside] = math.sqrt(2.0) / pacinian_threshold_m(at, minimum_m, best_hz)
    shape = (-1, *([1] * (band.ndim - 1)))
    result: FloatArray = np.fft.irfft(np.fft.rfft(band, axis=0) * weight.reshape(shape), n, axis=0)
    return result


@dataclass(frozen=True, slots=True)
class StimulusCues:
    """Every cue of a batch of stimuli, per channel (see the functions above)."""

    compliance_mm_per_n: FloatArray
    hysteresis_n_s_per_m: FloatArray
    vibration_um: FloatArray
    ripple_n: FloatArray


def stimulus_cues(
    position_m: FloatArray, velocity_m_per_s: FloatArray, force_n: FloatArray, ts_s: float
) -> StimulusCues:
    """:func:`loading_compliance_mm_per_n`, :func:`hysteresis_n_s_per_m`, :func:`vibration_um`
    and :func:`force_ripple_n` at once, each filter run once over the signals stacked side by
    side (the same operations per column, so the same values as one by one)."""
    channels = force_n.shape[1]

    def stacked(*signals: FloatArray) -> FloatArray:
        return np.concatenate(signals, axis=1)

    kinesthetic = kinesthetic_force_n(stacked(force_n, velocity_m_per_s), ts_s)
    force_k, velocity_k = kinesthetic[:, :channels], kinesthetic[:, channels:]
    # band_pass is a high-pass then a low-pass: one high-pass for both, each its own low-pass.
    high = _zero_phase(stacked(force_n, position_m), _biquad("high", RIPPLE_BAND_HZ[0], ts_s))
    ripple_band = _zero_phase(
        high[:, :channels], _biquad("low", min(RIPPLE_BAND_HZ[1], 0.45 / ts_s), ts_s)
    )
    vibration_band = _zero_phase(
        high[:, channels:], _biquad("low", min(VIBRATION_BAND_HZ[1], 0.45 / ts_s), ts_s)
    )
    weighted = _threshold_weighted(vibration_band, ts_s, 1e-6, BEST_FREQUENCY_HZ)
    return StimulusCues(
        loading_compliance_mm_per_n(position_m, force_k, velocity_k),
        _hysteresis(position_m, velocity_k, force_k),
        _rms_away_from_transitions(weighted, force_k, ts_s, seam=True),
        _rms_away_from_transitions(ripple_band, force_k, ts_s),
    )
