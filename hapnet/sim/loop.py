"""The offline closed loop on a virtual clock: the whole teleoperation system, deterministically.

One tick of ``Ts`` (1 ms at 1 kHz), in this order on each side:

1. frames that have arrived by the tick's time go to the receive core (:mod:`hapnet.core.receive`,
   the daemons' own): the watchdog and the jitter buffer in front of the decoder;
2. the jitter buffer plays this tick's sender sample (DESIGN.md §4), or a zero wave before playout;
3. the plant steps with that wave, or in its safe state while the watchdog says so, and returns
   the wave to send (``hapnet.plant.device``);
4. the encoder absorbs it and may emit a frame, which the link carries.

A frame computed in tick ``m`` is usable at tick ``m + 1`` at the earliest (one tick of transport,
added to the link's own delay); this breaks the algebraic loop that a zero-delay raw path would
close. The playout offset is the daemons': the lowest transit seen in the warm-up window plus the
margin, in whole ticks (:mod:`hapnet.core.jitter`); with an ideal link and no warm-up it is
``1 + ⌈(delay + margin)/Ts⌉ − lead`` ticks, with the codec's lead (0 for raw, 1 for iDS and eDS,
whose frames are sent one sample before they start). Frames that miss their playout tick are
late: the decoder's ledger decides what plays instead.

The session is modelled as the daemons run it once its handshake has completed at time 0
(:mod:`hapnet.sim.faithful` runs that handshake and the wire for real, and a test holds both equal):
the operator's watchdog was fed by the handshake's answer at time 0; the teleoperator is safe, and
sends nothing, until the first command frame arrives, when its session, and so its reflection
encoder, starts.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hapnet import limits
from hapnet.core.codecs import Frame, HoldPolicy, get_codec
from hapnet.core.codecs.base import DecoderStats
from hapnet.core.energy import FloatArray
from hapnet.core.jitter import WARMUP_NS, JitterBuffer
from hapnet.core.paths import codec_path, path_kind
from hapnet.core.receive import (
    WAVE_FILTER_HZ,
    TickWaveFilter,
    Watchdog,
    WaveFilter,
    incoming_wave,
)
from hapnet.core.wave import WAVE_IMPEDANCE_N_S_PER_M, check_impedance
from hapnet.devices.waves import array_port
from hapnet.errors import ConfigError
from hapnet.plant.device import HsiArm, Teleoperator, TeleoperatorParams
from hapnet.plant.environment import Environment, environment
from hapnet.plant.operator import ArmParams, make_intent
from hapnet.plant.tick import TickHsiArm, TickTeleoperator
from hapnet.sim.link import Link, LinkConfig, LinkStats
from hapnet.sim.sides import (
    MM_TRACES,
    PEAK_FORCE_N,
    RECORDS,
    SIM_SIDES,
)
from hapnet.wire import datagram_bytes

# The rig's limits (paper §V-A): leaving them means the loop is not stable in practice.
WORKSPACE_M = 0.31


@dataclass(frozen=True, slots=True)
class SimConfig:
    """One closed-loop run."""

    codec: str = "eds"
    k: int = 10
    env: str | Environment = "medium"
    scenario: str = "probe"
    seconds: float = 30.0
    fs_hz: float = 1000.0
    b_n_s_per_m: float = WAVE_IMPEDANCE_N_S_PER_M
    """Wave impedance (N·s/m)."""
    dof: int = 1
    seed: int = 0
    delay_ms: float = 0.0
    """One-way network delay per path, on top of one tick of transport."""
    jitter_ms: float = 0.0
    loss: float = 0.0
    margin_ms: float | None = None
    """Playout margin for jitter on top of the lowest transit; None: the link's largest jitter."""
    warmup_ms: float | None = None
    """The window whose lowest transit anchors the playout offset. None: the daemons' 200 ms
    when the link jitters, else 0: without jitter the first frame's transit is already the
    lowest, and waiting would only leave the start uncoupled, and with wave variables an
    uncoupled start is a lasting position offset between the hand and the robot."""
    watchdog_ms: float = 250.0
    """Silence after which a side goes to its safe state (the daemons' default)."""
    wave_filter_hz: float = WAVE_FILTER_HZ
    """Cut-off of the passive low-pass on each received wave (:class:`WaveFilter`, as the
    daemons' ``--wave-filter-hz``); 0: none."""
    device: str = "sim"
    """``sim``: the plants as wave ports, the HSI solved implicitly with the wave; ``sim-measured``:
    the same plants behind the device protocol's adapters, measured then actuated as real
    hardware is (:mod:`hapnet.devices`); ``sim-impedance``: the same, the robot commanded by a
    position set-point its servo holds (:class:`~hapnet.devices.port.ImpedancePort`)."""
    mm_added_compliance_mm_per_n: float = 0.0
    """mm only: a compliance the operator renders in series with the model, to match the raw
    standard's displayed compliance when the user asks for it (:class:`RenderLimits`); 0: none."""
    session_lag_ticks: int = 0
    """Ticks from the teleoperator's first command frame to the start of its session, and so of
    its encoder (0: at once, as the daemons do on a link whose delay is whole frames). It sets
    the phase between the two paths' frames, to which the perceptual thresholds are sensitive
    (docs/findings.md); ``hapnet perceive`` spreads its trials over several."""
    policy: HoldPolicy = HoldPolicy.HOLD
    arm: ArmParams = field(default_factory=ArmParams)
    teleoperator: TeleoperatorParams = field(default_factory=TeleoperatorParams)

    def __post_init__(self) -> None:
        get_codec(self.codec)
        check_impedance(self.b_n_s_per_m)
        if not (math.isfinite(self.seconds) and 0 < self.seconds <= 3600):
            raise ConfigError("seconds", self.seconds, "0 < seconds <= 3600")
        limits.FS_HZ.check("fs_hz", self.fs_hz)
        limits.DOF.check("dof", self.dof)
        limits.WATCHDOG_MS.check("watchdog_ms", self.watchdog_ms)
        WaveFilter(self.wave_filter_hz, self.ts_s, (1,))  # validates the cut-off
        if self.device not in ("sim", "sim-measured", "sim-impedance"):
            raise ConfigError("device", self.device, "one of sim, sim-measured, sim-impedance")
        if self.device == "sim-impedance" and not path_kind(get_codec(self.codec)).impedance_robot:
            raise ConfigError(
                "device",
                self.device,
                "sim or sim-measured for codec mm (a velocity-commanded robot)",
            )
        added = self.mm_added_compliance_mm_per_n
        if not (math.isfinite(added) and 0.0 <= added <= 100.0):
            raise ConfigError("mm_added_compliance_mm_per_n", added, "0 to 100 mm/N")
        lag = self.session_lag_ticks
        if isinstance(lag, bool) or not isinstance(lag, int) or not 0 <= lag <= 1_000_000:
            raise ConfigError("session_lag_ticks", lag, "an integer from 0 to 1000000")
        for name in ("delay_ms", "jitter_ms", "margin_ms", "warmup_ms"):
            value = getattr(self, name)
            if value is not None:
                limits.TIME_MS.check(name, value)

    @property
    def environment(self) -> Environment:
        """The environment object."""
        return environment(self.env) if isinstance(self.env, str) else self.env

    @property
    def ts_s(self) -> float:
        """Sample period."""
        return 1.0 / self.fs_hz

    @property
    def warmup_ns(self) -> int:
        """The playout warm-up in effect (see ``warmup_ms``)."""
        if self.warmup_ms is not None:
            return round(self.warmup_ms * 1e6)
        return WARMUP_NS if self.jitter_ms > 0 else 0

    @property
    def playout_margin_ms(self) -> float:
        """The playout margin in effect (see ``margin_ms``)."""
        return self.jitter_ms if self.margin_ms is None else self.margin_ms

    def link(self) -> LinkConfig:
        """The impairments of each direction."""
        return LinkConfig(
            delay_ns=round(self.delay_ms * 1e6),
            jitter_ns=round(self.jitter_ms * 1e6),
            loss=self.loss,
        )


class SimPath:
    """One wave path: encoder, link, and the daemons' receive core (watchdog, jitter buffer,
    ledger-checked decoder), fed frames instead of sealed datagrams.

    ``channels`` defaults to ``(dof,)``; a batch of independent runs (``hapnet perceive``: one
    channel per trial) passes its own shape and ``sized=False``, since such a frame is not one
    datagram: its bytes are then not counted. With ``independent``, an event codec runs as a
    bank, one codec per channel (:mod:`hapnet.core.codecs.bank`): its channels are separate
    runs, not the DoF of one device that share each packet.
    """

    def __init__(
        self,
        config: SimConfig,
        seed: int,
        channels: tuple[int, ...] | None = None,
        sized: bool = True,
        independent: bool = False,
        path: str = "command",
    ) -> None:
        spec = get_codec(config.codec)
        channels = (config.dof,) if channels is None else channels
        self.sized = sized
        self.spec = spec
        self.codec_path = codec_path(spec, path, config.k, config.dof, config.ts_s, config.policy)
        """What this codec's path is (:mod:`hapnet.core.paths`, the registry's choice)."""
        self.independent = independent
        self.path = path
        self.channels = channels
        self.ts_s = config.ts_s
        self.encoder: Any = self._new_encoder()
        self.sample_shape = self.codec_path.batch_sample_shape(channels)
        """The shape of one played sample: ``channels``, or ``(width, *channels)`` for mm."""
        self.decoder: Any = self._new_decoder()
        tick_ns = round(config.ts_s * 1e9)
        link = config.link()
        # One tick of transport on top of the network's own delay (see the module docstring).
        transport = dataclasses.replace(link, delay_ns=link.delay_ns + tick_ns)
        self.link: Link[Frame] = Link(transport, seed=seed)
        self.jitter = JitterBuffer(
            self.decoder,
            tick_ns,
            round(config.playout_margin_ms * 1e6),
            warmup_ns=config.warmup_ns,
        )
        self.jitter.start_clock(0)
        self.watchdog = Watchdog(round(config.watchdog_ms * 1e6))
        """The receiving side's safe state."""
        # The wave filter is for waves (an mm path carries positions and models).
        cutoff = config.wave_filter_hz if self.codec_path.wave_filter else 0.0
        self.wave_filter: Any = self._new_filter(cutoff)
        self.sending = True
        """Whether the sending side has a session (the teleoperator's starts with the first
        command frame it receives)."""
        self.received = 0
        self.sent_steps: list[int] = []
        """The encoder step of every frame sent, for peak rates."""

    tick = False
    """Whether this path runs the tick kernel (floats, :class:`TickSimPath`)."""

    def _new_encoder(self) -> Any:
        return self.codec_path.batch_encoder(self.channels, self.independent)

    def _new_decoder(self) -> Any:
        return self.codec_path.batch_decoder(self.channels, self.independent)

    def _new_filter(self, cutoff_hz: float) -> Any:
        return WaveFilter(cutoff_hz, self.ts_s, self.channels)

    @property
    def offset_ticks(self) -> int:
        """The playout offset (0 until playout has started)."""
        return self.jitter.offset_ticks or 0

    def play(self, tick: int, now_ns: int) -> Any:
        """Deliver what has arrived, then output the wave for this tick (the daemons' order)."""
        for frame in self.link.deliver(now_ns):
            self.received += 1
            self.watchdog.feed(now_ns)
            self.jitter.receive(frame, now_ns, tick)
        self.watchdog.check(now_ns)
        return self._played(tick)

    def _played(self, tick: int) -> Any:
        """This tick's wave from the jitter buffer, filtered (a zero wave before playout)."""
        values, _ = incoming_wave(self.jitter, tick, self.sample_shape)
        return self.wave_filter(values)

    @property
    def safe(self) -> bool:
        """Whether the receiving side's device is in its safe state."""
        return self.watchdog.safe

    def start_sending(self) -> None:
        """The sending side's session starts now: a fresh encoder, as the daemons' does."""
        self.encoder = self._new_encoder()
        self.sending = True

    def send(self, now_ns: int, wave: FloatArray) -> None:
        """Encode this tick's outgoing wave and put any frame on the link (none without a
        session: the daemons count those frames as unsent)."""
        for emission in self.encoder.push(wave[np.newaxis]):
            if not self.sending:
                continue
            size = (
                datagram_bytes(emission.frame, self.spec.wire_id, self.encoder.k)
                if self.sized
                else 0
            )
            self.link.send(now_ns, emission.frame, size)
            self.sent_steps.append(emission.step)

    @property
    def frames_sent(self) -> int:
        """Frames this path has sent."""
        return len(self.sent_steps)

    @property
    def link_stats(self) -> LinkStats:
        """The link's counters."""
        return self.link.stats


class TickSimPath(SimPath):
    """:class:`SimPath` of one run's ``(dof,)`` channels on the tick kernel the endpoints run
    (:mod:`hapnet.core.tick`: the codecs, the ledger and the wave filter in floats, one list
    per DoF; an mm path's samples as flat lists, :mod:`hapnet.core.mm.tick`). The same run as
    the array path to the bit (``tests/sim/test_loop.py``), at a fraction of the cost for one
    run; the batch of independent runs (``perceive``) keeps the arrays."""

    tick = True

    def __init__(self, config: SimConfig, seed: int, path: str = "command") -> None:
        super().__init__(config, seed, path=path)
        # What plays before playout: a zero sample, flat floats (an mm sample's rows in turn).
        self._silence: list[float] = np.zeros(self.codec_path.sample_shape).ravel().tolist()

    def _new_encoder(self) -> Any:
        return self.codec_path.encoder()

    def _new_decoder(self) -> Any:
        return self.codec_path.decoder()

    def _new_filter(self, cutoff_hz: float) -> Any:
        return TickWaveFilter(cutoff_hz, self.ts_s, self.channels[0])

    def _played(self, tick: int) -> Any:
        result = self.jitter.play(tick)
        return self.wave_filter(self._silence if result is None else result.values)

    def send(self, now_ns: int, wave: Any) -> None:
        """Encode this tick's outgoing wave and put any frame on the link (none without a
        session)."""
        frame = self.encoder.step(wave)
        if frame is None or not self.sending:
            return
        size = datagram_bytes(frame, self.spec.wire_id, self.encoder.k) if self.sized else 0
        self.link.send(now_ns, frame, size)
        self.sent_steps.append(self.encoder.samples_in)


@dataclass(frozen=True, slots=True)
class Traces:
    """Per-tick signals, each ``(ticks, dof)``."""

    hsi_position_m: FloatArray
    hsi_velocity_m_per_s: FloatArray
    hsi_force_n: FloatArray
    to_position_m: FloatArray
    to_velocity_m_per_s: FloatArray
    to_force_n: FloatArray
    to_command_m_per_s: FloatArray
    g_l: FloatArray
    g_r: FloatArray
    h_r: FloatArray
    h_l: FloatArray
    command_in_j: FloatArray
    """Cumulative energy of ``g_l`` (the command encoder's input)."""
    command_out_j: FloatArray
    """Cumulative energy of ``g_r`` (the command decoder's output)."""
    reflection_in_j: FloatArray
    reflection_out_j: FloatArray
    tank_j: FloatArray
    """mm: the operator's energy tank (its passivity observer, ≥ 0); 0 for wave codecs."""
    estimated_stiffness_n_per_m: FloatArray
    """mm: the teleoperator's estimate ``K̂`` (0: no wall known); 0 for wave codecs."""
    rendered_stiffness_n_per_m: FloatArray
    """mm: the stiffness the operator renders, ``K_r`` (its received ``K̂`` under the rendering
    bound); 0 for wave codecs."""
    zoh_work_j: FloatArray
    """mm: the energy the rendered force exchanged with the hand under zero-order hold,
    ``Σ f[n]·(x[n+1] − x[n])`` (positive: absorbed); 0 for wave codecs."""


TRACES = tuple(f.name for f in dataclasses.fields(Traces))
"""Every trace's name, in :class:`Traces`' order."""


@dataclass(frozen=True, slots=True)
class PathReport:
    """What one path did in a run."""

    frames: int
    samples: int
    values_per_frame: int
    bytes_sent: int
    seconds: float
    energy_in_j: list[float]
    energy_out_j: list[float]
    min_margin_j: list[float]
    late: int
    lost: int
    held_samples: int
    enforced_samples: int
    playout_offset_ticks: int
    peak_frames_100ms: int = 0
    """The most frames sent in any 100 ms window: what a capped link must carry at worst."""
    raw_bytes: float = 0.0
    """mm: the bytes raw would have sent for these samples (its CR is in bytes); 0 otherwise."""

    @property
    def cr(self) -> float:
        """Measured compression ratio: samples over values sent (mm: raw's bytes over the bytes
        sent, headers included)."""
        if self.raw_bytes:
            return self.raw_bytes / self.bytes_sent if self.bytes_sent else math.inf
        sent = self.frames * self.values_per_frame
        return self.samples / sent if sent else math.inf

    @property
    def bitrate_bps(self) -> float:
        """Mean bit rate on the wire, headers included."""
        return self.bytes_sent * 8 / self.seconds


@dataclass(frozen=True, slots=True)
class SimRun:
    """A finished closed-loop run."""

    config: SimConfig
    traces: Traces
    command: PathReport
    reflection: PathReport

    @property
    def stable(self) -> bool:
        """Finite, inside the rig's workspace and under its peak force throughout."""
        t = self.traces
        return within_rig(
            (t.hsi_position_m, t.to_position_m), (t.hsi_force_n, t.to_force_n), PEAK_FORCE_N
        )

    @property
    def passive(self) -> bool:
        """Energy margins ≥ 0 at every tick on both paths (mm: the operator's tank ≥ 0 at every
        tick; no power variables cross its network)."""
        margins = min(self.command.min_margin_j + self.reflection.min_margin_j) >= 0.0
        return margins and float(self.traces.tank_j.min(initial=0.0)) >= 0.0


def path_report(
    sent: tuple[int, int, int],
    link: LinkStats,
    received: tuple[DecoderStats, int, int],
    sent_steps: list[int],
    energy_j: tuple[FloatArray, FloatArray],
    ts_s: float,
    seconds: float,
) -> PathReport:
    """One path's report, from either simulator: ``sent`` is (frames, samples, values per
    frame), ``received`` the receiver's (decoder stats, late frames, playout offset),
    ``energy_j`` the traces of E_in and E_out."""
    frames, samples, values_per_frame = sent
    stats, late, offset = received
    e_in, e_out = energy_j
    margin = e_in - e_out
    return PathReport(
        frames=frames,
        samples=samples,
        values_per_frame=values_per_frame,
        bytes_sent=link.bytes_sent,
        seconds=seconds,
        energy_in_j=[float(v) for v in e_in[-1]],
        energy_out_j=[float(v) for v in e_out[-1]],
        min_margin_j=[float(v) for v in margin.min(axis=0)],
        late=late,
        lost=link.lost + link.overflowed,
        held_samples=stats.samples_held,
        enforced_samples=stats.samples_enforced,
        playout_offset_ticks=offset,
        peak_frames_100ms=most_in_window(sent_steps, round(0.1 / ts_s)),
    )


def _report(path: SimPath, e_in: FloatArray, e_out: FloatArray, seconds: float) -> PathReport:
    stats = path.decoder.stats
    report = path_report(
        (path.frames_sent, path.encoder.samples_in, path.spec.values_per_frame),
        path.link_stats,
        (stats, stats.frames_late, path.offset_ticks),
        path.sent_steps,
        (e_in, e_out),
        path.ts_s,
        seconds,
    )
    raw = path.codec_path.raw_bytes(path.encoder.samples_in) if path.sized else None
    if raw is not None:  # a path judged by its byte ratio against raw (mm)
        report = dataclasses.replace(report, raw_bytes=raw)
    return report


def most_in_window(steps: list[int], window: int) -> int:
    """The most of the (sorted) ``steps`` that fall in any ``window`` consecutive steps."""
    if not steps:
        return 0
    array = np.asarray(steps, dtype=np.int64)
    ends = np.searchsorted(array, array + window, side="left")
    return int((ends - np.arange(array.size)).max())


def simulate(config: SimConfig, arrays: bool = False) -> SimRun:
    """Run the closed loop for ``config.seconds`` of virtual time, on the tick kernel (floats,
    as the endpoints run it), or with ``arrays`` on the array path that ``perceive``'s batches
    run (the same run to the bit, ``tests/sim/test_loop.py``; slower for one run)."""
    env = config.environment
    intent = make_intent(config.scenario, env.wall_m, config.dof, config.seed)
    b, ts = config.b_n_s_per_m, config.ts_s
    hsi: Any
    to: Any
    if arrays:
        hsi = HsiArm(b, ts, intent, config.arm)
        to = Teleoperator(b, ts, env, (config.dof,), config.teleoperator)
    else:
        hsi = TickHsiArm(b, ts, intent, config.arm)  # one run's (dof,): the tick's plants
        to = TickTeleoperator(b, ts, env, (config.dof,), config.teleoperator)
    kind = get_codec(config.codec).path
    hsi, to = SIM_SIDES[kind](config, hsi, to, config.dof, True)
    path = SimPath if arrays else TickSimPath
    command = path(config, seed=config.seed * 2 + 1)
    reflection = path(config, seed=config.seed * 2 + 2, path="reflection")
    traces = run_loop(config, hsi, to, command, reflection)
    return SimRun(
        config,
        traces,
        _report(command, traces.command_in_j, traces.command_out_j, config.seconds),
        _report(reflection, traces.reflection_in_j, traces.reflection_out_j, config.seconds),
    )


def within_rig(
    positions_m: tuple[FloatArray, ...], forces_n: tuple[FloatArray, ...], peak_force_n: float
) -> bool:
    """Every signal finite, every position inside the rig's workspace, every force within
    ``peak_force_n`` (``inf``: no actuator to exceed)."""
    signals = (*positions_m, *forces_n)
    if not all(np.all(np.isfinite(s)) for s in signals):
        return False
    in_workspace = max(float(np.abs(p).max()) for p in positions_m) <= WORKSPACE_M
    return bool(in_workspace and max(float(np.abs(f).max()) for f in forces_n) <= peak_force_n)


def connect(command: SimPath, reflection: SimPath) -> None:
    """The session as the daemons have it once the handshake completed at time 0: the
    operator's watchdog was fed by the answer; the teleoperator sends from its first command."""
    reflection.watchdog.feed(0)
    reflection.sending = False


class _Trace:
    """One trace as the loop takes it, a value a tick, copied as it is taken (a port or a
    ledger may update its own in place): a tick's floats extend a flat list; an array is
    written into its row of a trace allocated whole (the batch loop's channels)."""

    def __init__(self, ticks: int, channels: tuple[int, ...], floats: bool) -> None:
        self.shape = (ticks, *channels)
        self.floats: list[float] = []
        self.rows = None if floats else np.empty(self.shape)
        self.put: Callable[[Any], None] = self.floats.extend if floats else self._write
        self._next = 0

    def _write(self, value: Any) -> None:
        assert self.rows is not None
        self.rows[self._next] = value
        self._next += 1

    def array(self) -> FloatArray:
        """The whole trace, ``(ticks, *channels)``."""
        if self.rows is not None:
            return self.rows
        return np.array(self.floats, dtype=np.float64).reshape(self.shape)


def run_loop(config: SimConfig, hsi: Any, to: Any, command: SimPath, reflection: SimPath) -> Traces:
    """Step both plants and both paths for ``config.seconds``; the traces of every channel.

    The plants and paths may have any channel shape (``(dof,)``, or one channel per trial), as
    long as all four agree. ``hsi`` and ``to`` are wave ports (the plants, array or float, the
    device adapters) or, for mm, its two sides (:func:`hapnet.sim.sides.mm_sides`). On
    :class:`TickSimPath`\\ s the ports are stepped as the endpoints step them (a wave path's
    in floats); on array paths a float port is stepped through
    :class:`~hapnet.devices.waves.ArrayWaves`.
    """
    if not command.tick:
        hsi, to = array_port(hsi), array_port(to)  # this loop carries arrays of any shape
    ticks = round(config.seconds * config.fs_hz)
    channels = command.channels
    tick_ns = round(config.ts_s * 1e9)
    rows = {name: _Trace(ticks, channels, command.tick) for name in TRACES if name not in MM_TRACES}
    extra = {name: np.zeros((ticks, *channels)) for name in MM_TRACES}
    record = RECORDS[command.spec.path](channels)
    put = {name: trace.put for name, trace in rows.items()}
    hsi_x, hsi_v, hsi_f = put["hsi_position_m"], put["hsi_velocity_m_per_s"], put["hsi_force_n"]
    to_x, to_v, to_f = put["to_position_m"], put["to_velocity_m_per_s"], put["to_force_n"]
    to_c, put_g_l, put_g_r = put["to_command_m_per_s"], put["g_l"], put["g_r"]
    put_h_r, put_h_l = put["h_r"], put["h_l"]
    c_in, c_out = put["command_in_j"], put["command_out_j"]
    r_in, r_out = put["reflection_in_j"], put["reflection_out_j"]
    connect(command, reflection)
    session_tick: int | None = None
    for n in range(ticks):
        now_ns = n * tick_ns
        h_l = reflection.play(n, now_ns)
        g_r = command.play(n, now_ns)
        if session_tick is None and command.received:
            session_tick = n + config.session_lag_ticks
        if not reflection.sending and session_tick is not None and n >= session_tick:
            reflection.start_sending()
        record.before(hsi)
        g_l = hsi.safe_step() if reflection.safe else hsi.step(h_l)
        h_r = to.safe_step() if command.safe else to.step(g_r)
        command.send(now_ns, g_l)
        reflection.send(now_ns, h_r)
        record.after(n, extra, hsi, h_r)
        g_l, g_r, h_r, h_l = record.waves(g_l, g_r, h_r, h_l)
        hsi_x(hsi.position_m)
        hsi_v(hsi.velocity_m_per_s)
        hsi_f(hsi.force_n)
        to_x(to.position_m)
        to_v(to.velocity_m_per_s)
        to_f(to.force_n)
        to_c(to.command_m_per_s)
        put_g_l(g_l)
        put_g_r(g_r)
        put_h_r(h_r)
        put_h_l(h_l)
        c_in(command.encoder.energy_in_j)
        c_out(command.decoder.ledger.debit_j)
        r_in(reflection.encoder.energy_in_j)
        r_out(reflection.decoder.ledger.debit_j)
    traces = {name: trace.array() for name, trace in rows.items()}
    return Traces(**traces, **extra)
