"""What the rendering bound's declared damping moves on mm's rigid plate.

The operator renders the plate at ``K_r = min(K̂, 2·b/T)`` (Colgate-Schenkel, ``b`` the damping
the bound counts on, 5 N·s/m by default: 10 kN/m at 1 kHz). This sweeps ``b`` (so the rendered
plate stiffness) on the rigid probe and prints the observer's cues on the operator's handle
(``hapnet.perceive.cues``: loading compliance, hysteresis, Pacinian-weighted vibration), beside
raw's: the bound sets the compliance read; the vibration barely moves with it (docs/mm.md).
``python bench/bench_mm_render.py [--seconds 10]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from hapnet.devices.mm import MmOperatorPort, MmTeleoperatorPort
from hapnet.devices.port import PortLimits
from hapnet.devices.sim import SimulatedHand, SimulatedRobot
from hapnet.perceive.cues import stimulus_cues
from hapnet.plant.device import HsiArm, Teleoperator
from hapnet.plant.operator import make_intent
from hapnet.sim.loop import SimConfig, SimPath, Traces, run_loop, simulate
from hapnet.sim.sides import PEAK_FORCE_N


def mm_run(config: SimConfig, damping_n_s_per_m: float) -> Traces:
    env = config.environment
    intent = make_intent(config.scenario, env.wall_m, 1, config.seed)
    hsi = HsiArm(config.b_n_s_per_m, config.ts_s, intent, config.arm)
    to = Teleoperator(config.b_n_s_per_m, config.ts_s, env, (1,), config.teleoperator)
    limits = PortLimits(max_force_n=PEAK_FORCE_N)
    clock = lambda: 0  # noqa: E731  # a simulated measure() is never late
    operator = MmOperatorPort(
        SimulatedHand.of(hsi), 1, config.ts_s, limits, clock, damping_n_s_per_m
    )
    teleoperator = MmTeleoperatorPort(SimulatedRobot.of(to), 1, config.ts_s, limits, clock)
    command = SimPath(config, seed=2 * config.seed + 1)
    reflection = SimPath(config, seed=2 * config.seed + 2, path="reflection")
    return run_loop(config, operator, teleoperator, command, reflection)


def cues(t: Traces, ts_s: float) -> str:
    c = stimulus_cues(t.hsi_position_m, t.hsi_velocity_m_per_s, t.hsi_force_n, ts_s)
    return (
        f"compliance {c.compliance_mm_per_n[0]:6.3f} mm/N  hysteresis "
        f"{c.hysteresis_n_s_per_m[0]:6.1f} N·s/m  vibration {c.vibration_um[0]:6.3f} µm  "
        f"peak {np.abs(t.hsi_force_n).max():6.1f} N"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    raw = simulate(SimConfig(codec="raw", k=1, env="rigid", seconds=args.seconds))
    print(f"raw                          {cues(raw.traces, raw.config.ts_s)}")
    config = SimConfig(codec="mm", k=18, env="rigid", seconds=args.seconds)
    for damping in (1.0, 2.5, 5.0, 15.0):
        t = mm_run(config, damping)
        stiffness = 2 * damping / config.ts_s
        print(f"mm b {damping:4.1f} (K_r ≤ {stiffness:6.0f} N/m) {cues(t, config.ts_s)}")


if __name__ == "__main__":
    main()
