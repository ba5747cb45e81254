"""Two toy devices for ``--device``: a hand that presses, a robot against a spring wall.

Run both daemons with them (from the repository root, so the module is importable)::

    hapnet keygen /tmp/demo.key
    export PYTHONPATH=docs/examples
    hapnet teleoperator --listen 127.0.0.1:47100 --key-file /tmp/demo.key \\
        --device spring_devices:robot --seconds 5
    hapnet operator --peer 127.0.0.1:47100 --key-file /tmp/demo.key \\
        --device spring_devices:hand --seconds 5

A real device module has the same shape: ``FACTORY(dof, period_s)`` returns an object with
``measure()`` and ``actuate(...)`` (docs/devices.md), with the protocol's signs: the hand's
``actuate`` takes the force the device puts on the hand, the robot's ``measure`` gives the force
the environment puts on the robot, both along +axis. These model their physics in a few lines,
explicitly (a real device's is in the hardware); they are not the project's plants.
"""

from __future__ import annotations

import math

import numpy as np

WALL_M = 0.010
"""The spring wall's surface, 10 mm in front of the robot's start."""
WALL_N_PER_M = 300.0


class PressingHand:
    """A 1.5 kg handle pulled by a 300 N/m arm toward a target that presses 25 mm at 0.5 Hz."""

    def __init__(self, dof: int, period_s: float) -> None:
        self.dt = period_s
        self.x = np.zeros(dof)
        self.v = np.zeros(dof)
        self.t = 0.0

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x.copy(), self.v.copy()

    def actuate(self, force_n: np.ndarray) -> None:
        """``force_n``: what the device's motor pushes the handle with, along +axis."""
        target = 0.025 * (1.0 - math.cos(2 * math.pi * 0.5 * self.t)) / 2
        accel = (300.0 * (target - self.x) - 20.0 * self.v + force_n) / 1.5
        self.v = self.v + self.dt * accel  # semi-implicit Euler: stable at 1 kHz
        self.x = self.x + self.dt * self.v
        self.t += self.dt


class SpringRobot:
    """A velocity-servoed robot (first order, 5 ms) touching a 300 N/m spring wall at 10 mm."""

    def __init__(self, dof: int, period_s: float) -> None:
        self.dt = period_s
        self.x = np.zeros(dof)
        self.v = np.zeros(dof)

    def force(self) -> np.ndarray:
        """The wall's force on the robot, along +axis: it pushes back (negative) once pressed."""
        force: np.ndarray = np.where(self.x > WALL_M, -WALL_N_PER_M * (self.x - WALL_M), 0.0)
        return force

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x.copy(), self.force()

    def actuate(self, velocity_m_per_s: np.ndarray) -> None:
        self.v = self.v + (self.dt / 0.005) * (velocity_m_per_s - self.v)
        self.x = self.x + self.dt * self.v


def hand(dof: int, period_s: float) -> PressingHand:
    """The operator's device."""
    return PressingHand(dof, period_s)


def robot(dof: int, period_s: float) -> SpringRobot:
    """The teleoperator's device."""
    return SpringRobot(dof, period_s)
