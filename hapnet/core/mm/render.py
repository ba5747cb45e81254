"""The operator's local rendering of the received model (DESIGN.md §10).

At every tick the measured HSI position ``x`` and velocity ``v`` give the force of the unilateral
spring-damper the teleoperator last described: ``f = K_r·(x − x̂_w) + B_r·v`` while the hand is
beyond the wall and ``f > 0``, else 0. Two things keep the one-port the hand touches passive,
whatever model arrives and whenever:

1. **What the device can render.** Stiffness: Colgate & Schenkel 1997 (*Passivity of a class of
   sampled-data systems*): a virtual spring ``K`` sampled at ``T`` with zero-order hold is
   passive when the device's own damping ``b > K·T/2``, so ``K_r = min(K̂, 2·b/T)`` with the
   declared ``b`` (:data:`DEVICE_DAMPING_N_S_PER_M`). Damping: their bound's ``|B|`` term is for a
   velocity differenced from positions; hapnet's devices report a measured velocity, and a
   damper on it is limited instead by the moving mass (explicit Euler on ``m`` needs
   ``B·T/m < 2``; ``B_r ≤ m/(2T)`` keeps a factor 4 from that, with the declared
   :data:`DEVICE_MASS_KG`), and a capped stiffness keeps the contact's damping ratio
   (``B_r = B̂·√(K_r/K̂)``). This bound is hapnet's, not the literature's: the tank below is what
   guarantees the observed passivity either way.
2. **An energy tank** (Hannaford & Ryu 2002, *Time-domain passivity control of haptic
   interfaces*, IEEE T-RA 18(1)), on the energy a zero-order hold really exchanges (Ryu, Kim &
   Hannaford 2004: the force is held over the tick, so the energy that flows is the held force
   times the displacement): ``E(n) = Σ f[k]·(x[k+1] − x[k])`` over the ticks measured so far,
   the energy the rendered model has absorbed from the hand. Before a force is displayed the
   controller predicts the coming tick's displacement at its most outward (:meth:`_reach`:
   the least of ``T·v``, the last displacement, and the last extrapolated at constant
   acceleration) and checks that the tank can pay :data:`RESERVE` times what the push would
   return over it; if not (a stiffer model or a moved wall arriving while the hand is pressed
   in, or the sampled spring's own surplus) the force is reduced to what the tank can pay, as
   the time-domain passivity controller's variable damper does. An update made in contact is
   paid from the tank, and no update, loss, reordering or delay of the network can make the
   operator's side active. ``E(n) ≥ 0`` holds at every tick as long as the hand moves out no
   more than twice as far in a tick as predicted (:data:`UNSEEN_REACH_M` included): under the
   simulator's hand in every hypothesis case and every perceive trial (docs/mm.md), not for
   any motion whatever. The tank is capped (:data:`TANK_MAX_J`).

**Updates in contact keep the force continuous; a missed surface is met where the hand is.**
The wall a press met is the one rendered until the hand leaves the surface; a newer one takes
over then, so no update moves the surface into a pressing hand. A stiffer model under a pressing
hand takes over at once at the force it had (the surface comes up to where the new spring gives
that force: the stored energy falls, ``½F²/K``), and a softer one at once (less force).

A model that arrives while the hand is already past its wall (the first contact, before the
teleoperator's estimate reached the operator; at 40:1 that is tens of millimetres) would
otherwise strike with ``K·depth`` at once: its surface starts at the hand and follows it out as
it withdraws, until it reaches the model's wall. The surface never moves into the hand, so it
does no work on it. Three earlier rules failed; docs/findings.md has their numbers:

- closing the surface on the hand at 50 mm/s stored spring energy no one had put in, which the
  tank then refused to return, so the force chattered (0.58 µm at the handle, p90 of a rigid
  batch);
- taking outward moves at once and deferring inward ones ratcheted the plate's noisy wall
  outward (rigid force error 9-16 N);
- blending a stiffer model in over 50 ms under a hand 35-60 mm deep drove the force to the
  312 N clip.

The tank counts the held force's energy, not ``T·Σ f[n]·v[n]`` (Hannaford and Ryu's pairing
of the force with the velocity it was computed from): a hand accelerating out of a stiff spring
moves further in a tick than ``T·v[n]``, and that observer misses the sampled wall's surplus
(docs/findings.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.core.mm.estimator import DAMPING, STIFFNESS, WALL

DEVICE_DAMPING_N_S_PER_M = 5.0
"""The damping the stiffness bound counts on: the least a grasping hand brings (5 N·s/m, the
least arm damping of hapnet's simulated cohort, from Kuchenbecker et al. 2003; docs/perceive.md),
the HSI's own friction being compensated to 0. It allows at most 2·5/T = 10 kN/m at 1 kHz, near
raw's displayed plate stiffness (9.2 kN/m, docs/results.md) by coincidence, not by matching."""
DEVICE_MASS_KG = 2.5
"""The moving mass the damping bound counts on: the HSI carriage alone (the paper's rig; the
hand's mass only adds to it), so at most 1,250 N·s/m at 1 kHz: the plate's 1,000 N·s/m fits."""
TANK_MAX_J = 1.0
"""The most energy the tank holds: above the 0.65 J a 10 N press stores in the softest
environment (13 mm/N), so a normal press gets all its stored energy back, while what the damper
dissipated over a long session cannot be returned later in one burst (Franken et al. 2011 bound
their tank for the same reason)."""
DAMPING_DEPTH_M = 1e-3
"""The rendered damping grows from 0 at the surface to its full value 1 mm in (Hunt & Crossley
1975, *Coefficient of restitution interpreted as damping in vibroimpact*: contact damping in
proportion to depth, so the force is continuous at impact; hapnet keeps Kelvin-Voigt beyond
1 mm, where the estimate's B̂ was fitted)."""
RESERVE = 2.0
"""The tank pays a push only for twice the coming tick's predicted outward motion
(:meth:`ModelRenderer._reach`), so a hand that moves out up to twice as far as predicted still
finds it ≥ 0 (docs/findings.md has the case that needed it)."""
UNSEEN_REACH_M = 1e-6
"""Outward motion in a tick that no prediction from the past can see, added to it: a hand at
rest starting out at 2 m/s² (an arm of 400 N/m pulling a 3 kg hand and carriage 15 mm) moves
0.5-1 µm in its first tick."""
SHRINK = 1.0 - 1e-12
"""A push paid to the edge of the tank is shrunk by one part in 10¹², to stay inside it."""


@dataclass(frozen=True, slots=True)
class RenderLimits:
    """What the rendering may display."""

    ts_s: float
    device_damping_n_s_per_m: float = DEVICE_DAMPING_N_S_PER_M
    max_force_n: float = 40.0
    device_mass_kg: float = DEVICE_MASS_KG
    added_compliance_m_per_n: float = 0.0
    """A declared compliance rendered in series with the model (0: none), to match what the
    wave link's raw standard displays: only when the user says so (``hapnet perceive``/
    ``simulate --mm-added-compliance-mm-per-n``), and docs/mm.md measures it both ways."""

    def stiffness(self, estimate: FloatArray) -> FloatArray:
        """``K_r = min(K̂, 2·b/T)`` (bound 1), in series with the added compliance."""
        bounded = np.minimum(estimate, 2.0 * self.device_damping_n_s_per_m / self.ts_s)
        if self.added_compliance_m_per_n == 0.0:
            return bounded
        with np.errstate(divide="ignore"):
            series: FloatArray = np.where(
                bounded > 0, 1.0 / (1.0 / bounded + self.added_compliance_m_per_n), 0.0
            )
        return series

    def damping(
        self, estimate: FloatArray, stiffness: FloatArray, rendered: FloatArray
    ) -> FloatArray:
        """``B_r = min(B̂·√(K_r/K̂), m/(2T))``: a contact whose stiffness is capped keeps its
        damping ratio (the plate's critical damping at 1e5 N/m is 1,000 N·s/m; at the 10 kN/m
        rendered it is 316, not a 1,000 N·s/m blow at every touch), within bound 1."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(stiffness > 0, np.sqrt(rendered / stiffness), 0.0)
        return np.minimum(estimate * ratio, 0.5 * self.device_mass_kg / self.ts_s)


@dataclass(slots=True)
class Rendered:
    """What one tick rendered, per channel."""

    force_n: FloatArray
    model_force_n: FloatArray
    """The force the model asked for, before the tank's controller."""
    tank_j: FloatArray


class ModelRenderer:
    """The rendered model and its tank, per channel."""

    def __init__(self, limits: RenderLimits, channels: tuple[int, ...]) -> None:
        self.limits = limits
        self.tank_j: FloatArray = np.zeros(channels)
        """The passivity observer: the energy the held forces have exchanged with the hand up
        to the last measured position, ``Σ f[k]·(x[k+1] − x[k])``, capped."""
        self.rendered_stiffness_n_per_m: FloatArray = np.zeros(channels)
        """``K_r`` of the last tick (bound 1 applied)."""
        self.observed_j: FloatArray = np.zeros(channels)
        """The same zero-order-hold energy, uncapped (the tank is this, less what the cap let
        go)."""
        self._held_force_n: FloatArray = np.zeros(channels)
        """The force displayed since the last step, held until this one."""
        self._held_from_m: FloatArray | None = None
        """The position that force was displayed from (None: nothing displayed yet)."""
        self._moved_m: FloatArray = np.zeros(channels)
        """The displacement the last held force saw."""
        self._moved_before_m: FloatArray = np.zeros(channels)
        """The displacement the one before saw."""
        self.model: FloatArray = np.zeros((3, *channels))
        """The model rendered: the received one, except that while the hand presses the
        surface the wall it met is kept to the press's end."""
        self.surface_m: FloatArray = np.full(channels, np.inf)
        """The rendered surface (``inf``: none): the model's wall, or the hand's position while
        the hand is past that wall and has not withdrawn to it."""

    def model_force(self, model: FloatArray, x: FloatArray, v: FloatArray) -> FloatArray:
        """The unilateral spring-damper's force, bound 1 applied, clipped to the force limit."""
        touching = np.isfinite(self.surface_m) & (x > self.surface_m)
        # While the hand presses the surface, a new wall waits until it leaves it.
        model = model.copy()
        model[WALL] = np.where(touching, self.model[WALL], model[WALL])
        before = self.rendered_stiffness_n_per_m
        stiffness = self.limits.stiffness(model[STIFFNESS])
        # A stiffer spring under a pressing hand keeps the force it had: the surface comes up
        # to where the new spring gives it (and then follows the hand out to the wall).
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            level = x - before * (x - self.surface_m) / stiffness
        stiffer = touching & (stiffness > before)
        held = np.where(stiffer, np.maximum(self.surface_m, level), self.surface_m)
        self.model = model
        damping = self.limits.damping(model[DAMPING], model[STIFFNESS], stiffness)
        self.rendered_stiffness_n_per_m = stiffness
        free = np.maximum(model[WALL], np.minimum(self.surface_m, x))
        surface = np.where(touching, held, free)
        self.surface_m = np.where(stiffness > 0, surface, np.inf)
        depth = x - np.where(np.isinf(self.surface_m), x, self.surface_m)
        # Damping that vanishes at zero depth (Hunt & Crossley 1975): a Kelvin-Voigt damper
        # strikes a hand arriving at 0.24 m/s with B·v at once (147 N at 0.3 mm depth, nearly
        # all of it damping, in one perceive trial), a blow no contact of real bodies has.
        damping = damping * np.clip(depth / DAMPING_DEPTH_M, 0.0, 1.0)
        force = np.where(
            (stiffness > 0) & (depth > 0), np.maximum(0.0, stiffness * depth + damping * v), 0.0
        )
        limit = self.limits.max_force_n
        clipped: FloatArray = np.clip(force, -limit, limit)
        return clipped

    def step(self, model: FloatArray, x: FloatArray, v: FloatArray) -> Rendered:
        """The force to display this tick for ``model`` at the measured ``x``, ``v``.

        First the tank is paid the work the force held since the last step did over the motion
        measured since (zero-order hold: ``f[n−1]·(x[n] − x[n−1])``). Then the model's force is
        cut, if need be, to what the tank can pay over the coming tick's motion, predicted at
        its most outward (:meth:`_reach`): pushes only, never beyond what the model asks."""
        if self._held_from_m is not None:
            moved = x - self._held_from_m
            work = self._held_force_n * moved
            self.observed_j = self.observed_j + work
            self.tank_j = np.minimum(self.tank_j + work, TANK_MAX_J)
            self._moved_before_m, self._moved_m = self._moved_m, moved
        wanted = self.model_force(model, x, v)
        reach = RESERVE * self._reach(v)
        returned = wanted * reach
        short = (returned < 0.0) & (self.tank_j + returned < 0.0)
        if short.any():
            # Pay what the tank holds for RESERVE times the predicted motion, no more (the
            # variable damper of TDPA); nothing once a motion beyond it left the tank short.
            with np.errstate(divide="ignore", invalid="ignore"):
                paid = np.nan_to_num(-self.tank_j / reach * SHRINK, nan=0.0, posinf=0.0)
            force = np.where(short, np.clip(paid, 0.0, wanted), wanted)
        else:
            force = wanted
        self._held_force_n = force
        self._held_from_m = np.array(x, dtype=np.float64, copy=True)
        return Rendered(force, wanted, self.tank_j.copy())

    def release(self, x: FloatArray | None) -> None:
        """Display nothing from now on (the safe state, a fault's recovery): the force held
        since the last step is settled over the motion to ``x``; unmeasured (None), what it did
        is unknown to any observer, so the tank is emptied and nothing stored before can be
        returned after it. Nothing to do while nothing is displayed."""
        if self._held_from_m is None:
            return
        if x is None:
            self.tank_j = np.zeros_like(self.tank_j)
        else:
            work = self._held_force_n * (x - self._held_from_m)
            self.observed_j = self.observed_j + work
            self.tank_j = np.minimum(self.tank_j + work, TANK_MAX_J)
        self._held_force_n = np.zeros_like(self.tank_j)
        self._held_from_m = None
        self._moved_m = np.zeros_like(self.tank_j)
        self._moved_before_m = np.zeros_like(self.tank_j)

    def _reach(self, v: FloatArray) -> FloatArray:
        """The coming tick's displacement, predicted at its most outward (the direction in
        which a push returns energy): the least of ``T·v`` and the last displacement
        extrapolated at constant velocity and at constant acceleration, less
        :data:`UNSEEN_REACH_M`. A hand accelerating
        outward as a spring lets it go moves further than ``T·v[n]``, which is why an observer
        pairing ``f[n]`` with ``v[n]·T`` overstates what the hand put in."""
        ts = self.limits.ts_s
        moved, before = self._moved_m, self._moved_before_m
        reach: FloatArray = np.minimum(ts * v, np.minimum(moved, 2.0 * moved - before))
        return reach - UNSEEN_REACH_M
