"""Stimuli: explorations of a remote environment through the closed loop, many at once.

A stimulus is one 2 s exploration (paper §V-A.4) through the whole teleoperation system of
:mod:`hapnet.sim.loop`: the HSI in the participant's hand, both wave paths through the codec at
ratio ``k`` (raw for the standard), the link's delay, and the TO touching the environment. A batch
runs one stimulus per channel, so hundreds of explorations cost about as much as one; batches are
capped at ``MAX_BATCH`` channels to bound the traces' memory (~90 MB at 2 s; about twice that
for mm, whose stimuli are primed by a press of up to 2.4 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from hapnet.core.codecs import get_codec
from hapnet.core.energy import FloatArray
from hapnet.core.paths import path_kind
from hapnet.core.receive import WAVE_FILTER_HZ
from hapnet.core.wave import WAVE_IMPEDANCE_N_S_PER_M
from hapnet.perceive.cohort import Explorations
from hapnet.perceive.cues import stimulus_cues
from hapnet.plant.device import HsiArm, Teleoperator
from hapnet.plant.direct import DirectTouch
from hapnet.plant.environment import Environment
from hapnet.plant.operator import ArmParams, Intent
from hapnet.sim.loop import SimConfig, SimPath, run_loop, within_rig
from hapnet.sim.sides import PEAK_FORCE_N, SIM_SIDES

STIMULUS_S = 2.0
MAX_BATCH = 360
DIRECT = "direct"
"""The stimulus of the true environment: the hand touching it with no link
(:class:`hapnet.plant.direct.DirectTouch`); a standard, never a codec."""
STANDARDS = (DIRECT, "raw")
"""What a comparison can be judged against: the true environment, or raw's rendering of it (the
paper's standard)."""


@dataclass(frozen=True, slots=True)
class Cues:
    """The physical cues of a batch of stimuli, one value per stimulus
    (:mod:`hapnet.perceive.cues`)."""

    compliance_mm_per_n: FloatArray
    """Loading-phase compliance: the stiffness cue."""
    hysteresis_n_s_per_m: FloatArray
    """The contact's equivalent viscosity: the loss cue."""
    vibration_um: FloatArray
    """Threshold-weighted handle vibration, as the equally detectable 175 Hz sine's peak."""
    ripple_n: FloatArray
    """Force ripple in 30-300 Hz (N RMS), reported beside the cues, not judged."""
    peak_force_n: FloatArray
    passive: bool
    """Both paths' energy margins stayed ≥ 0 at every tick in every stimulus."""
    stable: bool
    """Every stimulus stayed finite, inside the rig's workspace and under its peak force."""

    @property
    def trials(self) -> int:
        """Number of stimuli."""
        return int(self.compliance_mm_per_n.shape[0])

    def part(self, index: slice | npt.NDArray[np.intp]) -> Cues:
        """The stimuli at ``index``."""
        return Cues(
            self.compliance_mm_per_n[index],
            self.hysteresis_n_s_per_m[index],
            self.vibration_um[index],
            self.ripple_n[index],
            self.peak_force_n[index],
            self.passive,
            self.stable,
        )

    @staticmethod
    def join(parts: list[Cues]) -> Cues:
        """Concatenate batches in order."""
        return Cues(
            np.concatenate([p.compliance_mm_per_n for p in parts]),
            np.concatenate([p.hysteresis_n_s_per_m for p in parts]),
            np.concatenate([p.vibration_um for p in parts]),
            np.concatenate([p.ripple_n for p in parts]),
            np.concatenate([p.peak_force_n for p in parts]),
            all(p.passive for p in parts),
            all(p.stable for p in parts),
        )


def _slice(batch: Explorations, start: int, stop: int) -> Explorations:
    arm, intent = batch.arm, batch.intent

    def cut(value: float | FloatArray) -> FloatArray:
        return np.asarray(value, dtype=np.float64)[start:stop]

    return Explorations(
        ArmParams(cut(arm.mass_kg), cut(arm.stiffness_n_per_m), cut(arm.damping_n_s_per_m)),
        Intent(*(cut(v) for v in (intent.low_m, intent.high_m, intent.rate_hz, intent.phase))),
    )


def _priming_ticks(batch: Explorations, ts_s: float) -> npt.NDArray[np.intp]:
    """Per exploration, the ticks of one whole press (its intent's period): a priming press
    ends where the judged stimulus starts, at rest at the low point."""
    ticks: npt.NDArray[np.intp] = np.rint(1.0 / (batch.intent.rate_hz * ts_s)).astype(np.intp)
    return ticks


def _window(signal: FloatArray, start: npt.NDArray[np.intp], ticks: int) -> FloatArray:
    """Per channel (column), ``ticks`` rows from that channel's ``start``."""
    rows = start[np.newaxis, :] + np.arange(ticks)[:, np.newaxis]
    out: FloatArray = np.take_along_axis(signal, rows, axis=0)
    return out


def _cues(
    position_m: FloatArray,
    velocity_m_per_s: FloatArray,
    force_n: FloatArray,
    ts_s: float,
    passive: bool,
    stable: bool,
) -> Cues:
    cues = stimulus_cues(position_m, velocity_m_per_s, force_n, ts_s)
    return Cues(
        cues.compliance_mm_per_n,
        cues.hysteresis_n_s_per_m,
        cues.vibration_um,
        cues.ripple_n,
        np.abs(force_n).max(axis=0),
        passive,
        stable,
    )


def _run_direct(config: SimConfig, batch: Explorations) -> Cues:
    """The true environment touched through the handle, no link."""
    touch = DirectTouch(config.ts_s, config.environment, batch.intent, batch.arm)
    ticks = round(config.seconds * config.fs_hz)
    position, velocity, force = (np.empty((ticks, batch.channels)) for _ in range(3))
    for n in range(ticks):
        touch.step()
        position[n], velocity[n], force[n] = (
            touch.position_m,
            touch.velocity_m_per_s,
            touch.force_n,
        )
    # Nothing but the hand and the environment: passive by construction, and no actuator whose
    # peak force could be exceeded (a hand striking the plate at 0.4 m/s meets 376 N of its
    # damping): stable is finite and inside the workspace.
    stable = within_rig((position,), (force,), math.inf)
    return _cues(position, velocity, force, config.ts_s, True, stable)


def _run(config: SimConfig, batch: Explorations, seed: int, priming: bool = False) -> Cues:
    stimulus_ticks = round(config.seconds * config.fs_hz)
    lead = _priming_ticks(batch, config.ts_s) if priming else np.zeros(batch.channels, np.intp)
    if priming:
        config = replace(config, seconds=(stimulus_ticks + int(lead.max())) * config.ts_s)
    channels = (batch.channels,)
    hsi: Any = HsiArm(config.b_n_s_per_m, config.ts_s, batch.intent, batch.arm)
    to: Any = Teleoperator(config.b_n_s_per_m, config.ts_s, config.environment, channels)
    # The plants keep the protocol's sign by construction (tests/devices/test_sign.py); a check
    # per trial channel in Python would cost more than the trials.
    sides = SIM_SIDES[get_codec(config.codec).path]
    hsi, to = sides(config, hsi, to, batch.channels, False)
    # Each channel is one trial: an event codec runs one codec per trial (a bank), and mm one
    # byte bucket per trial.
    command = SimPath(config, seed=2 * seed + 1, channels=channels, sized=False, independent=True)
    reflection = SimPath(
        config,
        seed=2 * seed + 2,
        channels=channels,
        sized=False,
        independent=True,
        path="reflection",
    )
    t = run_loop(config, hsi, to, command, reflection)
    margins = np.concatenate(
        [t.command_in_j - t.command_out_j, t.reflection_in_j - t.reflection_out_j, t.tank_j]
    )
    # Passive and stable over the whole run, a priming press included; judged on the stimulus.
    stable = within_rig(
        (t.hsi_position_m, t.to_position_m), (t.hsi_force_n, t.to_force_n), PEAK_FORCE_N
    )
    return _cues(
        _window(t.hsi_position_m, lead, stimulus_ticks),
        _window(t.hsi_velocity_m_per_s, lead, stimulus_ticks),
        _window(t.hsi_force_n, lead, stimulus_ticks),
        config.ts_s,
        bool(np.all(margins >= 0.0)),
        stable,
    )


@dataclass(frozen=True, slots=True)
class Rig:
    """The teleoperation rig the stimuli run through, beyond the codec: declared inputs."""

    b_n_s_per_m: float = WAVE_IMPEDANCE_N_S_PER_M
    """Wave impedance (:data:`~hapnet.core.wave.WAVE_IMPEDANCE_N_S_PER_M`). The thresholds fall
    as b grows (a held wave holds ``b·v`` too: eDS's added compliance in medium grows with b;
    ``bench/bench_rig.py``, docs/perceive.md)."""
    wave_filter_hz: float = WAVE_FILTER_HZ
    """The passive low-pass on each received wave (:class:`hapnet.core.receive.WaveFilter`;
    Niemeyer & Slotine 2004). 100 Hz removes the raw standard's 250 Hz ringing (medium: force
    ripple 0.031 → 0.0008 N) at +0.035 mm/N of raw compliance (``bench/bench_wave_filter.py``);
    0: none."""
    delay_ms: float = 0.0
    """One-way network delay per path."""
    mm_added_compliance_mm_per_n: float = 0.0
    """mm only: a compliance rendered in series with the model to match the raw standard
    (:class:`~hapnet.core.mm.render.RenderLimits`); 0: none, the model as estimated."""
    mm_priming: bool = True
    """mm only: one whole press before each judged 2 s, so the stimulus starts with the model a
    real link carries from the contacts before (in the paper one spring stays connected for a
    block). Without it every stimulus's first contact is blind: the robot has sent no model
    yet. The other codecs keep nothing across contacts, so they are run without one."""


def present(
    codec: str,
    k: int,
    env: Environment,
    batch: Explorations,
    rig: Rig = Rig(),
    seed: int = 0,
    session_lag_ticks: int = 0,
) -> Cues:
    """Run every exploration of ``batch`` through ``codec`` at ``k`` on ``rig``; their cues, in
    order. ``session_lag_ticks`` sets the phase between the paths' frames (:class:`SimConfig`).
    ``codec`` :data:`DIRECT` touches the environment with no link (``k``, the lag and the
    rig's link do not apply)."""
    config = SimConfig(
        codec="raw" if codec == DIRECT else codec,
        k=k,
        env=env,
        seconds=STIMULUS_S,
        b_n_s_per_m=rig.b_n_s_per_m,
        wave_filter_hz=rig.wave_filter_hz,
        delay_ms=rig.delay_ms,
        mm_added_compliance_mm_per_n=rig.mm_added_compliance_mm_per_n,
        seed=seed,
        session_lag_ticks=session_lag_ticks,
    )
    starts = range(0, batch.channels, MAX_BATCH)
    slices = [_slice(batch, start, start + MAX_BATCH) for start in starts]
    if codec == DIRECT:
        return Cues.join([_run_direct(config, part) for part in slices])
    priming = rig.mm_priming and path_kind(get_codec(codec)).learns_model
    return Cues.join([_run(config, part, seed, priming) for part in slices])
