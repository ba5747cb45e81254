"""Two pure endpoints with simulated plants over two simulated links, on a virtual clock."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hapnet.endpoint import Endpoint, EndpointConfig
from hapnet.plant import HsiArm, Teleoperator, environment, make_intent
from hapnet.sim.link import Link, LinkConfig

KEY = bytes(range(32))
MS = 1_000_000
OP_ADDR = ("10.0.0.1", 47100)
"""Opaque addresses: the pure endpoints never resolve or contact them."""
TO_ADDR = ("10.0.0.2", 47100)


def entropy(seed: int) -> Callable[[int], bytes]:
    """Deterministic 'randomness' for reproducible handshakes (never for real keys)."""
    rng = random.Random(seed)
    return lambda n: rng.randbytes(n)


@dataclass
class Pair:
    """Operator and teleoperator with their devices and links."""

    op: Endpoint
    to: Endpoint
    hsi: HsiArm
    robot: Teleoperator
    to_link: Link[bytes]
    """operator → teleoperator (command path)"""
    op_link: Link[bytes]
    """teleoperator → operator (reflection path)"""
    op_wave_in: list[np.ndarray] = field(default_factory=list)
    to_wave_in: list[np.ndarray] = field(default_factory=list)
    command_margin: list[np.ndarray] = field(default_factory=list)
    """Operator's E_in minus teleoperator's E_out, every tick (true passivity margin)."""
    reflection_margin: list[np.ndarray] = field(default_factory=list)
    op_sent_after_tick: list[int] = field(default_factory=list)
    to_sent_after_tick: list[int] = field(default_factory=list)


def make_pair(
    codec: str = "eds",
    k: int = 10,
    link: LinkConfig | None = None,
    seed: int = 0,
    env: str = "medium",
    margin_ms: float = 5.0,
    watchdog_ms: float = 250.0,
) -> Pair:
    link = link or LinkConfig(delay_ns=2 * MS)

    def config(role: str) -> EndpointConfig:
        return EndpointConfig(
            role=role, codec=codec, k=k, margin_ms=margin_ms, watchdog_ms=watchdog_ms
        )

    e = environment(env)
    return Pair(
        Endpoint(config("operator"), KEY, entropy(2 * seed), peer=TO_ADDR),
        Endpoint(config("teleoperator"), KEY, entropy(2 * seed + 1)),
        HsiArm(40.0, 1e-3, make_intent("probe", e.wall_m, 1, seed)),
        Teleoperator(40.0, 1e-3, e, (1,)),
        Link(link, seed=2 * seed + 1),
        Link(link, seed=2 * seed + 2),
    )


def run_pair(
    pair: Pair,
    ticks: int,
    start_tick: int = 0,
    tamper: Callable[[int, Pair], None] | None = None,
    cut: Callable[[int], bool] = lambda n: False,
) -> Pair:
    """Run ``ticks`` ticks; ``tamper(n, pair)`` may inject datagrams; ``cut(n)`` drops sends."""
    for n in range(start_tick, start_tick + ticks):
        now = n * MS
        for data in pair.to_link.deliver(now):
            pair.to.receive_datagram(data, now, OP_ADDR)
        for data in pair.op_link.deliver(now):
            pair.op.receive_datagram(data, now, TO_ADDR)
        if tamper is not None:
            tamper(n, pair)
        pair.op_wave_in.append(pair.op.tick(now, pair.hsi).copy())
        pair.to_wave_in.append(pair.to.tick(now, pair.robot).copy())
        for data, _ in pair.op.datagrams_to_send():
            if not cut(n):
                pair.to_link.send(now, data, len(data) + 28)
        for data, _ in pair.to.datagrams_to_send():
            if not cut(n):
                pair.op_link.send(now, data, len(data) + 28)
        pair.command_margin.append(
            pair.op.encoder.energy_in_j - pair.to.jitter.decoder.ledger.debit_j
        )
        pair.reflection_margin.append(
            pair.to.encoder.energy_in_j - pair.op.jitter.decoder.ledger.debit_j
        )
        pair.op_sent_after_tick.append(pair.op.tx.datagrams)
        pair.to_sent_after_tick.append(pair.to.tx.datagrams)
    return pair
