"""The simulated plants as *measured* devices: the device protocol over the same models.

``--device sim`` runs the plants as wave ports, the HSI's velocity solved implicitly with the
wave (DESIGN.md §5, trap 1). ``--device sim-measured`` puts the same plants behind the device
protocol instead, measured and then actuated like real hardware, so what the explicit one-tick
scattering of :mod:`hapnet.devices.port` does can be measured against the implicit one
(docs/devices.md). The hand and the robot here are the simulator's (:mod:`hapnet.plant`): the
float plants of :mod:`hapnet.plant.tick` for one side's ``(dof,)`` (a daemon's), or any plant
given to ``of`` (the simulator's batches of the array plants).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.devices.port import device_force
from hapnet.plant.environment import Environment
from hapnet.plant.operator import Intent
from hapnet.plant.tick import TickHsiArm, TickTeleoperator


class SimulatedHand:
    """The HSI in the simulated hand: ``measure() -> (position_m, velocity_m_per_s)``,
    ``actuate(force_n)`` displays that force for the next tick."""

    def __init__(self, b_n_s_per_m: float, period_s: float, intent: Intent) -> None:
        self.plant: Any = TickHsiArm(b_n_s_per_m, period_s, intent)

    @classmethod
    def of(cls, plant: Any) -> SimulatedHand:
        """This adapter over an existing plant (a configured arm, or a batch of them)."""
        hand = cls.__new__(cls)
        hand.plant = plant
        return hand

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """Position and velocity now (after the last tick)."""
        return np.array(self.plant.position_m), np.array(self.plant.velocity_m_per_s)

    def actuate(self, force_n: FloatArray) -> None:
        """Push the hand with ``force_n`` (along +axis) for one tick (the plant advances; its
        ``push`` takes the force against the hand, the negative)."""
        self.plant.push(device_force(np.asarray(force_n, dtype=np.float64)))


class SimulatedRobot:
    """The velocity-controlled TO touching the environment: ``measure() -> (position_m,
    force_n)``, ``actuate(velocity_m_per_s)`` tracks that command for the next tick."""

    def __init__(self, b_n_s_per_m: float, period_s: float, env: Environment, dof: int) -> None:
        self.plant: Any = TickTeleoperator(b_n_s_per_m, period_s, env, (dof,))

    @classmethod
    def of(cls, plant: Any) -> SimulatedRobot:
        """This adapter over an existing plant (a configured servo, or a batch of them)."""
        robot = cls.__new__(cls)
        robot.plant = plant
        return robot

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """Position now, and the force the environment put on the robot during the last tick
        (the plant's ``force_n`` is the robot's on the environment, the negative)."""
        return np.array(self.plant.position_m), device_force(np.array(self.plant.force_n))

    def actuate(self, velocity_m_per_s: FloatArray) -> None:
        """Track ``velocity_m_per_s`` for one tick (the plant advances)."""
        self.plant.follow(np.asarray(velocity_m_per_s, dtype=np.float64))


class SimulatedImpedanceRobot(SimulatedRobot):
    """``sim-impedance``: the same robot, commanded by a position set-point that its own servo
    tracks (``actuate(setpoint_m)``). The servo's gains are its declared impedance: the PI
    velocity servo on the integrated command, ``F = K_v·(v_c − v) + K_p·(x_c − x)``, is that
    coupling, ``K_d = K_p`` and ``B_d = K_v``, stepped at the plant's sub-steps."""

    def __init__(self, b_n_s_per_m: float, period_s: float, env: Environment, dof: int) -> None:
        super().__init__(b_n_s_per_m, period_s, env, dof)
        self._setpoint = np.zeros(dof)

    @classmethod
    def of(cls, plant: Any) -> SimulatedImpedanceRobot:
        robot = cls.__new__(cls)
        robot.plant = plant
        robot._setpoint = np.array(plant.command_position_m)
        return robot

    @property
    def impedance(self) -> tuple[float, float]:
        """``(K_d, B_d)``: the servo's position and velocity gains."""
        params = self.plant.params
        return params.position_gain_n_per_m, params.velocity_gain_n_s_per_m

    def actuate(self, setpoint_m: FloatArray) -> None:
        """Track ``setpoint_m``, reached from the last one at constant speed over the tick."""
        setpoint = np.asarray(setpoint_m, dtype=np.float64)
        velocity = (setpoint - self._setpoint) / self.plant.ts_s
        self._setpoint = setpoint.copy()
        self.plant.follow(velocity)
