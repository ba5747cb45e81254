"""The closed loop: raw stable everywhere, passivity at every tick, the paper's H2, determinism."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from hapnet.core.codecs import HoldPolicy
from hapnet.errors import ConfigError
from hapnet.sim.loop import SimConfig, SimRun, Traces, simulate
from hapnet.sim.metrics import transparency

# Raw's displayed stiffness may differ from the spring's by this much: the TO's servo spring
# (20 kN/m) sits in series with the environment, and the wave termination adds a little damping.
RAW_STIFFNESS_TOLERANCE = 0.05


@functools.cache
def run(
    codec: str, k: int, env: str, seconds: float = 10.0, delay_ms: float = 0.0, seed: int = 0
) -> SimRun:
    return simulate(
        SimConfig(codec=codec, k=k, env=env, seconds=seconds, delay_ms=delay_ms, seed=seed)
    )


def assert_passive_every_tick(result: SimRun) -> None:
    t = result.traces
    assert np.all(t.command_in_j - t.command_out_j >= 0), "command path"
    assert np.all(t.reflection_in_j - t.reflection_out_j >= 0), "reflection path"
    assert result.passive


@pytest.mark.parametrize("delay_ms", [0.0, 10.0, 50.0])
@pytest.mark.parametrize("env", ["free", "rigid", "medium", "soft"])
def test_raw_is_stable_and_passive_over_many_strokes(env: str, delay_ms: float) -> None:
    # 10 s is 4-6 probe strokes (0.4-0.6 Hz), each a contact and a release; the longest delay,
    # where a slow growth would show first, runs 30 s (12-18 strokes).
    seconds = 30.0 if delay_ms == 50.0 else 10.0
    result = run("raw", 1, env, seconds=seconds, delay_ms=delay_ms)
    assert result.stable
    t = result.traces
    # Bounded well inside the rig: positions within 60 mm, forces within 60 N.
    assert np.abs(t.hsi_position_m).max() < 0.06 and np.abs(t.to_position_m).max() < 0.06
    assert np.abs(t.hsi_force_n).max() < 60 and np.abs(t.to_force_n).max() < 60
    assert_passive_every_tick(result)


@pytest.mark.parametrize("env", ["medium", "soft"])
def test_raw_displays_the_environment_stiffness(env: str) -> None:
    raw = run("raw", 1, env)
    tr = transparency(raw, raw)
    relative = abs(tr["displayed_stiffness_n_per_m"] / tr["env_stiffness_n_per_m"] - 1)
    assert relative < RAW_STIFFNESS_TOLERANCE
    assert tr["contact_ticks"] > 1000


def test_underdamped_rigid_contact_diverges_while_the_channel_stays_passive() -> None:
    from hapnet.plant.environment import Environment

    env = Environment("rigid", 1e5, 338.0)
    config = SimConfig(codec="raw", k=1, env=env, seconds=10.0, delay_ms=10.0, wave_filter_hz=0)
    result = simulate(config)
    assert not result.stable, "an active TO port destabilizes the loop"
    assert_passive_every_tick(result)
    # Finding: the passive 100 Hz wave filter (the default) damps this loop back to stable
    # (peak force 15 N against 5e23 N without it; docs/findings.md).
    filtered = simulate(dataclasses.replace(config, wave_filter_hz=100.0))
    assert filtered.stable
    assert_passive_every_tick(filtered)


H2_RATIOS = [4, 7, 10, 20]


def h2(env: str, k: int) -> tuple[dict[str, float | int], dict[str, float | int]]:
    raw = run("raw", 1, env)
    return transparency(run("ids", k, env), raw), transparency(run("eds", k, env), raw)


@pytest.mark.parametrize("k", H2_RATIOS)
@pytest.mark.parametrize("env", ["rigid", "medium"])
def test_h2_eds_displays_stiffness_closer_to_raw_than_ids(env: str, k: int) -> None:
    ids, eds = h2(env, k)
    assert eds["stiffness_error_vs_raw"] < ids["stiffness_error_vs_raw"]
    assert eds["added_compliance_mm_per_n"] < ids["added_compliance_mm_per_n"]
    for codec in ("ids", "eds"):
        assert_passive_every_tick(run(codec, k, env))


@pytest.mark.parametrize("k", H2_RATIOS)
def test_h2_eds_tracks_force_better_than_ids_in_medium(k: int) -> None:
    ids, eds = h2("medium", k)
    assert eds["force_rms_error_n"] < ids["force_rms_error_n"]


@pytest.mark.parametrize(
    "k",
    [
        4,
        pytest.param(
            7, marks=pytest.mark.xfail(strict=True, reason="finding, see docs/findings.md")
        ),
        pytest.param(
            10, marks=pytest.mark.xfail(strict=True, reason="finding, see docs/findings.md")
        ),
        20,
    ],
)
def test_h2_eds_tracks_force_better_than_ids_in_rigid(k: int) -> None:
    # Finding: at k = 7 and 10 eDS's force-tracking error against the rigid plate exceeds
    # iDS's (with the default 100 Hz wave filter: 0.507 against 0.467 N and 0.974 against
    # 0.500 N, seed 0; impact transients: ELS holds the pre-contact wave across the impact).
    # Without the filter k = 7 held (0.558 against 0.583 N) and k = 10 failed (1.30 against
    # 0.66 N). Strict xfail, so a change in behaviour shows up here rather than silently.
    ids, eds = h2("rigid", k)
    assert eds["force_rms_error_n"] < ids["force_rms_error_n"]


def test_same_seed_gives_identical_runs_and_other_seeds_differ() -> None:
    config = SimConfig(
        codec="eds", k=7, env="medium", seconds=3.0, seed=11, jitter_ms=3.0, loss=0.05
    )
    a, b = simulate(config), simulate(config)
    for name in (f.name for f in dataclasses.fields(a.traces)):
        assert np.array_equal(getattr(a.traces, name), getattr(b.traces, name)), name
    c = simulate(
        SimConfig(codec="eds", k=7, env="medium", seconds=3.0, seed=12, jitter_ms=3.0, loss=0.05)
    )
    assert not np.array_equal(a.traces.hsi_force_n, c.traces.hsi_force_n)


@pytest.mark.parametrize("codec", ["raw", "ids", "eds"])
def test_passive_and_stable_under_loss_and_jitter(codec: str) -> None:
    k = 1 if codec == "raw" else 10
    result = simulate(
        SimConfig(
            codec=codec,
            k=k,
            env="rigid",
            seconds=5.0,
            delay_ms=20.0,
            jitter_ms=10.0,
            margin_ms=5.0,
            loss=0.2,
            seed=3,
        )
    )
    assert result.stable
    assert_passive_every_tick(result)
    assert result.command.lost > 0 and result.reflection.lost > 0
    assert result.command.late > 0, "jitter beyond the margin makes frames late"
    assert result.command.held_samples > 0


def test_exactly_one_frame_per_k_ticks() -> None:
    result = run("eds", 10, "medium")
    assert result.command.frames == 10_000 // 10
    # The teleoperator sends from its session's start, the first command frame (tick k here).
    assert result.reflection.samples == 10_000 - 10
    assert result.reflection.frames == result.reflection.samples // 10
    assert result.command.cr == result.reflection.cr == 10


def test_bit_rate_uses_real_wire_sizes() -> None:
    from hapnet.core.codecs import get_codec
    from hapnet.wire import datagram_bytes

    result = run("eds", 10, "medium")
    encoder = get_codec("eds").make_encoder(10, (1,), 1e-3)
    frame = encoder.push(np.ones((10, 1)))[0].frame
    size = datagram_bytes(frame, 2, 10)
    # PROTOCOL.md's 67-byte example (seq and session are a fixed header in wire v3) with
    # send_ns 5 → 9 bytes (+4), echo_ns 1 → 9 (+8), hold_ns 1 → 5 (+4) and ack_seq 1 → 5 (+4),
    # plus 28 bytes of IPv4 and UDP.
    assert size == 67 + 4 + 8 + 4 + 4 + 28
    assert result.command.bytes_sent >= 1000 * (size - 8)
    assert result.command.bitrate_bps == result.command.bytes_sent * 8 / 10.0


def test_the_teleoperator_starts_at_its_session_or_a_chosen_lag_after() -> None:
    config = SimConfig(codec="eds", k=10, env="medium", seconds=1.0)
    by_session = simulate(config)
    assert by_session.reflection.samples == 1000 - 10, "from the first command frame, tick k"
    for lag in (1, 3, 25):
        lagged = simulate(dataclasses.replace(config, session_lag_ticks=lag))
        assert lagged.reflection.samples == 1000 - 10 - lag
        assert lagged.passive
    for bad in (-1, True, 1.5):
        with pytest.raises(ConfigError, match="session_lag_ticks"):
            SimConfig(session_lag_ticks=bad)  # type: ignore[arg-type]


ONE_RUN_CASES = {
    "eds ideal": SimConfig(codec="eds", k=10, seconds=1.0, delay_ms=5.0),
    "ids jitter loss rigid": SimConfig(
        codec="ids", k=8, seconds=1.0, delay_ms=10.0, jitter_ms=6.0, loss=0.05, margin_ms=2.0,
        seed=4, env="rigid",
    ),
    "raw wave filter soft 2 DoF": SimConfig(
        codec="raw", k=1, seconds=1.0, delay_ms=2.0, wave_filter_hz=80.0, env="soft", dof=2,
    ),
    "edsev lossy": SimConfig(codec="edsev", k=10, seconds=1.0, jitter_ms=4.0, loss=0.1, seed=2),
    "db": SimConfig(codec="db", k=10, seconds=1.0, delay_ms=3.0),
    "eds zero policy sim-measured": SimConfig(
        codec="eds", k=12, seconds=1.0, jitter_ms=5.0, loss=0.05, margin_ms=1.0,
        policy=HoldPolicy.ZERO, device="sim-measured",
    ),
    "ids sim-impedance": SimConfig(codec="ids", k=10, seconds=1.0, device="sim-impedance"),
    "mm": SimConfig(codec="mm", k=18, seconds=1.5, delay_ms=5.0, jitter_ms=2.0, seed=1),
    "mm rigid lossy 2 DoF": SimConfig(
        codec="mm", k=40, seconds=1.5, jitter_ms=6.0, loss=0.1, margin_ms=2.0, seed=3,
        env="rigid", dof=2,
    ),
    "mm soft added compliance": SimConfig(
        codec="mm", k=18, seconds=1.5, env="soft", mm_added_compliance_mm_per_n=0.7,
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", list(ONE_RUN_CASES))
def test_one_run_on_the_tick_kernel_is_the_array_path_to_the_bit(name: str) -> None:
    # simulate() runs the endpoints' float kernel; perceive's batches run the array path. One
    # run on each gives the same traces and the same path reports.
    config = ONE_RUN_CASES[name]
    floats, arrays = simulate(config), simulate(config, arrays=True)
    for field in dataclasses.fields(Traces):
        a, b = getattr(floats.traces, field.name), getattr(arrays.traces, field.name)
        assert a.shape == b.shape and np.array_equal(a, b), f"{field.name} differs"
    assert floats.command == arrays.command and floats.reflection == arrays.reflection
    if config.loss:  # the impaired cases exercise what they claim to
        assert arrays.command.lost > 0
        if config.codec == "mm":  # it extrapolates what is missing, and adopts late news
            assert arrays.command.late > 0 and arrays.reflection.lost > 0
        else:
            assert arrays.command.held_samples + arrays.command.enforced_samples > 0
