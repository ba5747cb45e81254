"""A pure endpoint pair with a recorder on each side, the way the shell drives them (no I/O)."""

from __future__ import annotations

import base64
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hapnet.endpoint import Endpoint
from hapnet.record.records import Record
from hapnet.record.topics import Recorder
from hapnet.sim.faithful import MS, OP_ADDR, TO_ADDR, Pair
from hapnet.sim.link import Link

CLOCK_OFFSET_NS = 1_700_000_000 * 10**9


@dataclass
class Side:
    """One side's records and what really happened there."""

    endpoint: Endpoint
    recorder: Recorder
    link: Link[bytes]
    """Where this side's datagrams go."""
    records: list[Record] = field(default_factory=list)
    received: list[tuple[bytes, str]] = field(default_factory=list)
    """Every datagram handed to receive_datagram, with the status it returned."""
    sent: list[bytes] = field(default_factory=list)

    def topic(self, name: str) -> list[dict]:  # type: ignore[type-arg]
        return [message for topic, _, message in self.records if topic == name]

    def times(self, name: str) -> list[int]:
        return [t for topic, t, _ in self.records if topic == name]


def _drain(side: Side, now: int) -> None:
    while (event := side.endpoint.next_event()) is not None:
        if (record := side.recorder.event(event, now)) is not None:
            side.records.append(record)


def _receive(side: Side, data: bytes, now: int) -> None:
    source = TO_ADDR if side.endpoint.config.role == "operator" else OP_ADDR
    receipt = side.endpoint.receive_datagram(data, now, source)
    side.received.append((data, receipt.status))
    if (record := side.recorder.received(data, receipt, now)) is not None:
        side.records.append(record)
    side.records.extend(side.recorder.handshakes(now))
    for out, _ in side.endpoint.datagrams_to_send():  # a RESPONSE goes straight back
        side.sent.append(out)
        side.link.send(now, out, len(out) + 28)
    _drain(side, now)


def run_logged(
    pair: Pair,
    ticks: int,
    inject: Callable[[int], list[bytes]] = lambda n: [],
) -> tuple[Side, Side]:
    """Run ``ticks`` ticks; ``inject(n)`` gives extra datagrams for the teleoperator at tick n."""
    op = Side(pair.op, Recorder(pair.op, CLOCK_OFFSET_NS), pair.to_link)
    to = Side(pair.to, Recorder(pair.to, CLOCK_OFFSET_NS), pair.op_link)
    op.records.append(op.recorder.config({"role": "operator", "k": pair.op.config.k}, 0))
    to.records.append(to.recorder.config({"role": "teleoperator", "k": pair.to.config.k}, 0))
    for n in range(ticks):
        now = n * MS
        for data in pair.to_link.deliver(now):
            _receive(to, data, now)
        for data in inject(n):
            _receive(to, data, now)
        for data in pair.op_link.deliver(now):
            _receive(op, data, now)
        for side, device in ((op, pair.hsi), (to, pair.robot)):
            result = side.endpoint.tick(now, device)
            for data, _ in side.endpoint.datagrams_to_send():
                side.sent.append(data)
                side.link.send(now, data, len(data) + 28)
            _drain(side, now)
            side.records.extend(side.recorder.handshakes(now))
            if (counted := side.recorder.counted(now)) is not None:
                side.records.append(counted)
            side.records.extend(side.recorder.ticked(now, 7_000, device, result))
    return op, to


def decoded(message: dict) -> bytes:  # type: ignore[type-arg]
    return base64.b64decode(message["datagram"])


def column(messages: list[dict], name: str) -> np.ndarray:  # type: ignore[type-arg]
    return np.array([m[name] for m in messages], dtype=np.float64)
