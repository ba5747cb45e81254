"""mm's per-tick kernel in Python floats: the renderer, the estimator and both paths' codec.

A daemon's tick (and ``hapnet.Link.step()``) renders or estimates one sample of ``dof``
channels; on arrays each is ~40 numpy calls on one-element arrays. Here the same arithmetic runs
on floats, as :mod:`hapnet.core.tick` does for the wave codecs. An mm sample is one flat list
per tick, row-major as the wire carries it: ``width`` rows of ``dof`` values (``(x, v)`` on the
command path, ``(x̂_w, K̂, B̂)`` on the reflection path), so ``sample[row * dof + i]``.

The batch paths (the simulator's trials, ``perceive``) keep the arrays of
:mod:`hapnet.core.mm.render`, :mod:`~hapnet.core.mm.estimator` and :mod:`~hapnet.core.mm.codec`.
The two are one arithmetic: each float operation here is the one numpy performs there, in the
same order, so frames, models, forces and tanks are equal to the bit
(``tests/mm/test_tick.py`` holds them equal under hypothesis). The equations, their sources and
the reasons for each rule are in those modules' docstrings; this one repeats none of them.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from hapnet.core.codecs.base import (
    DecoderStats,
    Frame,
    FrameMode,
    check_sample_period,
)
from hapnet.core.energy import FloatArray
from hapnet.core.mm.budget import Budget
from hapnet.core.mm.codec import EXTRAPOLATION_S, REFRESH_S, MmFrameStore, Steps
from hapnet.core.mm.estimator import (
    CONTACT_FORCE_N,
    DAMPING,
    FORGETTING,
    MAX_DAMPING_N_S_PER_M,
    MAX_STIFFNESS_N_PER_M,
    MIN_CONTACT_SAMPLES,
    MIN_STIFFNESS_N_PER_M,
    MODEL_WIDTH,
    P0_COVARIANCE,
    PRIOR_STIFFNESS_N_PER_M,
    STIFFNESS,
    TRACE_MAX,
    WALL,
    WALL_CLEAR_M,
    WALL_RANGE_M,
)
from hapnet.core.mm.render import (
    DAMPING_DEPTH_M,
    RESERVE,
    SHRINK,
    TANK_MAX_J,
    UNSEEN_REACH_M,
    RenderLimits,
)
from hapnet.core.tick import TickLedger, TickPlay
from hapnet.errors import InputError

Floats = list[float]
_MAX_FLOAT = 1.7976931348623157e308
"""What ``np.nan_to_num`` makes of ``-inf``."""
_P0_ROWS: tuple[tuple[float, ...], ...] = tuple(tuple(row) for row in P0_COVARIANCE.tolist())


def _divide(a: float, b: float) -> float:
    """``a / b`` as numpy divides: ``±inf`` or ``nan`` for ``b == 0``, not ZeroDivisionError
    (the tick must not die on a degenerate regression; the array estimator gets the same)."""
    if b != 0.0:
        return a / b
    if a == 0.0 or math.isnan(a):
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


def _minimum(a: float, b: float) -> float:
    """``np.minimum``: ``nan`` if either is ``nan``."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return a if a <= b else b


def _clip(value: float, low: float, high: float) -> float:
    """``np.clip``: ``minimum(maximum(value, low), high)``."""
    return min(max(value, low), high)


class TickRenderer:
    """:class:`~hapnet.core.mm.render.ModelRenderer` for one side's ``dof`` channels in floats.
    ``step(model, x, v)`` takes the flat model and lists of ``dof`` floats."""

    def __init__(self, limits: RenderLimits, dof: int) -> None:
        self.limits = limits
        self.dof = dof
        self.tank_j: Floats = [0.0] * dof
        self.rendered_stiffness_n_per_m: Floats = [0.0] * dof
        self.observed_j: Floats = [0.0] * dof
        self.model: Floats = [0.0] * (MODEL_WIDTH * dof)
        self.surface_m: Floats = [math.inf] * dof
        self._held_force_n: Floats = [0.0] * dof
        self._held_from_m: Floats | None = None
        self._moved_m: Floats = [0.0] * dof
        self._moved_before_m: Floats = [0.0] * dof
        self._stiffness_cap = 2.0 * limits.device_damping_n_s_per_m / limits.ts_s
        self._damping_cap = 0.5 * limits.device_mass_kg / limits.ts_s

    def _stiffness(self, estimate: float) -> float:
        """:meth:`RenderLimits.stiffness` for one channel."""
        bounded = min(estimate, self._stiffness_cap)
        added = self.limits.added_compliance_m_per_n
        if added == 0.0:
            return bounded
        return 1.0 / (1.0 / bounded + added) if bounded > 0 else 0.0

    def _damping(self, estimate: float, stiffness: float, rendered: float) -> float:
        """:meth:`RenderLimits.damping` for one channel."""
        ratio = math.sqrt(rendered / stiffness) if stiffness > 0 else 0.0
        return min(estimate * ratio, self._damping_cap)

    def _model_force(self, model: Sequence[float], x: Floats, v: Floats) -> Floats:
        """:meth:`ModelRenderer.model_force`, channel by channel."""
        dof, limit = self.dof, self.limits.max_force_n
        kept = list(model)
        forces: Floats = []
        for i in range(dof):
            xi, surface = x[i], self.surface_m[i]
            touching = math.isfinite(surface) and xi > surface
            if touching:
                kept[WALL * dof + i] = self.model[WALL * dof + i]
            wall, k_est = kept[WALL * dof + i], kept[STIFFNESS * dof + i]
            before = self.rendered_stiffness_n_per_m[i]
            stiffness = self._stiffness(k_est)
            if touching and stiffness > before:
                level = xi - before * (xi - surface) / stiffness
                held = max(surface, level)
            else:
                held = surface
            damping = self._damping(kept[DAMPING * dof + i], k_est, stiffness)
            self.rendered_stiffness_n_per_m[i] = stiffness
            surface = held if touching else max(wall, min(surface, xi))
            if not stiffness > 0:
                surface = math.inf
            self.surface_m[i] = surface
            depth = xi - (xi if math.isinf(surface) else surface)
            damping = damping * _clip(depth / DAMPING_DEPTH_M, 0.0, 1.0)
            force = max(0.0, stiffness * depth + damping * v[i]) if stiffness > 0 < depth else 0.0
            forces.append(_clip(force, -limit, limit))
        self.model = kept
        return forces

    def step(self, model: Sequence[float], x: Floats, v: Floats) -> tuple[Floats, Floats]:
        """:meth:`ModelRenderer.step`: ``(force displayed, force the model asked for)``."""
        held_from = self._held_from_m
        if held_from is not None:
            for i in range(self.dof):
                moved = x[i] - held_from[i]
                work = self._held_force_n[i] * moved
                self.observed_j[i] = self.observed_j[i] + work
                self.tank_j[i] = min(self.tank_j[i] + work, TANK_MAX_J)
                self._moved_before_m[i], self._moved_m[i] = self._moved_m[i], moved
        wanted = self._model_force(model, x, v)
        ts = self.limits.ts_s
        forces: Floats = []
        for i, want in enumerate(wanted):
            moved, before = self._moved_m[i], self._moved_before_m[i]
            reach = RESERVE * (min(ts * v[i], min(moved, 2.0 * moved - before)) - UNSEEN_REACH_M)
            returned = want * reach
            tank = self.tank_j[i]
            if returned < 0.0 and tank + returned < 0.0:
                paid = -tank / reach * SHRINK
                if math.isnan(paid) or paid == math.inf:
                    paid = 0.0
                elif paid == -math.inf:
                    paid = -_MAX_FLOAT
                forces.append(_clip(paid, 0.0, want))
            else:
                forces.append(want)
        self._held_force_n = forces
        self._held_from_m = list(x)
        return forces, wanted

    def release(self, x: Floats | None) -> None:
        """:meth:`ModelRenderer.release`."""
        held_from = self._held_from_m
        if held_from is None:
            return
        dof = self.dof
        if x is None:
            self.tank_j = [0.0] * dof
        else:
            for i in range(dof):
                work = self._held_force_n[i] * (x[i] - held_from[i])
                self.observed_j[i] = self.observed_j[i] + work
                self.tank_j[i] = min(self.tank_j[i] + work, TANK_MAX_J)
        self._held_force_n = [0.0] * dof
        self._held_from_m = None
        self._moved_m = [0.0] * dof
        self._moved_before_m = [0.0] * dof


class TickEstimator:
    """:class:`~hapnet.core.mm.estimator.ContactEstimator` for ``dof`` channels in floats;
    :attr:`model` is the flat published model."""

    def __init__(self, dof: int) -> None:
        self.dof = dof
        self.theta: list[Floats] = [[0.0, 0.0, 0.0] for _ in range(dof)]
        self.p: list[list[Floats]] = [[list(row) for row in _P0_ROWS] for _ in range(dof)]
        self.x_ref: Floats = [0.0] * dof
        self.touching: list[bool] = [False] * dof
        self.contact_samples: list[int] = [0] * dof
        self.model: Floats = [0.0] * (MODEL_WIDTH * dof)

    def step(self, position_m: Floats, velocity_m_per_s: Floats, force_n: Floats) -> Floats:
        """One tick of measurements; returns the model to publish (flat, the live list)."""
        for i in range(self.dof):
            x, v, f = position_m[i], velocity_m_per_s[i], force_n[i]
            touching = f > CONTACT_FORCE_N
            if touching and not self.touching[i]:
                self._start(i, x, v, f)
            if touching:
                self._update(i, x, v, f)
            self.contact_samples[i] = self.contact_samples[i] + 1 if touching else 0
            self.touching[i] = touching
            if touching and self.contact_samples[i] >= MIN_CONTACT_SAMPLES:
                self._publish(i)
            self._clear_if_gone(i, touching, x, v)
        return self.model

    def _start(self, i: int, x: float, v: float, f: float) -> None:
        dof, model = self.dof, self.model
        stiffness = model[STIFFNESS * dof + i]
        known = stiffness > 0
        prior = stiffness if known else PRIOR_STIFFNESS_N_PER_M
        damping = model[DAMPING * dof + i] if known else 0.0
        self.x_ref[i] = x
        self.theta[i] = [prior, f - damping * v, damping]
        self.p[i] = [list(row) for row in _P0_ROWS]

    def _update(self, i: int, x: float, v: float, f: float) -> None:
        """:meth:`ContactEstimator._update`: each sum of three as ``(a₀b₀ + a₂b₂) + a₁b₁``."""
        phi0, phi2 = x - self.x_ref[i], v
        p, theta = self.p[i], self.theta[i]
        p_phi = [(row[0] * phi0 + row[2] * phi2) + row[1] for row in p]
        den = FORGETTING + ((phi0 * p_phi[0] + phi2 * p_phi[2]) + p_phi[1])
        gain = [_divide(g, den) for g in p_phi]
        error = f - ((phi0 * theta[0] + phi2 * theta[2]) + theta[1])
        self.theta[i] = [theta[r] + gain[r] * error for r in range(3)]
        rows = [[(p[r][c] - gain[r] * p_phi[c]) / FORGETTING for c in range(3)] for r in range(3)]
        scale = _minimum(1.0, _divide(TRACE_MAX, (rows[0][0] + rows[1][1]) + rows[2][2]))
        self.p[i] = [[value * scale for value in row] for row in rows]

    def _publish(self, i: int) -> None:
        theta, x_ref = self.theta[i], self.x_ref[i]
        raw_stiffness = theta[0]
        stiffness = _clip(raw_stiffness, MIN_STIFFNESS_N_PER_M, MAX_STIFFNESS_N_PER_M)
        wall = x_ref - theta[1] / stiffness
        physical = (
            MIN_STIFFNESS_N_PER_M <= raw_stiffness <= MAX_STIFFNESS_N_PER_M
            and abs(wall - x_ref) <= WALL_RANGE_M
        )
        if physical:
            dof = self.dof
            self.model[WALL * dof + i] = wall
            self.model[STIFFNESS * dof + i] = stiffness
            self.model[DAMPING * dof + i] = _clip(theta[2], 0.0, MAX_DAMPING_N_S_PER_M)

    def _clear_if_gone(self, i: int, touching: bool, x: float, v: float) -> None:
        dof, model = self.dof, self.model
        stiffness = model[STIFFNESS * dof + i]
        if touching or not stiffness > 0:
            return
        depth = x - model[WALL * dof + i] - WALL_CLEAR_M
        predicted = stiffness * depth + model[DAMPING * dof + i] * v
        if depth > 0.0 and predicted > CONTACT_FORCE_N:
            model[STIFFNESS * dof + i] = 0.0
            model[DAMPING * dof + i] = 0.0


def changed(steps: Steps, model: Sequence[float], sent: Sequence[float], dof: int) -> list[bool]:
    """:meth:`Steps.changed` per channel of flat models."""
    out = []
    for i in range(dof):
        k, k_sent = model[STIFFNESS * dof + i], sent[STIFFNESS * dof + i]
        if (k > 0) != (k_sent > 0):
            out.append(True)
            continue
        if not (k > 0 and k_sent > 0):
            out.append(False)
            continue
        c, c_sent = 1.0 / k, 1.0 / k_sent
        softer = abs(c - c_sent) > steps.compliance_fraction * max(
            c_sent, steps.compliance_floor_m_per_n
        )
        moved = abs(model[WALL * dof + i] - sent[WALL * dof + i]) > steps.wall_m
        b, b_sent = model[DAMPING * dof + i], sent[DAMPING * dof + i]
        damped = abs(b - b_sent) > max(
            steps.damping_fraction * b_sent, steps.damping_floor_n_s_per_m
        )
        out.append(softer or moved or damped)
    return out


class TickMmEncoder:
    """:class:`~hapnet.core.mm.codec.MmEncoder` for one device's ``dof`` channels in floats
    (one bucket, every datagram carries all of them): ``step`` takes one flat sample."""

    lead = 0
    margin_rises_between_frames = True
    """No power variables cross: ``E_in`` and ``E_out`` stay 0, so the margin never moves."""

    def __init__(
        self, width: int, budget: Budget, dof: int, ts_s: float, steps: Steps | None = None
    ) -> None:
        self.width = width
        self.budget = budget
        self.k = budget.k
        self.dof = dof
        self.ts_s = check_sample_period(ts_s)
        self.steps = steps
        """None: the command path (send at every chance); else the reflection path's rule."""
        self.tokens = 0.0
        self.samples_in = 0
        self.energy_in_j: Floats = [0.0] * dof
        self.energy_out_j: Floats = [0.0] * dof
        self.sent: Floats = [0.0] * (width * dof)
        self._sent_at = -(10**9)
        self._refresh_ticks = max(1, round(REFRESH_S / self.ts_s))
        mode = FrameMode.STATE if steps is None else FrameMode.MODEL
        self._modes = bytes([mode] * dof)
        self._zero_energy = (0.0,) * dof

    def _checked(self, sample: Floats | FloatArray) -> Floats:
        flat = np.ravel(sample) if isinstance(sample, np.ndarray) else sample
        try:
            values = [float(v) for v in flat]
        except (TypeError, ValueError) as exc:
            raise InputError(f"an mm sample that is not numbers: {exc}") from None
        if len(values) != self.width * self.dof or not all(map(math.isfinite, values)):
            raise InputError(
                f"an mm sample of {len(values)} values; expected {self.width * self.dof} "
                f"({self.width} per DoF, {self.dof} DoF), finite"
            )
        return values

    def step(self, sample: Floats | FloatArray) -> Frame | None:
        """Absorb one flat sample; the frame emitted, if any."""
        values = self._checked(sample)
        n = self.samples_in
        self.samples_in = n + 1
        budget = self.budget
        cost = float(budget.path_bytes(n))
        rate = budget.rate_bytes(n)
        self.tokens = min(self.tokens + rate, budget.burst_datagrams * cost)
        if not self.tokens >= cost:
            return None
        modes = self._modes
        if self.steps is not None:
            moved = changed(self.steps, values, self.sent, self.dof)
            if not (any(moved) or n - self._sent_at >= self._refresh_ticks):
                return None
            if not all(moved):
                # Unchanged channels repeat what they last sent (MmEncoder's rule).
                dof = self.dof
                for i, new in enumerate(moved):
                    if not new:
                        for row in range(self.width):
                            values[row * dof + i] = self.sent[row * dof + i]
                modes = bytes(FrameMode.MODEL if new else FrameMode.REFRESH for new in moved)
        self.sent = values
        self._sent_at = n
        self.tokens = self.tokens - cost
        return Frame.of_floats(n, tuple(values), self._zero_energy, modes)

    def run(self, samples: FloatArray) -> list[Frame]:
        """Absorb each flat sample in turn (a skip); the frames emitted, in order."""
        frames = []
        for sample in samples:
            frame = self.step(sample)
            if frame is not None:
                frames.append(frame)
        return frames


class TickMmDecoder(MmFrameStore):
    """:class:`~hapnet.core.mm.codec.MmDecoder` for ``dof`` channels in floats, behind
    :class:`~hapnet.core.tick.HoldDecoder`'s interface: ``play`` gives one flat sample (the
    frame store is theirs, :class:`~hapnet.core.mm.codec.MmFrameStore`)."""

    def __init__(
        self,
        width: int,
        dof: int,
        ts_s: float,
        command: bool,
        max_samples_ahead: int = 4096,
        max_frames: int = 256,
    ) -> None:
        self.width = width
        self.dof = dof
        self.ts_s = check_sample_period(ts_s)
        self.command = command
        self.max_samples_ahead = max_samples_ahead
        self.max_frames = max_frames
        self.ledger = TickLedger(dof)
        """Never granted, never spent: no power variables on this path."""
        self.stats = DecoderStats()
        self.next_sample = 0
        self._frames: dict[int, Frame] = {}
        self._values: Floats = [0.0] * (width * dof)
        self._first: list[int] = [-1] * dof
        self._seen: set[int] = set()
        self._seen_order: deque[int] = deque()
        self._last: Floats = [0.0] * (width * dof)
        self._horizon = round(EXTRAPOLATION_S / self.ts_s)

    def _sample_shape(self) -> tuple[int, ...]:
        return (self.width, self.dof)

    def _adopt(self, frame: Frame) -> None:
        n, dof = frame.first_sample, self.dof
        flat, modes = frame.flat_values(), frame.mode_bytes()
        for i in range(dof):
            if modes[i] != FrameMode.KEEP and n > self._first[i]:
                for row in range(self.width):
                    self._values[row * dof + i] = flat[row * dof + i]
                self._first[i] = n

    def play(self) -> TickPlay:
        """The next sample (:meth:`MmDecoder.play` of one)."""
        n = self.next_sample
        frame = self._frames.pop(n, None)
        if frame is not None:
            self._adopt(frame)
        dof, first = self.dof, self._first
        out = [0.0] * (self.width * dof)
        held = max(first) < 0
        if not held:
            values, horizon = self._values, self._horizon
            for i in range(dof):
                if first[i] < 0:
                    continue
                if self.command:
                    offset = n - first[i]
                    velocity = values[dof + i]
                    out[i] = values[i] + velocity * float(min(offset, horizon)) * self.ts_s
                    out[dof + i] = velocity if offset < horizon else 0.0
                else:
                    for row in range(self.width):
                        out[row * dof + i] = values[row * dof + i]
            if frame is None:
                self.stats.samples_extrapolated += 1
        self.next_sample = n + 1
        self._last = out
        self.stats.samples_played += 1
        self.stats.samples_held += held
        return TickPlay(out, 0, held)

    def repeat(self) -> TickPlay:
        """The last output once more without advancing (a backward slip)."""
        self.stats.samples_held += 1
        return TickPlay(list(self._last), 0, True)
