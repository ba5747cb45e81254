"""The shell without subprocesses: a send never fails a tick, internal errors are one line,
host names are resolved once and refused by the flag's name."""

from __future__ import annotations

import asyncio
import errno
import socket
from typing import Any

import pytest

from hapnet.aio.run import _exception_handler
from hapnet.aio.service import ResolveError, Service, resolve
from hapnet.results import to_json
from hapnet.sim.faithful import make_pair


class FailingSocket:
    """A datagram socket whose sends fail as a real one can."""

    def __init__(self) -> None:
        self.sent = 0
        self.errors = [
            OSError(errno.ENETUNREACH, "Network is unreachable"),
            OSError(errno.EPERM, "Operation not permitted"),
            ValueError("an address of the wrong family"),
        ]

    def sendto(self, data: bytes, addr: Any) -> None:
        self.sent += 1
        raise self.errors[(self.sent - 1) % len(self.errors)]

    def fileno(self) -> int:
        return -1  # as a closed socket: no drop count to read

    def close(self) -> None:
        pass


def test_send_errors_are_counted_by_errno_and_never_fail_a_tick(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import time

    clock = [0]
    monkeypatch.setattr(time, "monotonic_ns", lambda: clock[0])  # the shell's clock, virtual
    pair = make_pair("raw", 1)
    service = Service(pair.op, pair.hsi, ("127.0.0.1", 0), ticks_limit=800)
    service.sock = FailingSocket()  # type: ignore[assignment]
    for n in range(800):  # HELLOs at 0, 250, 500 and 750 ms: every one of them fails
        clock[0] = n * 1_000_000
        service.tick(clock[0])  # raises nothing
    assert dict(pair.op.socket_errors) == {"ENETUNREACH": 2, "EPERM": 1, "ValueError": 1}
    summary = to_json(service.summary())
    assert summary["socket_errors"] == pair.op.session.hellos_sent == 4
    assert summary["socket_errors_by_errno"] == dict(pair.op.socket_errors)
    assert summary["ticks"] == 800 and service.done
    assert repr(service).startswith("<hapnet.aio.service.Service object"), "no field repr"


def test_an_internal_error_is_one_short_line_and_the_rest_are_counted(
    capsys: pytest.CaptureFixture[str],
) -> None:
    counts = [0]
    handle = _exception_handler(counts)
    loop = asyncio.new_event_loop()
    try:
        for _ in range(10):
            handle(loop, {"message": "Exception in callback", "exception": KeyError("x" * 5)})
    finally:
        loop.close()
    lines = capsys.readouterr().err.splitlines()
    assert counts[0] == 10
    assert lines[:3] == ["hapnet: internal error: KeyError: 'xxxxx'"] * 3
    assert lines[3] == "hapnet: further internal errors are counted only" and len(lines) == 4


def test_resolve_names_the_flag_and_never_needs_dns_for_addresses() -> None:
    assert resolve("--peer", "127.0.0.1", 47100) == (socket.AF_INET, ("127.0.0.1", 47100))
    with pytest.raises(ResolveError, match=r"^--peer \[::1\]:47100: cannot resolve '::1'"):
        resolve("--peer", "::1", 47100, family=socket.AF_INET)  # an IPv6 peer, an IPv4 socket


def test_a_device_fault_is_an_event_a_log_record_and_a_summary_count() -> None:
    import numpy as np

    from hapnet.devices.port import OperatorPort, PortLimits
    from hapnet.record.topics import Recorder

    class Unplugged:
        def measure(self) -> Any:
            raise OSError("USB unplugged")

        def actuate(self, force: Any) -> None:
            pass

    pair = make_pair("eds", 10)
    port = OperatorPort(Unplugged(), 40.0, 1, PortLimits(), lambda: 0, ts_s=1e-3)
    service = Service(pair.op, port, ("127.0.0.1", 0))
    service.recorder = Recorder(pair.op)
    for n in range(5):
        service.tick(n * 1_000_000)
    assert service.event_counts["DeviceFaulted"] == 1, "one episode, one event"
    records = [r for r in service._pending if r[0] == "/hapnet/events"]
    assert any(
        r[2]["kind"] == "DeviceFaulted" and "USB unplugged" in r[2]["reason"] for r in records
    )
    device = to_json(service.summary())["device"]
    assert device["faults"]["exception"] == 5 and np.isfinite(device["clipped_ticks"])
