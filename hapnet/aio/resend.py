"""``hapnet replay --send``: send logged datagrams again, with their original spacing."""

from __future__ import annotations

import socket
import time
from collections.abc import Sequence

Address = tuple[str, int]


def resend(
    datagrams: Sequence[bytes], times_ns: Sequence[int], target: Address, speed: float = 1.0
) -> dict[str, float | int]:
    """Send each datagram at its logged time relative to the first (divided by ``speed``).

    Deadlines are absolute, so the run keeps the original rate however long a send takes; returns
    the count sent and how late the sends were against their deadlines (µs).
    """
    family = socket.getaddrinfo(target[0], target[1], type=socket.SOCK_DGRAM)[0][0]
    lateness_us: list[float] = []
    with socket.socket(family, socket.SOCK_DGRAM) as sock:
        start = time.monotonic_ns()
        base = times_ns[0] if times_ns else 0
        for data, at_ns in zip(datagrams, times_ns, strict=True):
            deadline = start + round((at_ns - base) / speed)
            wait = deadline - time.monotonic_ns()
            if wait > 0:
                time.sleep(wait / 1e9)
            lateness_us.append((time.monotonic_ns() - deadline) / 1e3)
            sock.sendto(data, target)
    lateness_us.sort()
    return {
        "sent": len(lateness_us),
        "lateness_us_p50": lateness_us[len(lateness_us) // 2] if lateness_us else 0.0,
        "lateness_us_max": lateness_us[-1] if lateness_us else 0.0,
    }
