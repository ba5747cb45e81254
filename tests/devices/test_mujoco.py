"""MuJoCo as the teleoperator's environment (hapnet.devices.mujoco): the scene convention, the
protocol's sign, the packaged scenes against hapnet's own environments, and a daemon driving one.
MuJoCo is an optional extra; the dev install (and so CI) has it."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hapnet.sim.sides as sides
from hapnet.devices.mujoco import SCENES, MujocoImpedanceRobot, MujocoRobot, scene_path
from hapnet.devices.port import PortLimits, TeleoperatorPort
from hapnet.devices.registry import open_device
from hapnet.devices.sides import measured_side
from hapnet.errors import ConfigError
from hapnet.keys import generate_key_file
from hapnet.plant.environment import environment
from hapnet.sim.loop import SimConfig, simulate
from hapnet.sim.report import report
from tests.procs import free_port, run_pair
from tests.results import assert_sessions_follow_stalls, load_result

pytest.importorskip("mujoco")


def _hold_at(robot: MujocoRobot, target_m: float, ticks: int) -> tuple[float, float]:
    """Drive the probe to ``target_m`` at 20 mm/s and hold; its position and force then."""
    for _ in range(ticks):
        v = np.clip((target_m - robot.command_position_m[0]) / 1e-3, -0.02, 0.02)
        robot.actuate(np.array([v]))
    x, f = robot.measure()
    return float(x[0]), float(f[0])


@pytest.mark.parametrize("name", ["medium", "soft"])
def test_a_packaged_spring_is_hapnets_environment_pushing_back(name: str) -> None:
    """Pressed 2 and 4 mm past hapnet's wall and held, the scene's probe reads the spring's
    force, negative (the environment pushes the robot back along −x: the protocol's sign), its
    slope within 5 % of hapnet's stiffness."""
    env = environment(name)
    robot = open_device(f"mujoco:{name}", 1, 1e-3)
    assert isinstance(robot, MujocoRobot)
    first = _hold_at(robot, env.wall_m + 0.002, 1500)
    second = _hold_at(robot, env.wall_m + 0.004, 800)
    assert first[1] < 0 and second[1] < first[1]
    stiffness = -(second[1] - first[1]) / (second[0] - first[0])
    assert stiffness == pytest.approx(env.stiffness_n_per_m, rel=0.05)


def test_the_rigid_plate_is_stiff_and_free_space_reads_nothing() -> None:
    robot = open_device("mujoco:rigid", 1, 1e-3)
    x, f = _hold_at(robot, 0.01, 800)
    assert f == 0.0 and x == pytest.approx(0.01, abs=1e-4), "no contact short of the wall"
    x, f = _hold_at(robot, 0.0202, 1200)  # the servo (20 kN/m) asked 0.2 mm into the plate
    assert f < -2.0 and x < 0.02005, "the plate stops the probe short and pushes back"


def test_scenes_and_specs_are_checked_by_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(ConfigError, match="one of medium, rigid, soft, table"):
        scene_path("nowhere")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body>")
    with pytest.raises(ConfigError, match="a MuJoCo scene"):
        open_device(f"mujoco:{broken}", 1, 1e-3)
    no_probe = tmp_path / "noprobe.xml"
    no_probe.write_text(
        '<mujoco><option timestep="0.0002"/><worldbody><body><joint name="x" type="slide"/>'
        '<geom size="0.01" mass="1"/></body></worldbody></mujoco>'
    )
    with pytest.raises(ConfigError, match="a joint named probe0"):
        open_device(f"mujoco:{no_probe}", 1, 1e-3)
    with pytest.raises(ConfigError, match="a joint named probe1"):
        open_device("mujoco:medium", 2, 1e-3)
    with pytest.raises(ConfigError, match="a timestep that divides the period"):
        open_device("mujoco:medium", 1, 1.1e-3)
    impedance = open_device("mujoco-impedance:rigid", 1, 1e-3)
    assert isinstance(impedance, MujocoImpedanceRobot) and impedance.impedance == (20000.0, 400.0)
    with pytest.raises(ConfigError, match="a device for the operator"):
        measured_side(
            impedance, role="operator", path="wave", b_n_s_per_m=40.0, dof=1,
            limits=PortLimits(), clock_ns=lambda: 0, ts_s=1e-3,
        )  # fmt: skip
    monkeypatch.setitem(sys.modules, "mujoco", None)  # not installed
    with pytest.raises(ConfigError, match=r"pip install 'hapnet\[mujoco\]'"):
        open_device("mujoco:medium", 1, 1e-3)
    assert {p.stem for p in SCENES.glob("*.xml")} == {"rigid", "medium", "soft", "table"}


class _Scene:
    def __init__(self, name: str) -> None:
        self.name = name

    def of(self, plant: Any) -> MujocoRobot:
        return MujocoRobot(scene_path(self.name), plant.channels[0], plant.ts_s, plant.params)


@pytest.mark.slow
@pytest.mark.parametrize("env", ["medium", "soft"])
def test_behind_eds_the_scene_displays_hapnets_stiffness(
    monkeypatch: pytest.MonkeyPatch, env: str
) -> None:
    """The closed loop behind eDS k = 10 with the scene as the environment: the displayed
    stiffness within 5 % of hapnet's own plant on the same run, passive on both paths."""
    config = SimConfig(codec="eds", k=10, env=env, seconds=4.0, device="sim-measured")
    own = report(simulate(config), simulate(dataclasses.replace(config, codec="raw", k=1)))
    monkeypatch.setattr(sides, "SimulatedRobot", _Scene(env))
    run = simulate(config)
    scene = report(run, simulate(dataclasses.replace(config, codec="raw", k=1)))
    own_k = own.transparency.displayed_stiffness_n_per_m
    assert scene.transparency.displayed_stiffness_n_per_m == pytest.approx(own_k, rel=0.05)
    assert run.passive and run.stable


@pytest.mark.slow
def test_a_teleoperator_daemon_touches_a_mujoco_scene(tmp_path: Path) -> None:
    key = tmp_path / "link.key"
    generate_key_file(key)
    port = free_port()
    common = ["--key-file", str(key), "--json", "--realtime", "off"]
    op, to = run_pair(
        ["--listen", f"127.0.0.1:{port}", "--device", "mujoco:medium", *common],
        ["--peer", f"127.0.0.1:{port}", "--device", "sim-measured", "--seconds", "4", *common],
    )
    assert op.returncode == 0, op.stderr
    summary, op_summary = load_result(to.stdout), load_result(op.stdout)
    assert summary["device"]["faults"]["sign"] == 0 and op_summary["device"]["faults"]["sign"] == 0
    assert_sessions_follow_stalls(op_summary, summary)


class _FlakyScene(_Scene):
    """The scene behind a robot whose measure() fails once every 137 calls (the port goes safe
    for 100 ticks and the robot stops hard, as a loaded machine's late measurements did in CI)."""

    def of(self, plant: Any) -> MujocoRobot:
        robot = super().of(plant)
        measure, calls = robot.measure, [0]

        def flaky() -> Any:
            calls[0] += 1
            if calls[0] % 137 == 0:
                raise OSError("hiccup")
            return measure()

        robot.measure = flaky  # type: ignore[method-assign]
        return robot


@pytest.mark.parametrize("env", ["medium", "soft"])
def test_a_sprung_plate_that_gives_its_energy_back_after_a_bounce_is_no_reversed_sign(
    monkeypatch: pytest.MonkeyPatch, env: str
) -> None:
    """The scene's plate has mass: when the robot stops hard (its port safe after a fault) the
    plate leaves it still pressed, and gives that energy back at the next touch. Counted from
    that touch alone it read as an active environment (CI: a ``sign`` fault with the right
    sign); counted over the run, as the check does, it is what the plate stored."""
    monkeypatch.setattr(sides, "SimulatedRobot", _FlakyScene(env))
    faults: list[str] = []
    reversed_ = TeleoperatorPort._reversed

    def spy(port: Any, dof: int, what: str) -> None:
        faults.append(what)
        reversed_(port, dof, what)

    monkeypatch.setattr(TeleoperatorPort, "_reversed", spy)
    simulate(
        SimConfig(codec="raw", k=1, env=env, delay_ms=20.0, seconds=6.0, device="sim-measured")
    )
    assert faults == []
