"""The model-mediated link in the closed loop: budget, local passivity under a hostile network,
and an environment that is not a spring (DESIGN.md §10)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hapnet.core.codecs import FrameMode, get_codec
from hapnet.core.codecs.base import Frame
from hapnet.errors import ConfigError
from hapnet.plant.device import HsiArm, Teleoperator
from hapnet.plant.environment import environment
from hapnet.plant.operator import make_intent
from hapnet.sim.faithful import TO_ADDR, handshake, pair_for, run_pair, simulate_faithful
from hapnet.sim.loop import SimConfig, SimPath, run_loop, simulate
from hapnet.sim.sides import mm_sides
from hapnet.status import ReceiveStatus
from hapnet.wire import mm_budget


def _budget_bytes(width: int, k: int, ticks: int) -> float:
    budget = mm_budget(width, 1, k)
    return sum(budget.rate_bytes(n) for n in range(ticks))


@pytest.mark.parametrize("env", ["rigid", "medium", "soft"])
@pytest.mark.parametrize("k", [18, 40])
def test_mm_is_stable_locally_passive_and_within_budget(env: str, k: int) -> None:
    run = simulate(SimConfig(codec="mm", k=k, env=env, seconds=4))
    assert run.stable and run.passive
    assert run.traces.tank_j.min() >= 0.0
    ticks = 4000
    assert run.command.bytes_sent <= _budget_bytes(2, k, ticks)
    assert run.reflection.bytes_sent <= _budget_bytes(3, k, ticks)
    # The command path spends its budget (within one datagram), so the robot follows as closely
    # as the cap allows; the teleoperator found the environment it touches.
    assert run.command.bytes_sent >= _budget_bytes(2, k, ticks) - 2 * 121
    estimate = float(run.traces.estimated_stiffness_n_per_m[-1, 0])
    assert estimate == pytest.approx(environment(env).stiffness_n_per_m, rel=0.1)


@pytest.mark.parametrize(
    ("delay_ms", "jitter_ms", "loss"), [(50.0, 0.0, 0.0), (5.0, 4.0, 0.2), (20.0, 10.0, 0.3)]
)
def test_no_delay_loss_or_reordering_makes_either_side_active(
    delay_ms: float, jitter_ms: float, loss: float
) -> None:
    """The tank stays ≥ 0 at every tick on the operator's side, and so does the energy the held
    forces exchanged with the hand measured from the plant (``zoh_work_j``, the tank's own
    quantity counted independently), and the teleoperator stays in its workspace under its
    force limit, whatever the network does to models and commands."""
    config = SimConfig(
        codec="mm",
        k=18,
        env="medium",
        seconds=4,
        delay_ms=delay_ms,
        jitter_ms=jitter_ms,
        loss=loss,
        seed=3,
    )
    run = simulate(config)
    assert run.stable and run.passive
    assert run.traces.tank_j.min() >= 0.0
    assert run.traces.zoh_work_j.min() >= 0.0
    if jitter_ms:
        assert run.reflection.lost + run.command.lost > 0  # the network did act


def test_a_wall_that_moves_away_is_not_felt_where_it_was() -> None:
    """Not a spring: the plate retreats 15 mm while the hand is away. The robot finds free space
    where the model had the wall and the model is cleared (no phantom wall at the old place);
    the next contact publishes the wall where it now is."""
    config = SimConfig(codec="mm", k=18, env="medium", seconds=6)
    env = environment("medium")
    intent = make_intent("probe", env.wall_m, 1, 0)
    hsi = HsiArm(config.b_n_s_per_m, config.ts_s, intent, config.arm)
    to = Teleoperator(config.b_n_s_per_m, config.ts_s, env, (1,), config.teleoperator)

    class MovingWall:
        """The medium spring, 15 mm further from t = 2 s (read by the robot at every step)."""

        stiffness_n_per_m = env.stiffness_n_per_m
        damping_n_s_per_m = env.damping_n_s_per_m
        mass_kg = 0.0
        bilateral = False
        name = "moving"

        @property
        def wall_m(self) -> float:
            return env.wall_m + (0.015 if hsi.time_s >= 2.0 else 0.0)

    to.env = MovingWall()  # type: ignore[assignment]
    operator, teleoperator = mm_sides(config, hsi, to, 1)
    command = SimPath(config, seed=1)
    reflection = SimPath(config, seed=2, path="reflection")
    traces = run_loop(config, operator, teleoperator, command, reflection)
    walls = traces.h_r[:, 0]  # the teleoperator's published wall
    stiffness = traces.estimated_stiffness_n_per_m[:, 0]
    assert np.any(stiffness[:2000] > 0) and abs(walls[1999] - env.wall_m) < 1e-3
    cleared = np.flatnonzero(stiffness[2000:] == 0)
    assert cleared.size > 0, "free space where the wall was clears the model"
    assert abs(walls[-1] - (env.wall_m + 0.015)) < 1e-3 and stiffness[-1] > 0
    assert traces.tank_j.min() >= 0.0


def test_mm_names_what_it_does_not_apply_to() -> None:
    with pytest.raises(ConfigError, match="closed-loop link mode"):
        get_codec("mm").make_encoder(18, (1,), 1e-3)


@pytest.mark.parametrize(
    "link", [{}, {"delay_ms": 5.0, "jitter_ms": 2.0, "loss": 0.1}], ids=["ideal", "lossy"]
)
def test_fast_and_faithful_are_equal_for_mm(link: dict[str, Any]) -> None:
    """The real endpoints (handshake, AEAD, wire) and the fast simulator run the same core."""
    config = SimConfig(codec="mm", k=18, env="rigid", seconds=1.5, **link)
    fast, faithful = simulate(config), simulate_faithful(config)
    for name in ("hsi_position_m", "hsi_force_n", "to_position_m", "tank_j", "g_r", "h_l"):
        assert np.array_equal(getattr(fast.traces, name), getattr(faithful.traces, name)), name
    assert (fast.command.frames, fast.reflection.frames) == (
        faithful.command.frames,
        faithful.reflection.frames,
    )


def test_a_frame_of_the_other_paths_width_is_rejected_as_malformed() -> None:
    """A command (2 values per DoF) arriving where models are expected: authentic, but not what
    this path carries (a reflected datagram, or a peer's bug); dropped, counted, logged."""
    pair = pair_for(SimConfig(codec="mm", k=18, seconds=1))
    handshake(pair)
    run_pair(pair, 50)
    frame = Frame(60, np.zeros((2, 1)), np.zeros(1), np.array([FrameMode.STATE], dtype=np.uint8))
    sealed = pair.to.session.seal(6, 18, frame, 0, 0, 0)
    assert sealed is not None
    receipt = pair.op.receive_datagram(sealed[1], 0, TO_ADDR)
    assert receipt.status is ReceiveStatus.MALFORMED
    assert pair.op.statuses[ReceiveStatus.MALFORMED] == 1
