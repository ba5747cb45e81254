"""The human operator: an arm impedance pulling the HSI toward a scripted, seeded intent.

The arm is modelled as a mass-spring-damper around the intended hand position ``x_i(t)``
(Hogan's impedance view of the arm). Default values sit in the ranges reported for a hand grasping
a knob: effective mass 0.5-2 kg, stiffness 200-1000 N/m, damping 5-30 N·s/m (e.g. Kuchenbecker et
al. 2003; Hajian & Howe 1997). The scenarios script the intent:

* ``probe``: slow strokes from free space into the wall and back (raised cosine, 0.4-0.6 Hz),
  intending to press 25-40 mm past the wall: the paper's exploration of an environment;
* ``tap``: short, quicker taps (1.5-2.5 Hz) that intend 8-15 mm past the wall;
* ``free``: motion that stays 5 mm short of the wall.

The seed draws each stroke's rate, depth and phase, and shifts each DoF, so runs differ the way
two explorations by one person do while staying reproducible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.errors import ConfigError

SCENARIOS = {
    "probe": "strokes from free space into the wall, pressing 25-40 mm past it",
    "tap": "quick taps, 8-15 mm past the wall",
    "free": "free motion that stays short of the wall",
}


@dataclass(frozen=True, slots=True)
class ArmParams:
    """The operator's arm impedance: one value for every channel, or an array of one per channel
    (a cohort of simulated participants, ``hapnet perceive``)."""

    mass_kg: float | FloatArray = 1.0
    """Effective hand and arm mass added to the HSI carriage."""
    stiffness_n_per_m: float | FloatArray = 400.0
    """Stiffness of the pull toward the intended position."""
    damping_n_s_per_m: float | FloatArray = 15.0
    """Damping relative to the intended velocity."""

    def __post_init__(self) -> None:
        for name, value, high in (
            ("arm.mass_kg", self.mass_kg, 20.0),
            ("arm.stiffness_n_per_m", self.stiffness_n_per_m, 1e4),
            ("arm.damping_n_s_per_m", self.damping_n_s_per_m, 1e3),
        ):
            array = np.asarray(value, dtype=np.float64)
            if not (np.all(np.isfinite(array)) and np.all((array >= 0) & (array <= high))):
                raise ConfigError(name, value, f"0 <= value <= {high:g}")


@dataclass(frozen=True, slots=True)
class Intent:
    """A scripted intent per DoF: raised-cosine strokes between ``low_m`` and ``high_m``."""

    low_m: FloatArray
    high_m: FloatArray
    rate_hz: FloatArray
    phase: FloatArray

    def at(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """Intended position (m) and velocity (m/s) at time ``t_s``."""
        angle = 2.0 * np.pi * self.rate_hz * t_s + self.phase
        half = 0.5 * (self.high_m - self.low_m)
        position = self.low_m + half * (1.0 - np.cos(angle))
        velocity = half * 2.0 * np.pi * self.rate_hz * np.sin(angle)
        return position, velocity

    def channels(self) -> list[tuple[float, float, float, float]]:
        """Per channel ``(low, rate, phase, half)`` as floats, for :func:`intent_at`."""
        half = 0.5 * (self.high_m - self.low_m)
        columns = (self.low_m, self.rate_hz, self.phase, half)
        flat = [np.broadcast_to(a, half.shape).ravel().tolist() for a in columns]
        return list(zip(*flat, strict=True))


def intent_at(
    channels: list[tuple[float, float, float, float]], t_s: float
) -> tuple[list[float], list[float]]:
    """:meth:`Intent.at` on :meth:`Intent.channels`' floats (a daemon's tick): the same
    operations in the same order, so the same values to the bit (``math``'s cos and sin are
    numpy's here: ``tests/plant/test_tick_plant.py`` holds the two HSI steps equal)."""
    positions, velocities = [], []
    for low, rate, phase, half in channels:
        angle = 2.0 * math.pi * rate * t_s + phase
        positions.append(low + half * (1.0 - math.cos(angle)))
        velocities.append(half * 2.0 * math.pi * rate * math.sin(angle))
    return positions, velocities


def make_intent(scenario: str, wall_m: float, dof: int, seed: int) -> Intent:
    """The intent for ``scenario`` against a wall at ``wall_m`` (in free space: 20 mm)."""
    if scenario not in SCENARIOS:
        raise ConfigError("scenario", scenario, "one of " + ", ".join(SCENARIOS))
    rng = np.random.default_rng(seed)
    wall = wall_m if math.isfinite(wall_m) else 0.02
    if scenario == "probe":
        depth, rate = rng.uniform(0.025, 0.040, dof), rng.uniform(0.4, 0.6, dof)
    elif scenario == "tap":
        depth, rate = rng.uniform(0.008, 0.015, dof), rng.uniform(1.5, 2.5, dof)
    else:
        depth, rate = np.full(dof, -0.005), rng.uniform(0.5, 1.0, dof)
    low = np.zeros(dof)
    # Start at rest at the low point; later DoFs lag by a random fraction of a stroke.
    phase = np.concatenate([[0.0], rng.uniform(0.0, 2.0 * np.pi, dof - 1)])
    return Intent(low, wall + depth, rate, phase)
