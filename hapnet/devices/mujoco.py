"""MuJoCo as the teleoperator's remote environment (``pip install 'hapnet[mujoco]'``).

``--device mujoco:SCENE.xml`` (or ``mujoco-impedance:SCENE.xml``) on the teleoperator loads a
MuJoCo scene and runs it as the robot and what it touches. The scene's convention
(docs/devices.md §MuJoCo):

* **the probe**: one slide (or hinge) joint per DoF, named ``probe0``, ``probe1``, …; the
  robot's position along DoF ``i`` is that joint's coordinate, its +axis the joint's axis;
* **the drive**: none in the scene. The device is the robot's own servo: a PI velocity servo
  on the integrated command, hapnet's teleoperator controller (``F = K_v·(v_c − v) +
  K_p·(x_c − x)``, :class:`hapnet.plant.device.TeleoperatorParams`), applied as a generalized
  force on each probe joint (``qfrc_applied``) at every MuJoCo step;
* **the contact force**: the constraint force on each probe joint (``qfrc_constraint``: every
  contact with the probe, projected on its axis), averaged over the tick's steps: the force the
  environment puts on the robot along +axis, the device protocol's sign.

The engine steps at the scene's ``timestep``; a tick runs ``round(period / timestep)`` steps
(the example scenes: 0.2 ms, 5 per 1 kHz tick, as hapnet's own plant's sub-steps). In
``mujoco-impedance`` mode the same servo tracks a position set-point instead (the device
declares ``impedance = (K_p, K_v)``: :class:`hapnet.devices.port.ImpedancePort`).

The example scenes are packaged: ``mujoco:rigid``, ``mujoco:medium``, ``mujoco:soft`` (hapnet's
environments: a plate, and a plate on a spring of the paper's 4 and 13 mm/N) and
``mujoco:table`` (the probe pushing a box that slides on a table).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.errors import ConfigError
from hapnet.plant.device import TeleoperatorParams

SCENES = Path(__file__).with_name("scenes")
"""The example scenes (``mujoco:NAME`` for ``SCENES/NAME.xml``)."""


def scene_path(spec: str) -> Path:
    """A scene named by ``mujoco:`` (a packaged example's name, or a path to an XML file)."""
    packaged = SCENES / f"{spec}.xml"
    path = packaged if packaged.is_file() else Path(spec)
    if not path.is_file():
        names = ", ".join(sorted(p.stem for p in SCENES.glob("*.xml")))
        raise ConfigError("device", f"mujoco:{spec}", f"a scene file, or one of {names}")
    return path


def _mujoco() -> Any:
    try:
        import mujoco  # type: ignore[import-untyped,import-not-found,unused-ignore]
    except ImportError as exc:
        raise ConfigError(
            "device", "mujoco", "the MuJoCo bindings: pip install 'hapnet[mujoco]'"
        ) from exc
    return mujoco


class MujocoRobot:
    """A MuJoCo scene as a velocity-commanded robot: ``measure() -> (position_m, force_n)``,
    ``actuate(velocity_m_per_s)`` (docs/devices.md)."""

    side = "teleoperator"
    """The robot's side only (an operator given it is refused by name)."""

    def __init__(
        self, scene: Path, dof: int, period_s: float, params: TeleoperatorParams | None = None
    ) -> None:
        mujoco = _mujoco()
        self._mujoco = mujoco
        try:
            self.model = mujoco.MjModel.from_xml_path(str(scene))
        except Exception as exc:  # the engine's parse error, named
            raise ConfigError("device", f"mujoco:{scene}", f"a MuJoCo scene ({exc})") from exc
        self.data = mujoco.MjData(self.model)
        self.dof = dof
        self.params = params or TeleoperatorParams()
        timestep = float(self.model.opt.timestep)
        self.steps = max(1, round(period_s / timestep))
        if abs(self.steps * timestep - period_s) > 1e-9 * max(1.0, period_s):
            raise ConfigError(
                "device", f"mujoco:{scene}", f"a timestep that divides the period {period_s:g} s"
            )
        self._dofs = [self._probe_dof(i, scene) for i in range(dof)]
        self._qpos = [int(self.model.jnt_qposadr[self._joint(i)]) for i in range(dof)]
        self.command_position_m = np.array([self.data.qpos[q] for q in self._qpos])
        self._force = np.zeros(dof)

    def _joint(self, i: int) -> int:
        return int(
            self._mujoco.mj_name2id(self.model, self._mujoco.mjtObj.mjOBJ_JOINT, f"probe{i}")
        )

    def _probe_dof(self, i: int, scene: Path) -> int:
        joint = self._joint(i)
        if joint < 0:
            raise ConfigError("device", f"mujoco:{scene}", f"a joint named probe{i} (DoF {i})")
        kind = int(self.model.jnt_type[joint])
        hinge, slide = self._mujoco.mjtJoint.mjJNT_HINGE, self._mujoco.mjtJoint.mjJNT_SLIDE
        if kind not in (int(hinge), int(slide)):
            raise ConfigError("device", f"mujoco:{scene}", f"probe{i} a slide or hinge joint")
        return int(self.model.jnt_dofadr[joint])

    def measure(self) -> tuple[FloatArray, FloatArray]:
        """The probe's position, and the environment's force on it over the last tick."""
        position = np.array([self.data.qpos[q] for q in self._qpos])
        return position, self._force.copy()

    def actuate(self, velocity_m_per_s: FloatArray) -> None:
        """Track ``velocity_m_per_s`` (and its integral) for one tick: the engine steps."""
        velocity = np.asarray(velocity_m_per_s, dtype=np.float64)
        self._run(lambda step: self.command_position_m + step * self._h * velocity, velocity)

    @property
    def _h(self) -> float:
        return float(self.model.opt.timestep)

    def _run(self, reference: Any, velocity: FloatArray) -> None:
        """The tick's engine steps, the servo's force applied before each; ``reference(j)``
        is the set-point after ``j`` steps."""
        p = self.params
        data, mujoco = self.data, self._mujoco
        total = np.zeros(self.dof)
        for j in range(1, self.steps + 1):
            target = reference(j)
            for i, (d, q) in enumerate(zip(self._dofs, self._qpos, strict=True)):
                data.qfrc_applied[d] = p.velocity_gain_n_s_per_m * (
                    velocity[i] - data.qvel[d]
                ) + p.position_gain_n_per_m * (target[i] - data.qpos[q])
            mujoco.mj_step(self.model, data)
            total += np.array([data.qfrc_constraint[d] for d in self._dofs])
        self.command_position_m = reference(self.steps)
        self._force = total / self.steps


class MujocoImpedanceRobot(MujocoRobot):
    """The same robot commanded by a position set-point its servo holds:
    ``actuate(setpoint_m)``, ``impedance = (K_p, K_v)`` (:class:`~hapnet.devices.port.
    ImpedancePort`)."""

    @property
    def impedance(self) -> tuple[float, float]:
        """``(K_d, B_d)``: the servo's position and velocity gains."""
        return self.params.position_gain_n_per_m, self.params.velocity_gain_n_s_per_m

    def actuate(self, setpoint_m: FloatArray) -> None:
        """Reach ``setpoint_m`` from the last at constant speed over the tick."""
        start = self.command_position_m
        setpoint = np.asarray(setpoint_m, dtype=np.float64)
        velocity = (setpoint - start) / (self.steps * self._h)
        self._run(lambda step: start + (step / self.steps) * (setpoint - start), velocity)


def open_scene(spec: str, dof: int, period_s: float) -> MujocoRobot:
    """``mujoco:SCENE`` or ``mujoco-impedance:SCENE`` as a teleoperator device."""
    kind, _, scene = spec.partition(":")
    robot = MujocoImpedanceRobot if kind == "mujoco-impedance" else MujocoRobot
    return robot(scene_path(scene), dof, period_s)
