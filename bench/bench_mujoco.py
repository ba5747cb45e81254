"""MuJoCo as the remote environment against hapnet's own teleoperator plant: the same closed loop
(the simulated hand behind the operator's port, the link, the teleoperator's port), the robot and
what it touches either hapnet's plant (``sim-measured``) or a MuJoCo scene (hapnet.devices.mujoco,
the packaged scenes of the same environments). Prints, per environment, codec and delay: the
hand's peak force, its force and position against the robot's (RMS), the displayed stiffness
(against raw on the same robot) and its difference from hapnet's plant, passivity, and the
engine's cost per tick (thread CPU of actuate(), labelled), with the load average. Not a test.

python bench/bench_mujoco.py [--seconds 10] [--impedance]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from typing import Any

import numpy as np

import hapnet.sim.loop as loop
from hapnet.devices.mujoco import MujocoImpedanceRobot, MujocoRobot, scene_path
from hapnet.devices.sim import SimulatedImpedanceRobot, SimulatedRobot
from hapnet.plant.device import Teleoperator
from hapnet.sim.loop import SimConfig, SimRun, simulate
from hapnet.sim.report import report

CASES = [("raw", 1), ("eds", 10)]
DELAYS_MS = (0.0, 20.0)
ENVIRONMENTS = ("rigid", "medium", "soft")
ENGINE_NS: list[int] = []


def _timed(robot: MujocoRobot) -> MujocoRobot:
    """``robot`` with its ``actuate`` (the engine's steps) timed in thread CPU."""
    actuate = robot.actuate

    def timed(command: Any) -> None:
        start = time.thread_time_ns()
        actuate(command)
        ENGINE_NS.append(time.thread_time_ns() - start)

    setattr(robot, "actuate", timed)  # noqa: B010
    return robot


class _Scene:
    """Stands in for the simulator's robot adapter: ``of(plant)`` opens the scene instead."""

    def __init__(self, name: str, impedance: bool) -> None:
        self.name, self.impedance = name, impedance

    def of(self, plant: Teleoperator) -> MujocoRobot:
        kind = MujocoImpedanceRobot if self.impedance else MujocoRobot
        return _timed(kind(scene_path(self.name), plant.channels[0], plant.ts_s, plant.params))


def run(config: SimConfig, robot: str) -> SimRun:
    """One closed loop with ``robot``: ``hapnet`` (its own plant) or ``mujoco``."""
    impedance = config.device == "sim-impedance"
    if robot == "mujoco":
        name = "SimulatedImpedanceRobot" if impedance else "SimulatedRobot"
        setattr(loop, name, _Scene(str(config.env), impedance))
    try:
        return simulate(config)
    finally:
        setattr(loop, "SimulatedRobot", SimulatedRobot)  # noqa: B010
        setattr(loop, "SimulatedImpedanceRobot", SimulatedImpedanceRobot)  # noqa: B010


def row(config: SimConfig) -> str:
    """hapnet's plant and the MuJoCo scene on the same configuration, each against its raw."""
    cells = []
    stiffness = {}
    for robot in ("hapnet", "mujoco"):
        ENGINE_NS.clear()
        result = run(config, robot)
        engine = float(np.median(ENGINE_NS)) / 1e3 if ENGINE_NS else float("nan")
        raw = run(dataclasses.replace(config, codec="raw", k=1), robot)
        t = report(result, raw).transparency
        stiffness[robot] = t.displayed_stiffness_n_per_m
        peak = float(np.abs(result.traces.hsi_force_n).max())
        cells.append(
            (robot, peak, t.force_rms_error_n, t.position_rms_error_m * 1e3,
             t.displayed_stiffness_n_per_m, result.passive, engine)
        )  # fmt: skip
    lines = []
    for robot, peak, f_err, x_err, k, passive, engine in cells:
        diff = (k / stiffness["hapnet"] - 1) * 100 if robot == "mujoco" else 0.0
        lines.append(
            f"| {config.env} | {config.codec} {config.k} | {config.delay_ms:g} | {robot} | "
            f"{peak:.1f} | {f_err:.3f} | {x_err:.2f} | {k:.1f} | "
            f"{'-' if robot == 'hapnet' else f'{diff:+.1f} %'} | {'yes' if passive else 'NO'} | "
            f"{'-' if np.isnan(engine) else f'{engine:.0f}'} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument(
        "--impedance", action="store_true", help="the robot in impedance mode on both sides"
    )
    args = parser.parse_args()
    device = "sim-impedance" if args.impedance else "sim-measured"
    load = os.getloadavg()
    print(f"# {platform.machine()}, Python {platform.python_version()}; {args.seconds:g} s, probe "
          f"scenario, seed 0, b = 40 N·s/m, {device}; load average {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f}")  # fmt: skip
    print("| env | codec k | delay ms | robot | peak HSI force N | F err N | x err mm | "
          "K displayed N/m | K vs hapnet | passive | engine µs/tick (CPU p50) |")  # fmt: skip
    print("|---|---|---:|---|---:|---:|---:|---:|---:|---|---:|")
    for env in ENVIRONMENTS:
        for codec, k in CASES:
            for delay in DELAYS_MS:
                config = SimConfig(
                    codec=codec, k=k, env=env, seconds=args.seconds, delay_ms=delay,
                    device=device,
                )  # fmt: skip
                print(row(config), flush=True)


if __name__ == "__main__":
    main()
