"""The simulated plants as a link's two sides, and what the simulators record of them.

What a side is depends on what its link's paths carry, which the codec registry says
(:attr:`~hapnet.core.codecs.CodecSpec.path`), as for a real device (:mod:`hapnet.devices.sides`):

* on a wave path (:func:`wave_sides`) the plants are stepped as wave ports themselves
  (``--device sim``), or measured and actuated through the device protocol
  (``sim-measured``, ``sim-impedance``, :mod:`hapnet.devices.sim`);
* on an mm path (:func:`mm_sides`) the operator renders the received model and the teleoperator
  estimates one, always through the device protocol.

:data:`SIM_SIDES` and :data:`RECORDS` hold one entry per kind, so neither simulator asks which
codec it runs. Both the fast simulator (:mod:`hapnet.sim.loop`) and the faithful one
(:mod:`hapnet.sim.faithful`) build their sides here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from hapnet.devices.mm import (
    MmOperatorArrayPort,
    MmOperatorPort,
    MmTeleoperatorArrayPort,
    MmTeleoperatorPort,
)
from hapnet.devices.port import ImpedancePort, OperatorPort, PortLimits, TeleoperatorPort
from hapnet.devices.sim import SimulatedHand, SimulatedImpedanceRobot, SimulatedRobot
from hapnet.devices.waves import speaks_floats

if TYPE_CHECKING:
    from hapnet.sim.loop import SimConfig

PEAK_FORCE_N = 312.0
"""The rig's peak actuator force (paper §V-A)."""

MM_TRACES = ("tank_j", "estimated_stiffness_n_per_m", "rendered_stiffness_n_per_m", "zoh_work_j")
"""The traces only an mm link has (0 for wave codecs)."""


def virtual_clock() -> int:
    """A simulated device's clock: a simulated ``measure()`` is never late."""
    return 0


def wave_sides(
    config: SimConfig, hsi: Any, to: Any, dof: int, check_sign: bool = True
) -> tuple[Any, Any]:
    """The plants on a wave link, as ``config.device`` says (``check_sign`` is for mm's
    adapters; the wave ports check their sign in their own tests)."""
    if config.device == "sim":
        return hsi, to
    impedance = config.device == "sim-impedance"
    robot = (SimulatedImpedanceRobot if impedance else SimulatedRobot).of(to)
    limits = PortLimits(max_force_n=PEAK_FORCE_N)
    b, ts = config.b_n_s_per_m, config.ts_s
    operator = OperatorPort(SimulatedHand.of(hsi), b, dof, limits, virtual_clock, ts_s=ts)
    port = ImpedancePort if impedance else TeleoperatorPort
    return operator, port(robot, b, dof, limits, virtual_clock, ts_s=ts)


def mm_sides(
    config: SimConfig, hsi: Any, to: Any, dof: int, check_sign: bool = True
) -> tuple[MmOperatorPort | MmOperatorArrayPort, MmTeleoperatorPort | MmTeleoperatorArrayPort]:
    """The simulated plants ``hsi`` and ``to`` (any channel count ``dof``; the array plants or
    the tick's, :mod:`hapnet.plant.tick`) as the model-mediated link's two sides: measured,
    then actuated, through the device protocol's adapters (``check_sign``: their sign checks,
    :mod:`hapnet.devices.sign`): in floats for the tick's plants, as a daemon runs them, on
    arrays for the array plants. ``sim`` and ``sim-measured`` are the same here: a rendered
    model is always measured, then actuated."""
    limits = PortLimits(max_force_n=PEAK_FORCE_N)
    added = config.mm_added_compliance_mm_per_n * 1e-3
    floats = speaks_floats(hsi)
    hand = MmOperatorPort if floats else MmOperatorArrayPort
    robot_port = MmTeleoperatorPort if floats else MmTeleoperatorArrayPort
    operator = hand(
        SimulatedHand.of(hsi),
        dof,
        config.ts_s,
        limits,
        virtual_clock,
        added_compliance_m_per_n=added,
        check_sign=check_sign,
    )
    robot = robot_port(
        SimulatedRobot.of(to), dof, config.ts_s, limits, virtual_clock, check_sign=check_sign
    )
    return operator, robot


Sides = Callable[["SimConfig", Any, Any, int, bool], tuple[Any, Any]]

SIM_SIDES: dict[str, Sides] = {"wave": wave_sides, "mm": mm_sides}
"""The two sides' builder per path kind (the registry's ``CodecSpec.path``)."""


class Record(Protocol):
    """What one tick of a link's kind adds to the traces, beside what every link records."""

    def before(self, operator: Any) -> None:
        """Called before the operator's side steps."""

    def after(self, n: int, rec: dict[str, Any], operator: Any, reflected: Any) -> None:
        """Called after both sides stepped in tick ``n`` (``reflected``: what the teleoperator
        sent back this tick)."""

    def waves(self, *samples: Any) -> tuple[Any, ...]:
        """The four path samples ``g_l, g_r, h_r, h_l`` as the wave traces hold them."""


class WaveRecord:
    """A wave link's samples are its waves; it records nothing more."""

    def __init__(self, channels: tuple[int, ...]) -> None:
        pass

    def before(self, operator: Any) -> None:
        pass

    def after(self, n: int, rec: dict[str, Any], operator: Any, reflected: Any) -> None:
        pass

    def waves(self, *samples: Any) -> tuple[Any, ...]:
        return samples


class MmRecord:
    """An mm link's samples are positions and models: the wave traces hold the positions (row
    0), and :data:`MM_TRACES` the tank, both stiffnesses and the zero-order-hold work. A sample
    is an array ``(width, *channels)`` on the array path, a flat list on the tick's
    (:mod:`hapnet.core.mm.tick`)."""

    def __init__(self, channels: tuple[int, ...]) -> None:
        self.zoh_j = np.zeros(channels)
        self.dof = channels[0]
        self.x_before_m: Any = None
        self.force_n: Any = None

    def _row(self, sample: Any, row: int) -> Any:
        if isinstance(sample, np.ndarray):
            return sample[row]
        return sample[row * self.dof : (row + 1) * self.dof]

    def before(self, operator: Any) -> None:
        self.x_before_m, self.force_n = operator.position_m, operator.force_n

    def after(self, n: int, rec: dict[str, Any], operator: Any, reflected: Any) -> None:
        if n:  # the work of last tick's held force over the motion it saw (measured this tick)
            moved = np.asarray(operator.position_m) - np.asarray(self.x_before_m)
            self.zoh_j = self.zoh_j + np.asarray(self.force_n) * moved
        rec["zoh_work_j"][n] = self.zoh_j
        rec["tank_j"][n] = operator.tank_j
        rec["estimated_stiffness_n_per_m"][n] = self._row(reflected, 1)
        rec["rendered_stiffness_n_per_m"][n] = operator.rendered_stiffness_n_per_m

    def waves(self, *samples: Any) -> tuple[Any, ...]:
        return tuple(self._row(sample, 0) for sample in samples)


RECORDS: dict[str, type[WaveRecord] | type[MmRecord]] = {"wave": WaveRecord, "mm": MmRecord}
"""What a tick records per path kind."""
