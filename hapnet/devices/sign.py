"""Whether a device keeps the protocol's sign of force, checked from its own measurements (pure).

The device protocol fixes one sign (docs/devices.md §Convention): the operator's ``actuate``
takes the force the device puts on the hand, the teleoperator's ``measure`` gives the force the
environment puts on the robot, both along +axis. A module that has either the other way round
closes a positive feedback loop: the wave port's damper becomes a negative damper and the
contact a negative spring, and the loop runs to its limits while the channel, which is credited
with what the port claims, stays passive. Each side checks the physics it can see:

* **Operator, Newton at the handle** (:class:`HandleResponse`): a force step ``ΔF`` applied
  during a tick changes the handle's acceleration by ``ΔF/m`` with the same sign, whatever holds
  the handle (the arm's spring and damper act through the position and velocity, a tick later
  and a factor ``B·Ts/m`` ≈ 0.01 smaller). The check correlates each tick's force step with the
  next tick's change of velocity increment over an exponential window; a clearly negative
  correlation, once the force has moved enough to tell, is a reversed sign.
* **Teleoperator, a passive environment** (:class:`ContactWork`): in contact (the measured force
  above the sensor's noise), the work the robot has done on what it touches since the start,
  ``W = Σ f_t·Δx``, is the energy stored plus the energy dissipated, never below zero. A
  reversed force reads every press as negative work: ``W ≈ −Σ|f_t·Δx|``. The check trips when
  ``W`` is below half of minus the gross work for a sustained time; a stiff plate's rebound,
  which a tick's sampling can show as negative work, lasts a few ticks (at most 14 on the
  simulated 10⁵ N/m plate at 1 kHz, raw and eDS at 0-20 ms), not 25.

Both are measured on the simulated plants behind the adapters (``bench/bench_devices.py
--signs``; docs/devices.md §Convention): no trip with the right sign in 48 runs (wave codecs and
mm), and the wrong sign on either side caught within 28 ms of the first contact in every contact
run but one (87 ms), some before any contact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

HANDLE_WINDOW_S = 0.02
"""The correlation's exponential window: 20 ticks at 1 kHz, enough steps to judge, short enough
to decide within tens of ms."""
HANDLE_EXCITATION_N = 0.02
"""The force steps must vary by at least this much (their standard deviation over the window, N
per tick) before the sign is judged: below it the velocity's response to them is lost in the
arm's."""
HANDLE_TRIP_CORRELATION = -0.5
"""A correlation below this is a reversed sign. With the right sign the lowest seen on the
simulated plants (uncentred, while choosing this) was +0.58; with the wrong one, −0.998."""

CONTACT_FLOOR_N = 0.2
"""Below this force the probe is out of contact and its motion adds no work. Above a force
sensor's noise (a few 0.01 N for a 6-axis F/T sensor at 1 kHz), below any press felt."""
CONTACT_MIN_WORK_J = 1e-4
"""The gross work in contact before the sign is judged (0.1 mJ: a 1.6 mm press into the soft
77 N/m spring)."""
CONTACT_TRIP_FRACTION = 0.5
"""``W < −fraction · Σ|f_t·Δx|``: a passive environment never shows a negative ``W``; sampling
a stiff contact's rebound can, briefly."""
CONTACT_TRIP_S = 0.025
"""How long the negative work must last: longer than a stiff plate's rebound (14 ticks at most on
the simulated plate, measured while choosing this), short enough to trip within 50 ms."""


class HandleResponse:
    """Newton at the handle, per DoF: :meth:`observe` each tick's measured velocity, then
    :meth:`applied` the force the device was told to put on the hand during that tick.

    The statistics are centred on the window's means: a smooth ramp of force (a steady press)
    has steps that hardly vary and says nothing of the sign, while the hand's own motion
    changes the velocity steps; only the force steps' variation around their trend is judged.
    """

    def __init__(self, dof: int, ts_s: float) -> None:
        self.dof = dof
        self.ts_s = ts_s
        self._decay = math.exp(-ts_s / HANDLE_WINDOW_S)
        nan = [math.nan] * dof
        self._velocity = [nan, nan]  # v[n-1], v[n-2]
        self._force = [nan, nan]  # F[n-1], F[n-2]
        # Per DoF, exponentially weighted: weight, Σx, Σy, Σxy, Σx², Σy².
        self._sums = [[0.0] * 6 for _ in range(dof)]

    def observe(self, velocity_m_per_s: Sequence[float]) -> int | None:
        """Take the velocity measured at this tick; the DoF whose sign is reversed, if one is."""
        v1, v2 = self._velocity
        f1, f2 = self._force
        reversed_dof = None
        d = self._decay
        for i, v in enumerate(velocity_m_per_s):
            # dF of the last tick against the change of the velocity step it caused.
            x, y = f1[i] - f2[i], (v - v1[i]) - (v1[i] - v2[i])
            if x != x or y != y:
                continue  # NaN: the first ticks, not yet three velocities and two forces
            s = self._sums[i]  # the same six sums, unrolled (this runs every tick)
            s[0] = d * s[0] + 1.0
            s[1] = d * s[1] + x
            s[2] = d * s[2] + y
            s[3] = d * s[3] + x * y
            s[4] = d * s[4] + x * x
            s[5] = d * s[5] + y * y
            if reversed_dof is None:
                correlation, spread = _centred(s)
                if spread >= HANDLE_EXCITATION_N and correlation < HANDLE_TRIP_CORRELATION:
                    reversed_dof = i
        self._velocity = [list(velocity_m_per_s), v1]
        return reversed_dof

    def applied(self, force_on_hand_n: Sequence[float]) -> None:
        """The force the device was told to put on the hand this tick (after :meth:`observe`)."""
        self._force = [list(force_on_hand_n), self._force[0]]

    def correlation(self, dof: int = 0) -> float:
        """The window's correlation of force steps with the handle's response (NaN: none yet)."""
        return _centred(self._sums[dof])[0]


def _centred(sums: list[float]) -> tuple[float, float]:
    """The weighted correlation of x and y about their means, and x's standard deviation."""
    weight, sx, sy, sxy, sxx, syy = sums
    if weight <= 0.0:
        return math.nan, 0.0
    mx, my = sx / weight, sy / weight
    cxy = sxy / weight - mx * my
    vx, vy = sxx / weight - mx * mx, syy / weight - my * my
    if vx <= 0.0 or vy <= 0.0:
        return math.nan, 0.0
    return cxy / math.sqrt(vx * vy), math.sqrt(vx)


class ContactWork:
    """A passive environment, per DoF: :meth:`observe` each tick's measured position and the
    force the robot puts on the environment (``f_t``, the channel's sign).

    The work is summed over the whole run, in contact only (|f| at or above the floor: a
    sensor's bias out of contact adds nothing). It is never started again at a contact's end: an
    environment with mass can leave the probe while its spring is still pressed (a bounce, a
    robot that stops hard when it goes safe) and give that energy back at the next touch, which
    counted from there alone would read as negative work (MuJoCo's sprung plate did, under
    injected device faults).
    """

    def __init__(self, dof: int, ts_s: float) -> None:
        self.dof = dof
        self.trip_ticks = max(1, math.ceil(CONTACT_TRIP_S / ts_s - 1e-9))
        self._position: list[float] | None = None
        self.work_j = [0.0] * dof
        """Work done on the environment in contact, since the start."""
        self.gross_j = [0.0] * dof
        """``Σ|f_t·Δx|`` over the same ticks."""
        self._negative_ticks = [0] * dof

    def observe(self, position_m: Sequence[float], force_n: Sequence[float]) -> int | None:
        """Take this tick's measurements; the DoF whose sign is reversed, if one is."""
        previous = self._position
        self._position = [float(x) for x in position_m]
        reversed_dof = None
        for i in range(self.dof):
            f = float(force_n[i])
            if previous is None or abs(f) < CONTACT_FLOOR_N:
                self._negative_ticks[i] = 0
                continue
            work = f * (self._position[i] - previous[i])  # the tick's force over its motion
            self.work_j[i] += work
            self.gross_j[i] += abs(work)
            gross = self.gross_j[i]
            if gross >= CONTACT_MIN_WORK_J and self.work_j[i] < -CONTACT_TRIP_FRACTION * gross:
                self._negative_ticks[i] += 1
            else:
                self._negative_ticks[i] = 0
            if self._negative_ticks[i] >= self.trip_ticks and reversed_dof is None:
                reversed_dof = i
        return reversed_dof
