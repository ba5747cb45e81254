"""raw, iDS and eDS over a whole signal at once, bit for bit the streaming codecs on an ideal
channel (DESIGN.md §2): what ``hapnet codec`` and ``hapnet replay --recode`` run.

The streaming encoder and decoder pay numpy's per-call cost on every frame (~25 µs of Python per
frame); a whole signal can be done in arrays, except where one frame's value depends on the
energy the previous frames spent:

* raw outputs its input: the ledger's debit is the same sequential sum as the encoder's ``E_in``,
  so it never exceeds the credit and never cuts a sample.
* iDS's frame means are one array pass (the same sequential sums as the encoder's); its values
  are the means unless rounding breaks criterion (11) for a nearly constant frame, which
  :func:`hapnet.core.energy.fit_hold` then shrinks by an ulp.
* eDS's values are the last input of each horizon unless criterion (15) passivates them, and
  whether it does depends on everything output before: a sequential recurrence.

Both recurrences run here per channel in Python floats with the tick's
:func:`hapnet.core.tick.fit_hold` (IEEE doubles, the operations of
:func:`~hapnet.core.energy.fit_hold` in the same order: the decoder's sequential sum of the
horizon's ``k`` sample energies, then the real-arithmetic passivated value, then shrinking by
ulps), about a microsecond per frame instead of numpy's tens, after a speculative array pass
that settles every frame before the first one the criterion cuts. ``tests/core/test_batch.py`` holds
every output sample, frame count and mode count equal to the streaming path.
"""

from __future__ import annotations

import numpy as np

from hapnet.core.codecs.base import FrameMode
from hapnet.core.energy import FloatArray, accumulate_energy
from hapnet.core.tick import fit_hold

BATCH_CODECS = ("raw", "ids", "eds")


def _hold_sequence(candidates: FloatArray, claims: FloatArray, k: int, ts_s: float) -> FloatArray:
    """Each frame's value after criterion (15)/(11) in the decoder's arithmetic: ``fit_hold``
    of each candidate against the claim sent with it, the spent energy carried on.

    First in arrays, speculatively: every candidate kept, the spent energy one sequential
    accumulation of the samples' energies (the same additions as ``repeat_add``'s). Up to the
    first frame whose claim that overdraws (iDS: almost never; eDS: its first passivation),
    that is the answer; from there on, one frame at a time in Python floats."""
    energies = (ts_s * candidates) * candidates
    spent_after = np.add.accumulate(np.concatenate([[0.0], np.repeat(energies, k)]))
    fits = ~(spent_after[k::k] > claims)
    values = candidates.copy()
    if fits.all():
        return values
    first = int(np.argmin(fits))
    spent = float(spent_after[first * k])
    for j in range(first, candidates.shape[0]):
        values[j], spent = fit_hold(float(candidates[j]), spent, float(claims[j]), k, ts_s)
    return values


def batch_run(
    codec: str, x: FloatArray, k: int, ts_s: float
) -> tuple[FloatArray, int, dict[FrameMode, np.ndarray]]:
    """Decoder output, frames sent and frames per mode per channel of ``codec`` over ``x``
    (``(n, *channels)``), as :class:`hapnet.core.offline.CodecPath` would give them."""
    n = x.shape[0]
    channels = x.shape[1:]
    if codec == "raw":
        return x.copy(), n, {}
    frames = n // k
    flat = x.reshape(n, int(np.prod(channels)))
    energy_in = accumulate_energy(np.zeros(flat.shape[1]), flat, ts_s)
    out = np.zeros_like(flat)
    if codec == "ids":
        # Frame j: inputs jk … jk+k−1, sent after the last, plays from (j+1)k.
        blocks = flat[: frames * k].reshape(frames, k, flat.shape[1])
        sums = np.add.accumulate(blocks, axis=1)[:, -1]  # the encoder's sequential sums
        candidates = sums / k
        claims = energy_in[k - 1 : frames * k : k] if frames else energy_in[:0]
        first = k
    else:
        # Horizon j ≥ 1: outputs jk … jk+k−1, the last input before it, sent after it.
        candidates = flat[k - 1 : frames * k : k]
        claims = energy_in[k - 1 : frames * k : k]
        first = k
    values = np.empty_like(candidates)
    for c in range(flat.shape[1]):
        values[:, c] = _hold_sequence(candidates[:, c], claims[:, c], k, ts_s)
    played = np.repeat(values, k, axis=0)[: max(0, n - first)]
    out[first : first + played.shape[0]] = played
    if codec == "ids":
        modes = {FrameMode.MEAN: np.full(channels, frames, dtype=np.int64)}
    else:
        els = (values == candidates).sum(axis=0).reshape(channels)
        modes = {
            FrameMode.ELS: els.astype(np.int64),
            FrameMode.PASSIVATED: (frames - els).astype(np.int64),
        }
    return out.reshape(x.shape), frames, modes
