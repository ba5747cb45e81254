"""mm's float kernel (hapnet.core.mm.tick, the daemons' and hapnet.Link's) against the array
one (the batch's): the same renderer, estimator, codec and ports to the bit."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.codecs import get_codec
from hapnet.core.codecs.base import Frame, FrameMode
from hapnet.core.mm.codec import MmDecoder, make_encoder, mm_width
from hapnet.core.mm.estimator import ContactEstimator
from hapnet.core.mm.render import ModelRenderer, RenderLimits
from hapnet.core.mm.tick import TickEstimator, TickMmDecoder, TickMmEncoder, TickRenderer
from hapnet.core.paths import MmPath
from hapnet.devices.mm import (
    MmOperatorArrayPort,
    MmOperatorPort,
    MmTeleoperatorArrayPort,
    MmTeleoperatorPort,
)
from hapnet.devices.port import PortLimits
from hapnet.errors import InputError
from hapnet.wire import mm_budget

TS = 1e-3


def _equal(floats: Any, array: Any) -> bool:
    """A flat float list against an array of any shape, row-major, to the bit (±0 equal)."""
    return bool(np.array_equal(np.ravel(np.asarray(floats, dtype=np.float64)), np.ravel(array)))


def _models(rng: np.random.Generator, dof: int, ticks: int) -> np.ndarray:
    """Models as the estimator sends them: a wall near 10 mm, no wall (K̂ = 0) at times, from
    the soft spring's stiffness to above the plate's, each held for a while."""
    out = np.zeros((ticks, 3, dof))
    model = np.zeros((3, dof))
    for n in range(ticks):
        if n == 0 or rng.random() < 0.03:
            model = np.stack(
                [
                    rng.uniform(0.0, 0.02, dof),
                    np.where(rng.random(dof) < 0.2, 0.0, 10 ** rng.uniform(1.5, 5.5, dof)),
                    rng.uniform(0.0, 1200.0, dof),
                ]
            )
        out[n] = model
    return out


def _presses(
    rng: np.random.Generator, dof: int, ticks: int, rate_hz: float, jerk_m: float = 0.0
) -> np.ndarray:
    """A hand pressing in and out across 10 mm at ``rate_hz``, and its velocity; ``jerk_m``:
    position noise the velocity does not see (a hand moving further in a tick than ``T·v``
    says, which is what the tank's controller is for)."""
    t = np.arange(ticks + 1) * TS
    phase = rng.uniform(0, 2 * np.pi, dof)
    x = (
        0.01
        + 0.012 * np.sin(2 * np.pi * rate_hz * t[:, None] + phase)
        + rng.normal(0, 2e-5, (ticks + 1, dof))
    )
    motion = np.stack([x[:-1], np.diff(x, axis=0) / TS], axis=1)
    motion[:, 0] += rng.normal(0, jerk_m, (ticks, dof)) if jerk_m else 0.0
    return motion


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    dof=st.integers(1, 3),
    rate_hz=st.floats(0.3, 3.0),
    jerk_m=st.sampled_from([0.0, 2e-4]),
    added=st.sampled_from([0.0, 0.7e-3]),
    releases=st.sampled_from([0.0, 0.02]),
)
def test_the_float_renderer_is_the_array_renderer(
    seed: int, dof: int, rate_hz: float, jerk_m: float, added: float, releases: float
) -> None:
    rng = np.random.default_rng(seed)
    ticks = 1000
    models, motion = _models(rng, dof, ticks), _presses(rng, dof, ticks, rate_hz, jerk_m)
    limits = RenderLimits(TS, max_force_n=40.0, added_compliance_m_per_n=added)
    floats, array = TickRenderer(limits, dof), ModelRenderer(limits, (dof,))
    for n in range(ticks):
        x, v = motion[n]
        if rng.random() < releases:  # a fault's release, measured or not
            at = None if rng.random() < 0.5 else x
            floats.release(None if at is None else at.tolist())
            array.release(at)
            continue
        force, wanted = floats.step(models[n].ravel().tolist(), x.tolist(), v.tolist())
        rendered = array.step(models[n], x, v)
        assert _equal(force, rendered.force_n) and _equal(wanted, rendered.model_force_n)
        assert _equal(floats.tank_j, array.tank_j) and _equal(floats.observed_j, array.observed_j)
        assert _equal(floats.rendered_stiffness_n_per_m, array.rendered_stiffness_n_per_m)
        assert _equal(floats.surface_m, array.surface_m) and _equal(floats.model, array.model)


def test_the_renderer_cases_reach_the_tank_controller() -> None:
    """The hypothesis cases are not all easy: under a jerky hand the tank's controller cuts the
    force to what it can pay, in floats as on arrays."""
    rng = np.random.default_rng(1)
    ticks = 3000
    models, motion = _models(rng, 1, ticks), _presses(rng, 1, ticks, 1.0, jerk_m=2e-4)
    limits = RenderLimits(TS, max_force_n=40.0)
    floats, array = TickRenderer(limits, 1), ModelRenderer(limits, (1,))
    cut = 0
    for n in range(ticks):
        x, v = motion[n]
        force, wanted = floats.step(models[n].ravel().tolist(), x.tolist(), v.tolist())
        rendered = array.step(models[n], x, v)
        assert _equal(force, rendered.force_n)
        cut += force[0] < wanted[0]
    assert cut > 0


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    dof=st.integers(1, 3),
    stiffness_n_per_m=st.floats(200.0, 2e5),
    damping_n_s_per_m=st.floats(0.0, 1500.0),
    noise_n=st.floats(0.0, 0.5),
)
def test_the_float_estimator_is_the_array_estimator(
    seed: int, dof: int, stiffness_n_per_m: float, damping_n_s_per_m: float, noise_n: float
) -> None:
    rng = np.random.default_rng(seed)
    ticks = 1000
    motion = _presses(rng, dof, ticks, rng.uniform(0.5, 2.0))
    wall = 0.01 + rng.uniform(-0.003, 0.003)
    floats, array = TickEstimator(dof), ContactEstimator((dof,))
    published = 0
    for n in range(ticks):
        x, v = motion[n]
        if n == ticks // 2:
            wall += 0.004  # the wall moves away: free space where it was clears it
        force = stiffness_n_per_m * (x - wall) + damping_n_s_per_m * v
        force = np.where(x > wall, np.maximum(force, 0.0), 0.0) + rng.normal(0, noise_n, dof)
        got = floats.step(x.tolist(), v.tolist(), force.tolist())
        want = array.step(x, v, force)
        assert _equal(got, want)
        assert _equal(floats.theta, array.theta) and _equal(floats.p, array.p)
        published += bool(np.any(want[1] > 0))
    assert published > 0  # the cases reach contact


def test_a_degenerate_regression_divides_as_numpy_does_and_never_raises() -> None:
    """A covariance worn to zero (its trace 0) makes the RLS step divide by zero: the array
    estimator gets inf and nan with numpy's rules, and the tick's must get the same, not a
    ZeroDivisionError that would end the control loop."""
    floats, array = TickEstimator(1), ContactEstimator((1,))
    for estimator_input in ([0.011], [0.1], [2.0]), ([0.012], [0.1], [3.0]):
        x, v, f = estimator_input
        floats.step(x, v, f)
        with np.errstate(all="ignore"):
            array.step(np.array(x), np.array(v), np.array(f))
    floats.p = [[[0.0] * 3 for _ in range(3)]]
    array.p = np.zeros((1, 3, 3))
    got = floats.step([0.013], [0.1], [4.0])
    with np.errstate(all="ignore"):
        want = array.step(np.array([0.013]), np.array([0.1]), np.array([4.0]))
    assert _equal(got, want) and _equal(floats.theta, array.theta)
    assert np.array_equal(np.ravel(floats.p), np.ravel(array.p), equal_nan=True)


@pytest.mark.parametrize("path", ["command", "reflection"])
@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    dof=st.integers(1, 3),
    k=st.integers(1, 60),
    start=st.sampled_from([0, 120, 65_500]),
)
def test_the_float_encoder_sends_the_array_encoders_frames(
    path: str, seed: int, dof: int, k: int, start: int
) -> None:
    rng = np.random.default_rng(seed)
    width = mm_width(path)
    budget = mm_budget(width, dof, k)
    floats = MmPath(get_codec("mm"), path, k, dof, TS).encoder()
    assert isinstance(floats, TickMmEncoder)
    array = make_encoder(path, budget, (dof,), TS)
    floats.samples_in = array.samples_in = start  # across msgpack's index widths
    ticks = 800
    samples = _models(rng, dof, ticks) if path == "reflection" else _presses(rng, dof, ticks, 1.0)
    for n in range(ticks):
        # Models that move by less than a step now and then (REFRESH and mixed frames).
        sample = samples[n] * (1 + rng.normal(0, 0.02, samples[n].shape))
        frame = floats.step(sample.ravel().tolist())
        emitted = array.push(sample[np.newaxis])
        assert (frame is None) == (not emitted)
        if frame is not None:
            other = emitted[0].frame
            assert frame.first_sample == other.first_sample
            assert _equal(frame.flat_values(), other.values)
            assert frame.mode_bytes() == other.mode_bytes()
            assert _equal(frame.energy_floats(), other.energy_in_j)
    assert floats.samples_in == array.samples_in


def test_a_bad_sample_is_refused_by_the_float_encoder() -> None:
    encoder = MmPath(get_codec("mm"), "command", 10, 2, TS).encoder()
    with pytest.raises(InputError, match="expected 4"):
        encoder.step([0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="finite"):
        encoder.step([0.0, float("nan"), 0.0, 0.0])
    with pytest.raises(InputError, match="not numbers"):
        encoder.step([0.0, "x", 0.0, 0.0])  # type: ignore[list-item]
    assert encoder.samples_in == 0


def _frame(rng: np.random.Generator, width: int, dof: int, first: int, floats: bool) -> Frame:
    values = rng.normal(0, 1, (width, dof))
    modes = rng.choice([FrameMode.STATE, FrameMode.MODEL, FrameMode.KEEP], dof).astype(np.uint8)
    if floats:  # as the wire decoder makes them
        return Frame.of_floats(first, tuple(values.ravel().tolist()), (0.0,) * dof, modes.tobytes())
    return Frame(first, values, np.zeros(dof), modes)


@pytest.mark.parametrize("command", [True, False])
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), dof=st.integers(1, 3))
def test_the_float_decoder_plays_the_array_decoders_samples(
    command: bool, seed: int, dof: int
) -> None:
    """Frames early, late, duplicated, reordered and beyond the store; seeks, plays and
    backward slips, in any order: the same outcomes, samples, flags and counters."""
    rng = np.random.default_rng(seed)
    width = 2 if command else 3
    floats = TickMmDecoder(width, dof, TS, command, max_samples_ahead=300, max_frames=8)
    array = MmDecoder(width, (dof,), TS, command, max_samples_ahead=300, max_frames=8)
    for _ in range(600):
        op = rng.random()
        if op < 0.25:
            first = int(array.next_sample + rng.integers(-40, 400))
            frame = _frame(rng, width, dof, max(first, 0), bool(rng.random() < 0.5))
            assert floats.receive(frame) == array.receive(frame)
        elif op < 0.28:
            target = int(array.next_sample + rng.integers(0, 50))
            floats.seek(target)
            array.seek(target)
        elif op < 0.32:
            got, want = floats.repeat(), array.repeat()
            assert _equal(got.values, want.values) and got.held and bool(want.held[0])
        else:
            got, want = floats.play(), array.play(1)
            assert _equal(got.values, want.values) and got.held == bool(want.held[0])
            assert got.enforced == 0
        assert floats.next_sample == array.next_sample
        assert floats.frames_buffered == array.frames_buffered
        assert floats.stats == array.stats
    assert array.stats.samples_extrapolated > 0 or not command


def test_the_float_decoder_refuses_a_frame_of_the_wrong_shape() -> None:
    decoder = TickMmDecoder(3, 2, TS, command=False)
    frame = Frame.of_floats(0, (0.0,) * 4, (0.0, 0.0), bytes(2))
    with pytest.raises(InputError, match="shape"):
        decoder.receive(frame)


class _Scripted:
    """A device that measures a scripted sequence (a fault where it says NaN) and records what
    it was told to do."""

    def __init__(self, measurements: np.ndarray) -> None:
        self.measurements = measurements
        self.n = 0
        self.actuated: list[list[float]] = []

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        row = self.measurements[self.n % len(self.measurements)]
        self.n += 1
        return row[0], row[1]

    def actuate(self, command: np.ndarray) -> None:
        self.actuated.append(command.tolist())


def _clock() -> int:
    return 0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), dof=st.integers(1, 2))
def test_the_float_ports_are_the_array_ports_through_faults(seed: int, dof: int) -> None:
    """Both sides measured, rendered or estimated, actuated, faulted (a NaN measurement) and
    recovered, and safe (the watchdog's step): the same samples out, the same commands to the
    device, the same state."""
    rng = np.random.default_rng(seed)
    ticks = 1200
    hand = _presses(rng, dof, ticks, 1.5)
    hand[rng.random(ticks) < 0.01, 0] = np.nan
    robot_x = hand[:, 0] + rng.normal(0, 1e-4, (ticks, dof))
    wall = 0.01
    force = np.where(robot_x > wall, 800.0 * (robot_x - wall), 0.0)
    force = force + rng.normal(0, 0.1, (ticks, dof))
    robot = np.stack([robot_x, -force], axis=1)  # the environment's force on the robot
    limits = PortLimits(max_force_n=40.0, recover_ticks=5)
    ops = [
        cls(_Scripted(hand), dof, TS, limits, _clock, check_sign=False)
        for cls in (MmOperatorPort, MmOperatorArrayPort)
    ]
    tos = [
        cls(_Scripted(robot), dof, TS, limits, _clock, check_sign=False)
        for cls in (MmTeleoperatorPort, MmTeleoperatorArrayPort)
    ]
    models = _models(rng, dof, ticks)
    published = False
    for n in range(ticks):
        safe = rng.random() < 0.02
        command = [p.safe_step() if safe else p.step(_as(p, models[n])) for p in ops]
        assert _equal(command[0], command[1])
        reflected = [p.safe_step() if safe else p.step(_as(p, command[1])) for p in tos]
        assert _equal(reflected[0], reflected[1])
        published |= any(k > 0 for k in reflected[0][dof : 2 * dof])
        for a, b in (ops, tos):
            assert _equal(a.position_m, b.position_m) and _equal(a.force_n, b.force_n)
            assert _equal(a.velocity_m_per_s, b.velocity_m_per_s)
            assert _equal(a.balance_j, b.balance_j) and a.faulted == b.faulted
    assert _equal(ops[0].tank_j, ops[1].tank_j)
    for a, b in (ops, tos):
        assert a.device.actuated == b.device.actuated and a.summary() == b.summary()
    assert ops[0].faults["not_finite"] > 0 and published  # the cases reach faults and contact


def _as(port: Any, sample: Any) -> Any:
    """A path sample as ``port`` takes it: a flat list, or the array."""
    return np.ravel(sample).tolist() if port.wave_floats else np.asarray(sample)
