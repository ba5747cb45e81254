"""Plant models: exact wave ports, tracking, static contact, and the TO port-passivity finding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapnet.errors import ConfigError
from hapnet.plant import (
    ENVIRONMENTS,
    HsiArm,
    Teleoperator,
    TeleoperatorParams,
    make_intent,
)
from hapnet.plant.device import port_passivity_margin
from hapnet.plant.environment import BILATERAL, Environment, custom
from hapnet.plant.operator import ArmParams

TS = 1e-3
B = 40.0


def test_hsi_port_identity_holds_every_tick() -> None:
    hsi = HsiArm(B, TS, make_intent("probe", 0.02, 2, seed=1))
    rng = np.random.default_rng(0)
    for _ in range(500):
        h_l = rng.standard_normal(2)
        g_l = hsi.step(h_l)
        power = hsi.velocity_m_per_s * hsi.force_n
        np.testing.assert_allclose(power, 0.5 * (g_l**2 - h_l**2), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("env", ["free", "rigid", "medium", "soft"])
def test_to_port_identity_holds_every_tick(env: str) -> None:
    to = Teleoperator(B, TS, ENVIRONMENTS[env], (2,))
    rng = np.random.default_rng(1)
    for n in range(800):
        g_r = np.full(2, 1.5) + 0.3 * rng.standard_normal(2) * (n % 7 == 0)
        h_r = to.step(g_r)
        power = to.command_m_per_s * to.force_n
        np.testing.assert_allclose(power, 0.5 * (g_r**2 - h_r**2), rtol=1e-9, atol=1e-12)


def test_to_tracks_command_in_free_space() -> None:
    to = Teleoperator(B, TS, ENVIRONMENTS["free"], (1,))
    command = 0.05  # m/s; in free space f_t = 0, so v_c = √(2b)·g_r/b
    g_r = np.array([command * B / math.sqrt(2 * B)])
    for _ in range(2000):
        to.step(g_r)
    assert to.velocity_m_per_s[0] == pytest.approx(command, rel=1e-6)
    assert to.position_m[0] == pytest.approx(to.command_position_m[0], abs=1e-6)


@pytest.mark.parametrize("env", ["medium", "soft", "rigid"])
def test_to_pressing_a_wall_settles_on_its_spring_law(env: str) -> None:
    environment = ENVIRONMENTS[env]
    to = Teleoperator(B, TS, environment, (1,))
    to.position_m = np.array([environment.wall_m])
    to.command_position_m = np.array([environment.wall_m + 0.01])
    for _ in range(4000):
        # The wave whose velocity command is zero, v_c = (√(2b)·g_r − f_t)/b = 0: the servo
        # holds its command position 10 mm inside the wall and presses statically.
        to.step(to.force_n / math.sqrt(2 * B))
    penetration = to.position_m[0] - environment.wall_m
    assert penetration > 0
    assert to.force_n[0] == pytest.approx(environment.stiffness_n_per_m * penetration, rel=1e-3)


def test_presets_have_passive_to_ports() -> None:
    for env in (*ENVIRONMENTS.values(), *BILATERAL.values()):
        assert port_passivity_margin(TeleoperatorParams(), env) >= 0.0, env.name


def test_underdamped_rigid_contact_makes_the_to_port_active() -> None:
    # The bound of DESIGN.md trap 2: 338 N·s/m (damping ratio ~0.34) is not enough here.
    env = Environment("rigid", 1e5, 338.0)
    assert port_passivity_margin(TeleoperatorParams(), env) < 0.0
    assert not Teleoperator(B, TS, env, (1,)).port_passive


def test_intent_is_seeded_and_scenarios_differ() -> None:
    a = make_intent("probe", 0.02, 3, seed=4)
    b = make_intent("probe", 0.02, 3, seed=4)
    c = make_intent("probe", 0.02, 3, seed=5)
    assert np.array_equal(a.at(1.3)[0], b.at(1.3)[0])
    assert not np.array_equal(a.at(1.3)[0], c.at(1.3)[0])
    free = make_intent("free", 0.02, 1, seed=0)
    peak = max(free.at(t)[0][0] for t in np.arange(0, 4, 0.001))
    assert peak < 0.02, "free motion stays short of the wall"


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: custom(-1.0), "stiffness_n_per_m"),
        (lambda: custom(100.0, -2.0), "damping_n_s_per_m"),
        (lambda: custom(100.0, wall_m=2.0), "wall_m"),
        (lambda: ArmParams(stiffness_n_per_m=-5.0), "arm.stiffness_n_per_m"),
        (lambda: TeleoperatorParams(substeps=0), "to.substeps"),
        (lambda: make_intent("dance", 0.02, 1, 0), "scenario"),
    ],
)
def test_bad_plant_parameters_name_the_field(build: object, field: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{field} = "):
        build()  # type: ignore[operator]


def test_a_mass_belongs_to_an_attached_environment() -> None:
    with pytest.raises(ConfigError, match=r"^mass_kg = "):
        Environment("wall with mass", 100.0, 1.0, 0.02, mass_kg=1.0)
    with pytest.raises(ConfigError, match=r"^mass_kg = "):
        Environment("negative", 0.0, 1.0, 0.0, mass_kg=-1.0, bilateral=True)
