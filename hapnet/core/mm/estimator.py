"""The teleoperator's estimate of the environment it touches (DESIGN.md §10).

The contact model is a unilateral spring-damper (Kelvin-Voigt): ``f = K·(x − x_w) + B·v`` while
``f > 0``, nothing otherwise. Written as ``f = θ₀·(x − x_ref) + θ₁ + θ₂·v`` it is linear in
``θ``, and recursive least squares with exponential forgetting estimates it on contact data, one
estimator per channel (Haddadi & Hashtrudi-Zaad 2012, *Real-time identification of Hunt-Crossley
dynamic models of contact environments*, IEEE T-RO 28(3), whose linear Kelvin-Voigt case this
is): ``K̂ = θ₀``, ``x̂_w = x_ref − θ₁/θ₀``, ``B̂ = θ₂``. ``x_ref`` is the position at the contact's
onset, which keeps the regression well conditioned (penetrations are millimetres, not metres).

Between contacts the last wall is kept: the operator meets it again at once, without the
network's delay, which is what model mediation buys. Free space where the wall was (no contact force
where the model predicts the threshold force of :data:`CONTACT_FORCE_N` at
:data:`WALL_CLEAR_M` less depth) clears it (``K̂ = 0``:
no wall), so a wall that moved away is not felt where it no longer is.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from hapnet.core.energy import FloatArray

CONTACT_FORCE_N = 0.5
"""Contact is a measured force above 0.5 N: the contact threshold of hapnet's transparency
metrics (``hapnet.sim.metrics.CONTACT_THRESHOLD_N``), above a force sensor's noise."""
FORGETTING = 0.99
"""RLS forgetting factor per contact sample: a memory of ``1/(1 − λ)`` = 100 ms (hapnet's
choice), shorter than the loading phase of one press (190-830 ms: a quarter period at the
cohort's 0.3-1.3 Hz presses, docs/perceive.md), so a changed environment is tracked within a
press."""
PRIOR_STIFFNESS_N_PER_M = 1000.0
"""The stiffness assumed at a first contact before any data (between the soft, 77 N/m, and the
plate, 1e5 N/m, presets, on a log scale nearer the springs); later contacts start from the last
estimate."""
MIN_STIFFNESS_N_PER_M = 10.0
MAX_STIFFNESS_N_PER_M = 1e6
MAX_DAMPING_N_S_PER_M = 5000.0
"""Bounds on the estimates: an unexcited regression can drift, and the model sent must stay
physical (the plate preset is 1e5 N/m at 1,000 N·s/m)."""
WALL_RANGE_M = 0.05
"""A published wall lies within 50 mm of where the contact force first exceeded the threshold:
the soft preset (13 mm/N) reaches 0.5 N 6.5 mm in, and no preset is softer."""
MIN_CONTACT_SAMPLES = 3
"""Contact samples before a new contact's estimate is published (3 ms at 1 kHz)."""
WALL_CLEAR_M = 1e-3
"""Free space this far beyond the estimated wall clears it: above the 0.5 mm wall step that
counts as a perceptible change (:mod:`hapnet.core.mm.codec`), so a correction is not mistaken
for a moved wall."""
P0_COVARIANCE = np.diag([1e10, 1e2, 1e6])
"""Initial covariance: about (1e5 N/m)², (10 N)², (1e3 N·s/m)², the scales of θ₀, θ₁, θ₂."""
TRACE_MAX = float(np.trace(P0_COVARIANCE))
"""The covariance's trace is kept at most its initial one: without excitation (a hand holding
still in contact), forgetting would otherwise wind it up until one noisy sample threw the
estimate off (the usual RLS remedy of a bounded trace)."""

BoolArray = npt.NDArray[np.bool_]

MODEL_WIDTH = 3
"""Values per channel of a model sample: ``(x̂_w, K̂, B̂)``."""
WALL, STIFFNESS, DAMPING = range(MODEL_WIDTH)


class ContactEstimator:
    """RLS of ``(x̂_w, K̂, B̂)`` per channel; ``step`` takes one measured tick."""

    def __init__(self, channels: tuple[int, ...]) -> None:
        self.channels = channels
        shape = channels
        self.theta: FloatArray = np.zeros((*shape, 3))
        self.p: FloatArray = np.broadcast_to(P0_COVARIANCE, (*shape, 3, 3)).copy()
        self.x_ref: FloatArray = np.zeros(shape)
        self.touching = np.zeros(shape, dtype=np.bool_)
        self.contact_samples = np.zeros(shape, dtype=np.int64)
        self.model: FloatArray = np.zeros((MODEL_WIDTH, *shape))
        """The published model ``(x̂_w, K̂, B̂)``; ``K̂ = 0``: no wall known."""

    def step(
        self, position_m: FloatArray, velocity_m_per_s: FloatArray, force_n: FloatArray
    ) -> FloatArray:
        """One tick of measurements; returns the model to publish, shape ``(3, *channels)``."""
        x = np.asarray(position_m, dtype=np.float64)
        v = np.asarray(velocity_m_per_s, dtype=np.float64)
        f = np.asarray(force_n, dtype=np.float64)
        touching = f > CONTACT_FORCE_N
        onset = touching & ~self.touching
        if onset.any():
            self._start(onset, x, v, f)
        if touching.any():
            self._update(touching, x, v, f)
        self.contact_samples = np.where(touching, self.contact_samples + 1, 0)
        self.touching = touching
        ready = touching & (self.contact_samples >= MIN_CONTACT_SAMPLES)
        if ready.any():
            self._publish(ready)
        self._clear_if_gone(touching, x, v)
        return self.model

    def _start(self, onset: BoolArray, x: FloatArray, v: FloatArray, f: FloatArray) -> None:
        known = self.model[STIFFNESS] > 0
        prior = np.where(known, self.model[STIFFNESS], PRIOR_STIFFNESS_N_PER_M)
        self.x_ref = np.where(onset, x, self.x_ref)
        damping = np.where(known, self.model[DAMPING], 0.0)
        # The force at onset is spring and damper: a plate struck at 0.3 m/s gives B·v of
        # hundreds of newtons at micrometres of depth, so only its spring part is θ₁'s prior.
        start = np.stack([prior, f - damping * v, damping], axis=-1)
        self.theta = np.where(onset[..., np.newaxis], start, self.theta)
        self.p = np.where(onset[..., np.newaxis, np.newaxis], P0_COVARIANCE, self.p)

    def _update(self, touching: BoolArray, x: FloatArray, v: FloatArray, f: FloatArray) -> None:
        """One RLS step where ``touching``. Every sum of three products is formed as
        ``(a₀b₀ + a₂b₂) + a₁b₁``: the order numpy's ``einsum`` used here before, so results
        recorded before stay to the bit, and an order the tick's float estimator
        (:class:`hapnet.core.mm.tick.TickEstimator`) repeats exactly."""
        phi0, phi2 = x - self.x_ref, v  # φ = (x − x_ref, 1, v)
        p, theta = self.p, self.theta
        p_phi = [(p[..., i, 0] * phi0 + p[..., i, 2] * phi2) + p[..., i, 1] for i in range(3)]
        gain_den = FORGETTING + ((phi0 * p_phi[0] + phi2 * p_phi[2]) + p_phi[1])
        gain = [g / gain_den for g in p_phi]
        error = f - ((phi0 * theta[..., 0] + phi2 * theta[..., 2]) + theta[..., 1])
        updated = np.stack([theta[..., i] + gain[i] * error for i in range(3)], axis=-1)
        rows = [
            np.stack([(p[..., i, j] - gain[i] * p_phi[j]) / FORGETTING for j in range(3)], -1)
            for i in range(3)
        ]
        p_new = np.stack(rows, axis=-2)
        trace = (p_new[..., 0, 0] + p_new[..., 1, 1]) + p_new[..., 2, 2]
        p_new = p_new * np.minimum(1.0, TRACE_MAX / trace)[..., np.newaxis, np.newaxis]
        mask = touching[..., np.newaxis]
        self.theta = np.where(mask, updated, self.theta)
        self.p = np.where(mask[..., np.newaxis], p_new, self.p)

    def _publish(self, ready: BoolArray) -> None:
        """Publish the estimate where it is physical: a stiffness within bounds and a wall
        within :data:`WALL_RANGE_M` of the contact's onset. An impact's first samples, where the
        plate's damping force dwarfs its spring force, can throw the regression out of that for
        a few ticks; the last physical model stands meanwhile."""
        raw_stiffness = self.theta[..., 0]
        stiffness = np.clip(raw_stiffness, MIN_STIFFNESS_N_PER_M, MAX_STIFFNESS_N_PER_M)
        wall = self.x_ref - self.theta[..., 1] / stiffness
        damping = np.clip(self.theta[..., 2], 0.0, MAX_DAMPING_N_S_PER_M)
        physical = (
            (raw_stiffness >= MIN_STIFFNESS_N_PER_M)
            & (raw_stiffness <= MAX_STIFFNESS_N_PER_M)
            & (np.abs(wall - self.x_ref) <= WALL_RANGE_M)
        )
        ready = ready & physical
        for row, value in ((WALL, wall), (STIFFNESS, stiffness), (DAMPING, damping)):
            self.model[row] = np.where(ready, value, self.model[row])

    def _clear_if_gone(self, touching: BoolArray, x: FloatArray, v: FloatArray) -> None:
        """No contact force where the model, with its wall :data:`WALL_CLEAR_M` deeper,
        predicts more than the threshold's force: the wall is not where the model has it.

        The prediction is unilateral, as the contact is: nothing before that deeper wall. Without
        the condition the damping term alone, ``B̂·v`` at an approach of 0.15-0.38 m/s, crossed
        the threshold 1-4 mm *before* the wall and cleared a right model on the way in."""
        stiffness = self.model[STIFFNESS]
        known = stiffness > 0
        depth = x - self.model[WALL] - WALL_CLEAR_M
        predicted = stiffness * depth + self.model[DAMPING] * v
        gone = known & ~touching & (depth > 0.0) & (predicted > CONTACT_FORCE_N)
        if gone.any():
            self.model[STIFFNESS] = np.where(gone, 0.0, self.model[STIFFNESS])
            self.model[DAMPING] = np.where(gone, 0.0, self.model[DAMPING])
