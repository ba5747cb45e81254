"""The tick's float plants (hapnet.plant.tick) are the array plants (hapnet.plant.device) of one
side's ``(dof,)``, to the bit: every output and every state after every step, coupled, in the
safe state and in the measured protocol's explicit steps (``push``, ``follow``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.errors import ConfigError
from hapnet.plant import HsiArm, Teleoperator, environment, make_intent
from hapnet.plant.operator import ArmParams
from hapnet.plant.tick import TickHsiArm, TickTeleoperator

ENVS = ["free", "soft", "medium", "rigid", "spring", "damper", "inertia"]
HSI_STATE = ("position_m", "velocity_m_per_s", "force_n")
TO_STATE = (*HSI_STATE, "command_position_m", "command_m_per_s")


def same(floats: object, array: object) -> bool:
    """A list of floats equal, bit for bit, to an array of one channel dimension."""
    assert isinstance(floats, list) and all(type(v) is float for v in floats)
    return np.array_equal(np.array(floats), np.asarray(array)) and np.array_equal(
        np.signbit(np.array(floats)), np.signbit(np.asarray(array))
    )


def step_teleoperators(
    tick: TickTeleoperator, array: Teleoperator, kind: int, wave: np.ndarray
) -> None:
    if kind == 0:
        assert same(tick.step(wave.tolist()), array.step(wave))
    elif kind == 1:
        assert same(tick.safe_step(), array.safe_step())
    else:  # a measured robot's explicit step (mm, sim-measured)
        tick.follow(wave / 40.0)
        array.follow(wave / 40.0)
    for name in TO_STATE:
        assert same(getattr(tick, name), getattr(array, name)), name


def step_hsis(tick: TickHsiArm, array: HsiArm, kind: int, wave: np.ndarray) -> None:
    if kind == 0:
        assert same(tick.step(wave.tolist()), array.step(wave))
    elif kind == 1:
        assert same(tick.safe_step(), array.safe_step())
    else:  # a measured hand's explicit step: a force displayed (sim-measured)
        tick.push(wave)
        array.push(wave)
    for name in HSI_STATE:
        assert same(getattr(tick, name), getattr(array, name)), name


@pytest.mark.parametrize("env_name", ENVS)
@pytest.mark.parametrize("dof", [1, 6])
def test_the_float_teleoperator_is_the_array_one_through_contact(env_name: str, dof: int) -> None:
    env = environment(env_name)
    tick, array = TickTeleoperator(40.0, 1e-3, env, (dof,)), Teleoperator(40.0, 1e-3, env, (dof,))
    rng = np.random.default_rng(dof)
    waves = rng.normal(0.0, 3.0, (3000, dof)) + np.linspace(0.0, 8.0, 3000)[:, np.newaxis]
    for n, wave in enumerate(waves):
        step_teleoperators(tick, array, 2 if n % 5 == 3 else int(n % 97 == 0), wave)
    assert max(tick.force_n) > 0 or env_name == "free"  # contact was reached


@pytest.mark.parametrize("per_channel_arm", [False, True])
@pytest.mark.parametrize("dof", [1, 6])
def test_the_float_hsi_is_the_array_one(dof: int, per_channel_arm: bool) -> None:
    rng = np.random.default_rng(dof)
    arm = (
        ArmParams(rng.uniform(0.5, 2, dof), rng.uniform(200, 1000, dof), rng.uniform(5, 30, dof))
        if per_channel_arm
        else ArmParams()
    )
    intent = make_intent("probe", 0.02, dof, seed=dof)
    tick, array = TickHsiArm(40.0, 1e-3, intent, arm), HsiArm(40.0, 1e-3, intent, arm)
    for n, wave in enumerate(rng.normal(0.0, 3.0, (3000, dof))):
        step_hsis(tick, array, 2 if n % 7 == 3 else int(n % 97 == 0), wave)


@settings(max_examples=60, deadline=None)
@given(
    env_name=st.sampled_from(ENVS),
    dof=st.integers(1, 3),
    steps=st.lists(
        st.tuples(st.integers(0, 2), st.floats(-50.0, 50.0, allow_nan=False)),
        min_size=1,
        max_size=200,
    ),
)
def test_any_sequence_of_steps_keeps_the_two_equal(
    env_name: str, dof: int, steps: list[tuple[int, float]]
) -> None:
    env = environment(env_name)
    intent = make_intent("tap", env.wall_m, dof, seed=dof)
    hsis = TickHsiArm(40.0, 1e-3, intent), HsiArm(40.0, 1e-3, intent)
    tos = TickTeleoperator(40.0, 1e-3, env, (dof,)), Teleoperator(40.0, 1e-3, env, (dof,))
    for kind, value in steps:
        wave = np.linspace(value, -value, dof)
        step_hsis(*hsis, kind, wave)
        step_teleoperators(*tos, kind, wave)


def test_the_float_plants_are_for_one_sides_channels() -> None:
    env = environment("medium")
    with pytest.raises(ConfigError, match="on the tick path"):
        TickTeleoperator(40.0, 1e-3, env, (2, 3))
    with pytest.raises(ConfigError, match="one value or 2"):
        TickHsiArm(40.0, 1e-3, make_intent("probe", 0.02, 2, 0), ArmParams(np.ones(3)))
