"""What an attacker who captured a live operator's traffic holds: authentic HELLOs (shared by the
flood tests and ``bench/bench_flood.py``)."""

from __future__ import annotations

import os
import time

from hapnet.session import Session
from hapnet.wire import VERSION, LinkParams

DAEMON_PARAMS = LinkParams(VERSION, 2, 10, 1, 40.0, 1000.0)
"""The daemons' defaults: eDS (wire id 2), k = 10, 1 DoF, b = 40 N·s/m, 1 kHz."""


def captured_hellos(key: bytes, count: int, age_s: float = 30.0) -> list[bytes]:
    """``count`` distinct authentic HELLOs of a link with the daemons' defaults, stamped
    ``age_s`` ago (30 s: inside the responder's 2-minute window, so each is new to it)."""
    wall = time.time_ns() - time.monotonic_ns() - round(age_s * 1e9)
    hellos = []
    for _ in range(count):
        op = Session(
            "operator", DAEMON_PARAMS, key, os.urandom, peer=("127.0.0.1", 9), wall_offset_ns=wall
        )
        op.poll(time.monotonic_ns())
        hellos.append(op.outbox[0][0])
    return hellos
