"""eDS, passive extrapolative downsampling (Kuschel et al. §IV-B, eq. 14, 15, 20, 21).

Horizon ``j`` covers output samples ``jk … jk+k−1`` and is decided from inputs ``0 … jk−1``, so it
is sent right after input ``jk−1``. With ``A = E_in(jk) − E_out(jk)`` (energy received minus
energy already output) and ``c = x[jk−1]`` the last sample: if ``k·Ts·c² ≤ A`` the encoder sends
``c`` (extrapolate-last-sample, ELS), otherwise ``sign(c)·√(A/(k·Ts))`` (active passivation), the
largest value with ``c``'s sign that satisfies criterion (15). Horizon 0 has no input to
extrapolate: its value is 0 by definition, and it is not transmitted (the decoder plays 0 before
any frame). There is no inherent delay beyond the one sample between deciding and playing.

``E_out`` is the encoder's mirror of the decoder's ledger, kept in the decoder's arithmetic, so the
criterion checked here is exactly the one the decoder enforces (:func:`fit_hold`).
"""

from __future__ import annotations

import numpy as np

from hapnet.core.codecs.base import Emission, Encoder, Frame, FrameMode
from hapnet.core.energy import FloatArray, fit_hold


class EdsEncoder(Encoder):
    """Streaming eDS encoder over any number of channels."""

    lead = 1

    def _absorb(self, x: FloatArray, energies_j: FloatArray) -> list[Emission]:
        first = self.samples_in
        if x.shape[0] == 1:  # the daemons' tick: no index arrays for one sample
            return [self._emit(first, x[0], energies_j[0])] if (first + 1) % self.k == 0 else []
        # Offsets in this chunk of the last input of each horizon: (first + i + 1) % k == 0.
        offsets = np.arange((-first - 1) % self.k, x.shape[0], self.k)
        return [self._emit(first + int(i), x[i], energies_j[i]) for i in offsets]

    def _emit(self, step: int, last: FloatArray, energy_in_j: FloatArray) -> Emission:
        value, self.energy_out_j = fit_hold(last, self.energy_out_j, energy_in_j, self.k, self.ts_s)
        modes = np.where(value == last, FrameMode.ELS, FrameMode.PASSIVATED).astype(np.uint8)
        frame = Frame(step + 1, value[np.newaxis], energy_in_j.copy(), modes)
        return Emission(step, frame)
