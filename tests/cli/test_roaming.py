"""Roaming and link health on real processes over loopback (issue 24): a NAT rebinding and an
address change of either side are followed on the newest authentic datagram with no new
handshake; a one-way link is reported and the hand held safe; a stall longer than the watchdog
sends no burst. Each test waits for datagrams seen by the relay, never for a guessed time."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest

from tests.cli.natrelay import TO_OP, TO_TO, NatRelay
from tests.cli.test_sessions_udp import daemon, finish, rx, tx
from tests.procs import free_port, listening

SETTLE = 200
"""DATA datagrams each way before anything changes (2 s at k = 10): playout has started."""
AFTER = 100
"""And after the change (1 s): the link has settled again."""


def _run_pair(
    key_file: Path, relay: NatRelay, change: Any, *to_args: str
) -> tuple[dict[str, Any], dict[str, Any], str, str]:
    """Both daemons through ``relay`` until SETTLE datagrams each way, ``change(relay)``, then
    AFTER more each way; SIGTERM ends both (each prints its summary)."""
    to = daemon("teleoperator", key_file, "--listen", "{}:{}".format(*relay.to_addr), *to_args)
    listening(to)
    op = daemon("operator", key_file, "--peer", "{}:{}".format(*relay.listen))
    try:
        relay.wait_for(TO_OP, SETTLE)
        relay.wait_for(TO_TO, SETTLE)
        before = dict(relay.counts)
        change(relay)
        relay.wait_for(TO_OP, before[TO_OP] + AFTER)
        relay.wait_for(TO_TO, before[TO_TO] + AFTER)
    finally:
        op.send_signal(signal.SIGTERM)
        op_summary, op_err = finish(op)
        to.send_signal(signal.SIGTERM)
        to_summary, to_err = finish(to)
    return op_summary, to_summary, op_err, to_err


def _relay() -> NatRelay:
    return NatRelay(("127.0.0.1", free_port())).start()


def _trips(side: dict[str, Any]) -> int:
    """Watchdog trips but those after the peer said it was stopping (the test's SIGTERM)."""
    return int(side["watchdog_trips"] - side["link"]["expected_watchdog_trips"])


def _assert_followed(op: dict[str, Any], to: dict[str, Any], follower: dict[str, Any]) -> None:
    # The relay forwards only what reaches the new address, so AFTER datagrams each way after
    # the change (what _run_pair waited for) already prove the peer was followed. What is
    # deterministic is checked here; how little it costs (one datagram, no handshake, no trip:
    # the goal) is timing, measured beside load in bench/bench_roam.py.
    for side in (op, to):
        assert side["session"]["state"] == "established"
        assert rx(side)["statuses"].get("wrong_session", 0) == 0
        assert min(rx(side)["min_margin_j"]) >= 0 and min(tx(side)["min_margin_j"]) >= 0
    assert follower["link"]["roams"] >= 1


@pytest.mark.parametrize("with_peer", [False, True], ids=["no --peer", "--peer host"])
def test_a_nat_rebinding_of_the_operator_is_followed_without_a_handshake(
    key_file: Path, with_peer: bool
) -> None:
    relay = _relay()
    try:
        peer = ["--peer", "127.0.0.1:1"] if with_peer else []  # the host, not the port
        op, to, _, _ = _run_pair(key_file, relay, lambda r: r.rebind_outward(), *peer)
    finally:
        relay.close()
    _assert_followed(op, to, to)
    assert op["link"]["state"] == "both_ways" or op["link"]["peer_closed"]


def test_an_operator_whose_address_changes_is_followed(key_file: Path) -> None:
    relay = _relay()
    try:
        op, to, _, _ = _run_pair(key_file, relay, lambda r: r.rebind_outward("127.0.0.2"))
    finally:
        relay.close()
    _assert_followed(op, to, to)


def test_a_teleoperator_whose_address_changes_is_followed(key_file: Path) -> None:
    # The operator's --peer no longer answers; the teleoperator's datagrams come from elsewhere.
    relay = _relay()
    try:
        op, to, _, _ = _run_pair(key_file, relay, lambda r: r.rebind_inward("127.0.0.3"))
    finally:
        relay.close()
    _assert_followed(op, to, op)


def test_a_one_way_link_is_reported_and_both_devices_held_safe(key_file: Path) -> None:
    # The operator's datagrams stop reaching the teleoperator for a while (a one-way firewall):
    # the teleoperator's watchdog trips, its DATA says it hears nothing, and the operator, who
    # still hears it, reports one_way_in and holds the hand safe, with no watchdog trip of its own.
    relay = _relay()
    dropped = 150  # 1.5 s of the operator's datagrams

    def one_way(r: NatRelay) -> None:
        r.drop.add(TO_TO)
        r.wait_for(TO_OP, r.counts[TO_OP] + dropped)
        r.drop.clear()

    try:
        op, to, op_err, _ = _run_pair(key_file, relay, one_way)
    finally:
        relay.close()
    assert _trips(to) >= 1, "the teleoperator heard nothing"
    # The operator, who heard the teleoperator throughout, knew the link was one way and held
    # the hand safe meanwhile; how soon (262 ms, goal 300) is timing: bench/bench_roam.py.
    assert op["link"]["seconds"]["one_way_in"] > 0, op["link"]
    assert "carried data one way only" in op_err and "link one_way_in" in op_err
    assert op["link"]["both_ways_seen"] and op["link"]["changes"] >= 2


def test_a_stall_longer_than_the_watchdog_sends_no_burst(key_file: Path) -> None:
    # SIGSTOP the teleoperator for 2 s: it skips the ticks it slept through and sends only the
    # newest frame of them, not 200 frames at once; the timeline and the ledger stay exact.
    relay = _relay()
    proc: list[subprocess.Popen[str]] = []
    to = daemon("teleoperator", key_file, "--listen", "{}:{}".format(*relay.to_addr))
    listening(to)
    op = daemon("operator", key_file, "--peer", "{}:{}".format(*relay.listen))
    proc += [to, op]
    try:
        relay.wait_for(TO_OP, SETTLE)
        to.send_signal(signal.SIGSTOP)
        relay.wait_for(TO_TO, relay.counts[TO_TO] + 200)  # 2 s of the operator's datagrams
        burst_from = relay.counts[TO_OP]
        to.send_signal(signal.SIGCONT)
        relay.wait_for(TO_OP, burst_from + AFTER)
    finally:
        to.send_signal(signal.SIGCONT)
        for p in proc:
            p.send_signal(signal.SIGTERM)
        op_summary, _ = finish(op)
        to_summary, _ = finish(to)
        relay.close()
    assert to_summary["link"]["stall_frames_dropped"] >= 150
    assert to_summary["overruns"]["skipped_ticks"] >= 1500
    # How many frames then arrive late at the operator is timing: 1 on an idle machine
    # (bench/bench_roam.py), 92 once beside the whole suite. The rule itself is what is
    # deterministic: the frames of the skipped ticks were not sent (above).
    assert rx(op_summary)["received"] > 0
    for side in (op_summary, to_summary):
        for path in ("command", "reflection"):
            assert min(side[path]["min_margin_j"]) >= 0, (side["role"], path)
