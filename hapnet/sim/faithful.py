"""The faithful simulator: two real :class:`~hapnet.endpoint.Endpoint`\\ s on a virtual clock.

Everything a daemon runs except its sockets and its clock: the session layer (Noise handshake,
AEAD, replay window), the wire format, the receive core, the watchdog. The two sides exchange
sealed datagrams over two seeded :class:`~hapnet.sim.link.Link`\\ s, one per direction, with the
datagrams' real sizes (IPv4 and UDP headers included). ``hapnet simulate --faithful`` runs it; the
default simulator (:mod:`hapnet.sim.loop`) runs the same receive core on frames, without the
session and the wire, and ``tests/sim/test_faithful.py`` holds the two equal: the same waves to the
bit on an ideal link, the same statuses when it jitters and loses.

For :func:`simulate_faithful` the handshake completes at time 0, before the first tick (a driver's
choice; the fast simulator models a session in the same state). :func:`make_pair` and
:func:`run_pair` leave it to the ticks, as the daemons do, for the tests of the session itself.

Where the two differ: a round trip longer than the watchdog (250 ms by default) makes the
operator ask for a new session before the first reflection frame, which the fast simulator does
not model; a bandwidth cap sees real sizes here and the worst-case sizes of
:func:`hapnet.sim.loop.datagram_bytes` there.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hapnet.core.codecs import get_codec
from hapnet.core.energy import FloatArray
from hapnet.core.receive import WAVE_FILTER_HZ
from hapnet.endpoint import Endpoint, EndpointConfig, TickResult
from hapnet.plant import environment, make_intent
from hapnet.plant.tick import TickHsiArm, TickTeleoperator
from hapnet.sim.link import Link, LinkConfig
from hapnet.sim.loop import PathReport, SimConfig, SimRun, Traces, path_report
from hapnet.sim.sides import MM_TRACES, RECORDS, SIM_SIDES
from hapnet.wire import UDP_IP_HEADER_BYTES

KEY = bytes(range(32))
"""The pre-shared key of a simulated link (never a real one: it is public)."""
MS = 1_000_000
OP_ADDR = ("10.0.0.1", 47100)
"""Opaque addresses: the pure endpoints never resolve or contact them."""
TO_ADDR = ("10.0.0.2", 47100)


def entropy(seed: int) -> Callable[[int], bytes]:
    """Deterministic 'randomness' for reproducible handshakes (never for real keys)."""
    rng = np.random.default_rng(seed)
    return lambda n: rng.bytes(n)


@dataclass
class Pair:
    """Operator and teleoperator with their devices and links."""

    op: Endpoint
    to: Endpoint
    hsi: Any
    """The operator's device: the HSI as a wave port, or mm's operator side."""
    robot: Any
    to_link: Link[bytes]
    """operator → teleoperator (command path)"""
    op_link: Link[bytes]
    """teleoperator → operator (reflection path)"""
    op_wave_in: list[FloatArray] = field(default_factory=list)
    to_wave_in: list[FloatArray] = field(default_factory=list)
    command_margin: list[FloatArray] = field(default_factory=list)
    """Operator's E_in minus teleoperator's E_out, every tick (true passivity margin)."""
    reflection_margin: list[FloatArray] = field(default_factory=list)
    op_sent_after_tick: list[int] = field(default_factory=list)
    to_sent_after_tick: list[int] = field(default_factory=list)
    op_last: TickResult | None = None
    """What the operator's last tick did."""
    to_last: TickResult | None = None


def endpoint_config(config: SimConfig, role: str) -> EndpointConfig:
    """The daemon configuration of one side of ``config``'s run."""
    return EndpointConfig(
        role=role,
        codec=config.codec,
        k=config.k,
        dof=config.dof,
        b_n_s_per_m=config.b_n_s_per_m,
        fs_hz=config.fs_hz,
        margin_ms=config.playout_margin_ms,
        watchdog_ms=config.watchdog_ms,
        warmup_ms=config.warmup_ns / 1e6,
        wave_filter_hz=config.wave_filter_hz,
        policy=config.policy,
    )


def pair_for(config: SimConfig) -> Pair:
    """Both sides of ``config``'s run, with its plants and links (the fast simulator's seeds)."""
    env = config.environment
    intent = make_intent(config.scenario, env.wall_m, config.dof, config.seed)
    link = config.link()
    # One tick of transport on top of the network's own delay, as in the fast simulator.
    transport = dataclasses.replace(link, delay_ns=link.delay_ns + round(config.ts_s * 1e9))
    hsi: Any = TickHsiArm(config.b_n_s_per_m, config.ts_s, intent, config.arm)
    robot: Any = TickTeleoperator(
        config.b_n_s_per_m, config.ts_s, env, (config.dof,), config.teleoperator
    )
    hsi, robot = SIM_SIDES[get_codec(config.codec).path](config, hsi, robot, config.dof, True)
    return Pair(
        Endpoint(endpoint_config(config, "operator"), KEY, entropy(2 * config.seed), TO_ADDR),
        Endpoint(endpoint_config(config, "teleoperator"), KEY, entropy(2 * config.seed + 1)),
        hsi,
        robot,
        Link(transport, seed=config.seed * 2 + 1),
        Link(transport, seed=config.seed * 2 + 2),
    )


def make_pair(
    codec: str = "eds",
    k: int = 10,
    link: LinkConfig | None = None,
    seed: int = 0,
    env: str = "medium",
    margin_ms: float = 5.0,
    watchdog_ms: float = 250.0,
    wave_filter_hz: float = WAVE_FILTER_HZ,
) -> Pair:
    """A pair on ``link`` (2 ms of delay by default) with the daemons' defaults."""
    link = link or LinkConfig(delay_ns=2 * MS)

    def config(role: str) -> EndpointConfig:
        return EndpointConfig(
            role=role,
            codec=codec,
            k=k,
            margin_ms=margin_ms,
            watchdog_ms=watchdog_ms,
            wave_filter_hz=wave_filter_hz,
        )

    e = environment(env)
    return Pair(
        Endpoint(config("operator"), KEY, entropy(2 * seed), peer=TO_ADDR),
        Endpoint(config("teleoperator"), KEY, entropy(2 * seed + 1)),
        TickHsiArm(40.0, 1e-3, make_intent("probe", e.wall_m, 1, seed)),
        TickTeleoperator(40.0, 1e-3, e, (1,)),
        Link(link, seed=2 * seed + 1),
        Link(link, seed=2 * seed + 2),
    )


def handshake(pair: Pair, now_ns: int = 0) -> None:
    """Complete the handshake at ``now_ns``, before the first tick, outside the links: the
    operator is then established and the teleoperator holds the pending session its first
    DATA will open."""
    pair.op.poll(now_ns)
    pair.to.start_clock(now_ns)
    for data, _ in pair.op.datagrams_to_send():
        pair.to.receive_datagram(data, now_ns, OP_ADDR)
    for data, _ in pair.to.datagrams_to_send():
        pair.op.receive_datagram(data, now_ns, TO_ADDR)


def run_pair(
    pair: Pair,
    ticks: int,
    start_tick: int = 0,
    tamper: Callable[[int, Pair], None] | None = None,
    cut: Callable[[int], bool] = lambda n: False,
    tick_ns: int = MS,
    on_tick: Callable[[int, Pair], None] | None = None,
) -> Pair:
    """Run ``ticks`` ticks; ``tamper(n, pair)`` may inject datagrams; ``cut(n)`` drops sends;
    ``on_tick(n, pair)`` observes each finished tick."""
    for n in range(start_tick, start_tick + ticks):
        now = n * tick_ns
        for data in pair.to_link.deliver(now):
            pair.to.receive_datagram(data, now, OP_ADDR)
        for data in pair.op_link.deliver(now):
            pair.op.receive_datagram(data, now, TO_ADDR)
        if tamper is not None:
            tamper(n, pair)
        pair.op_last = pair.op.tick(now, pair.hsi)
        pair.to_last = pair.to.tick(now, pair.robot)
        pair.op_wave_in.append(np.array(pair.op_last.wave_in))
        pair.to_wave_in.append(np.array(pair.to_last.wave_in))
        for data, _ in pair.op.datagrams_to_send():
            if not cut(n):
                pair.to_link.send(now, data, len(data) + UDP_IP_HEADER_BYTES)
        for data, _ in pair.to.datagrams_to_send():
            if not cut(n):
                pair.op_link.send(now, data, len(data) + UDP_IP_HEADER_BYTES)
        pair.command_margin.append(pair.op.tx_energy_in_j - pair.to.rx_energy_out_j)
        pair.reflection_margin.append(pair.to.tx_energy_in_j - pair.op.rx_energy_out_j)
        pair.op_sent_after_tick.append(pair.op.tx.datagrams)
        pair.to_sent_after_tick.append(pair.to.tx.datagrams)
        if on_tick is not None:
            on_tick(n, pair)
    return pair


def _path_report(
    sender: Endpoint,
    receiver: Endpoint,
    link: Link[bytes],
    sent_ticks: list[int],
    e_in: FloatArray,
    e_out: FloatArray,
    seconds: float,
) -> PathReport:
    report = path_report(
        (sender.tx.datagrams, sender.tx_samples, sender.spec.values_per_frame),
        link.stats,
        (receiver.rx_decoder_stats, receiver.statuses["late"], receiver.playout_offset_ticks or 0),
        sent_ticks,
        (e_in, e_out),
        sender.ts_s,
        seconds,
    )
    raw = sender.tx_codec.raw_bytes(sender.tx_samples)
    if raw is not None:  # a path judged by its byte ratio against raw (mm), as the fast one is
        report = dataclasses.replace(report, raw_bytes=raw)
    return report


def simulate_faithful(config: SimConfig) -> SimRun:
    """Run ``config`` through two real endpoints, the session and the wire included."""
    pair = pair_for(config)
    ticks = round(config.seconds * config.fs_hz)
    tick_ns = round(config.ts_s * 1e9)
    shape = (ticks, config.dof)
    rec = {name: np.empty(shape) for name in Traces.__dataclass_fields__}
    for name in MM_TRACES:
        rec[name] = np.zeros(shape)
    by_kind = RECORDS[get_codec(config.codec).path](shape[1:])  # what its path kind adds
    sent: dict[str, list[int]] = {"op": [], "to": []}
    handshake(pair)

    def record(n: int, p: Pair) -> None:
        rec["hsi_position_m"][n] = p.hsi.position_m
        rec["hsi_velocity_m_per_s"][n] = p.hsi.velocity_m_per_s
        rec["hsi_force_n"][n] = p.hsi.force_n
        rec["to_position_m"][n] = p.robot.position_m
        rec["to_velocity_m_per_s"][n] = p.robot.velocity_m_per_s
        rec["to_force_n"][n] = p.robot.force_n
        rec["to_command_m_per_s"][n] = p.robot.command_m_per_s
        assert p.op_last is not None and p.to_last is not None
        by_kind.after(n, rec, p.hsi, p.to_last.wave_out)
        waves = by_kind.waves(
            p.op_last.wave_out, p.to_last.wave_in, p.to_last.wave_out, p.op_last.wave_in
        )
        rec["g_l"][n], rec["g_r"][n], rec["h_r"][n], rec["h_l"][n] = waves
        rec["command_in_j"][n] = p.op.tx_energy_in_j
        rec["command_out_j"][n] = p.to.rx_energy_out_j
        rec["reflection_in_j"][n] = p.to.tx_energy_in_j
        rec["reflection_out_j"][n] = p.op.rx_energy_out_j
        for side, ep, last in (("op", p.op, p.op_last), ("to", p.to, p.to_last)):
            # The encoder step of each frame, as the fast simulator counts it: frames are sent
            # in the tick whose sample completes them.
            sent[side].extend([ep.tx_samples] * len(last.sent))
        by_kind.before(p.hsi)  # the operator as the next tick starts

    run_pair(pair, ticks, tick_ns=tick_ns, on_tick=record)
    traces = Traces(**rec)
    return SimRun(
        config,
        traces,
        _path_report(
            pair.op,
            pair.to,
            pair.to_link,
            sent["op"],
            traces.command_in_j,
            traces.command_out_j,
            config.seconds,
        ),
        _path_report(
            pair.to,
            pair.op,
            pair.op_link,
            sent["to"],
            traces.reflection_in_j,
            traces.reflection_out_j,
            config.seconds,
        ),
    )
