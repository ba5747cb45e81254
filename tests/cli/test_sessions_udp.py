"""The session layer on real loopback UDP, real processes: each finding of the session review is a
test (host names, reflections, old runs' datagrams, a learnt-peer hijack, a 2^40 jump,
mismatches, restarts, bind errors, replay --send in a fresh session)."""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from hapnet.cli.main import main

from hapnet.keys import load_key_file
from hapnet.record.reader import read_log
from hapnet.wire import MessageType
from tests.captures import captured_hellos
from tests.procs import EXE, free_port, listening, wait_for_line
from tests.results import assert_sessions_follow_stalls, load_result, summary_path

Addr = tuple[str, int]


def daemon(role: str, key_file: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [EXE, role, "--key-file", str(key_file), "--json", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def finish(proc: subprocess.Popen[str], rc: int = 0) -> tuple[dict[str, Any], str]:
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == rc, err
    assert "Traceback" not in err and "Service(" not in err, err
    return load_result(out), err


def rx(summary: dict[str, Any]) -> dict[str, Any]:
    return summary_path(summary, "rx")


def tx(summary: dict[str, Any]) -> dict[str, Any]:
    return summary_path(summary, "tx")


def assert_healthy(operator: dict[str, Any], teleoperator: dict[str, Any]) -> None:
    """Both sides of a run carried data, passive on every path, in one session (or one more
    per silence a busy machine made the operator's watchdog see: the session rule)."""
    assert_sessions_follow_stalls(operator, teleoperator)
    for summary in (operator, teleoperator):
        assert rx(summary)["received"] > 0
        assert min(tx(summary)["min_margin_j"]) >= 0 and min(rx(summary)["min_margin_j"]) >= 0


@dataclass
class Relay:
    """A man in the middle on loopback: forwards both ways, and lets the test tamper.

    ``tamper(data, direction, relay)`` runs on every datagram before it is forwarded; it may send
    extra datagrams with :meth:`inject`. ``seen`` keeps every datagram that passed.
    """

    op_side: socket.socket = field(init=False)
    to_side: socket.socket = field(init=False)
    to_addr: Addr | None = None
    op_addr: Addr | None = None
    tamper: Callable[[bytes, str, Relay], None] | None = None
    seen: list[tuple[bytes, str]] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)

    def __post_init__(self) -> None:
        self.op_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.op_side.bind(("127.0.0.1", 0))
        self.to_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.to_side.bind(("127.0.0.1", 0))
        self.thread = threading.Thread(target=self._run, daemon=True)

    @property
    def listen(self) -> Addr:
        """Where the operator sends (its --peer)."""
        host, port = self.op_side.getsockname()
        return str(host), int(port)

    def start(self) -> None:
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.op_side.close()
        self.to_side.close()

    def inject(self, data: bytes, direction: str) -> None:
        """Send ``data`` on towards the operator (``to_op``) or the teleoperator (``to_to``)."""
        with_socket = self.to_side if direction == "to_to" else self.op_side
        target = self.to_addr if direction == "to_to" else self.op_addr
        if target is not None:
            with_socket.sendto(data, target)

    def _run(self) -> None:
        deadline = time.monotonic() + 60  # bounded, whatever the test does
        while not self.stop.is_set() and time.monotonic() < deadline:
            ready, _, _ = select.select([self.op_side, self.to_side], [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(2048)
                except OSError:
                    continue
                direction = "to_to" if sock is self.op_side else "to_op"
                if direction == "to_to":
                    self.op_addr = (str(addr[0]), int(addr[1]))
                self.seen.append((data, direction))
                if self.tamper is not None:
                    self.tamper(data, direction, self)
                self.inject(data, direction)


def relayed_pair(
    key_file: Path, relay: Relay, seconds: float = 3.0, *extra: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    to_port = free_port()
    relay.to_addr = ("127.0.0.1", to_port)
    relay.start()
    # The teleoperator runs until the operator has finished (a busy machine may start the
    # operator's process late): SIGTERM then ends it with its summary.
    to = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{to_port}", *extra)
    listening(to)
    op = daemon("operator", key_file, "--peer", "{}:{}".format(*relay.listen),
                "--seconds", str(seconds), *extra)  # fmt: skip
    try:
        op_summary, _ = finish(op)
        to.send_signal(signal.SIGTERM)
        to_summary, _ = finish(to)
    finally:
        relay.close()
    return op_summary, to_summary


def test_host_name_peers_work_and_nothing_escapes_a_send(key_file: Path) -> None:
    a, b = free_port(), free_port()
    to = daemon(
        "teleoperator", key_file, "--listen", f"localhost:{a}", "--peer", f"localhost:{b}"
    )  # fmt: skip  (stopped once the operator's run is over)
    listening(to)
    op = daemon("operator", key_file, "--listen", f"localhost:{b}", "--peer", f"localhost:{a}",
                "--seconds", "2")  # fmt: skip
    op_summary, err = finish(op)
    to.send_signal(signal.SIGTERM)
    to_summary, _ = finish(to)
    assert len(err) < 2000, "no flood of tracebacks"
    assert_healthy(op_summary, to_summary)
    for summary in (op_summary, to_summary):
        assert rx(summary)["rejected"] == 0
        # At most the operator's HELLOs refused before the teleoperator was up (how many depends
        # on how fast each process started), never an error of a resolved host name.
        assert set(summary["socket_errors_by_errno"]) <= {"ECONNREFUSED"}


def _ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as probe:
            probe.bind(("::1", 0))
        return True
    except OSError:
        return False


@pytest.mark.skipif(not _ipv6_loopback(), reason="this host has no IPv6 loopback")
def test_ipv6_peers(key_file: Path) -> None:
    with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as probe:
        probe.bind(("::1", 0))
        port = probe.getsockname()[1]
    to = daemon("teleoperator", key_file, "--listen", f"[::1]:{port}")
    listening(to)
    op = daemon("operator", key_file, "--listen", "[::1]:0", "--peer", f"[::1]:{port}",
                "--seconds", "1.5")  # fmt: skip
    op_summary, _ = finish(op)
    to.send_signal(signal.SIGTERM)  # after the operator's run, however late it started
    to_summary, _ = finish(to)
    assert_healthy(op_summary, to_summary)
    for summary in (op_summary, to_summary):
        assert rx(summary)["rejected"] == 0
    assert to_summary["events"]["SessionEstablished"] == 1


def test_a_malformed_peer_address_is_a_usage_error_naming_the_flag(key_file: Path) -> None:
    # Written as an address and not one: a typo, never a name to retry (names are retried:
    # tests/cli/test_supervised.py).
    args = ["operator", "--key-file", str(key_file), "--peer", "10.0.0.300:47100",
            "--seconds", "1"]  # fmt: skip
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2
    assert "--peer 10.0.0.300:47100 is not an address" in result.output
    assert "an IPv4 or IPv6 address" in result.output and "Traceback" not in result.output


def test_the_operator_needs_a_peer() -> None:
    result = CliRunner().invoke(main, ["operator", "--key-file", "x", "--seconds", "1"])
    assert result.exit_code != 0


def test_a_bind_error_names_errno_and_its_text(key_file: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        proc = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}", "--seconds", "1")
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 1
    assert f"cannot bind 127.0.0.1:{port}: [Errno 98] Address already in use" in err
    assert "None" not in err


def test_reflected_datagrams_change_nothing(key_file: Path) -> None:
    reflected = {"to_op": 0, "to_to": 0}

    def reflect(data: bytes, direction: str, relay: Relay) -> None:
        # Every datagram also goes back to the side that sent it (a reflecting network).
        if data[1] == MessageType.DATA:
            relay.inject(data, "to_op" if direction == "to_to" else "to_to")
            reflected[direction] += 1

    op, to = relayed_pair(key_file, Relay(tamper=reflect))
    assert_healthy(op, to)
    for summary, direction in ((op, "to_to"), (to, "to_op")):
        statuses = rx(summary)["statuses"]
        # Every reflection that arrived is named, and nothing else was refused. How many were
        # still in the relay when their target stopped is timing (a busy relay holds more).
        assert rx(summary)["rejected"] == statuses["reflected"], "only reflections refused"
        assert 100 < statuses["reflected"] <= reflected[direction]
        assert "PeerRestarted" not in summary["events"]
    assert reflected["to_to"] > 100 and reflected["to_op"] > 100


def test_a_reflected_hello_changes_nothing(key_file: Path) -> None:
    def reflect_hellos(data: bytes, direction: str, relay: Relay) -> None:
        if data[1] == MessageType.HELLO:
            relay.inject(data, "to_op")

    op, to = relayed_pair(key_file, Relay(tamper=reflect_hellos), 2.0)
    assert_healthy(op, to)
    assert rx(op)["statuses"]["reflected"] >= 1


def _old_run(tmp_path: Path) -> tuple[list[bytes], list[bytes]]:
    """An earlier run's DATA and HELLO datagrams, as an attacker who captured them has them."""
    from mcap.reader import make_reader

    log_dir = tmp_path / "old"
    subprocess.run([EXE, "loopback", "--seconds", "1", "--log-dir", str(log_dir)],
                   check=True, capture_output=True, timeout=60)  # fmt: skip
    import base64

    def read(topic: str) -> list[bytes]:
        with (log_dir / "operator.mcap").open("rb") as f:
            return [
                base64.b64decode(json.loads(m.data)["datagram"])
                for _, _, m in make_reader(f).iter_messages(topics=[topic])
            ]

    return read("/hapnet/tx"), read("/hapnet/handshake")


def test_an_earlier_runs_datagrams_from_a_foreign_port_change_nothing(
    tmp_path: Path, loopback_key_file: Path
) -> None:
    old_data, old_hellos = _old_run(tmp_path)
    sent = {"data": 0}

    def replay_old(data: bytes, direction: str, relay: Relay) -> None:
        if direction == "to_to" and relay.to_addr is not None and sent["data"] < len(old_data):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as foreign:
                foreign.sendto(old_data[sent["data"]], relay.to_addr)
                for hello in old_hellos:
                    foreign.sendto(hello, relay.to_addr)
            sent["data"] += 1

    op, to = relayed_pair(loopback_key_file, Relay(tamper=replay_old))
    assert_healthy(op, to)
    statuses = rx(to)["statuses"]
    assert sent["data"] > 50
    assert statuses["unknown_session"] == sent["data"]
    # The old HELLO is answered at most once (before the real session is alive: the answer is
    # useless to the attacker); every later copy is refused as replayed or stale. The real
    # operator's HELLOs are answered too: one, or more if a busy machine made it retry (CI saw
    # 3 answers in all), each at most once.
    refused = statuses.get("stale_hello", 0) + statuses.get("replayed", 0)
    assert refused >= sent["data"] - 1
    assert statuses["handshake"] <= op["session"]["hellos_sent"] + 1
    assert "PeerRestarted" not in to["events"]


def test_a_learnt_peer_cannot_be_hijacked(tmp_path: Path, loopback_key_file: Path) -> None:
    old_data, old_hellos = _old_run(tmp_path)
    to_port = free_port()
    to = daemon("teleoperator", loopback_key_file, "--listen", f"127.0.0.1:{to_port}")
    listening(to)
    got: list[bytes] = []
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
        attacker.bind(("127.0.0.1", 0))
        for data in [*old_hellos, *old_data[:20]]:
            attacker.sendto(data, ("127.0.0.1", to_port))
        op = daemon("operator", loopback_key_file, "--peer", f"127.0.0.1:{to_port}",
                    "--seconds", "2")  # fmt: skip
        op_summary, _ = finish(op)
        attacker.settimeout(0.2)
        try:
            while True:
                got.append(attacker.recv(2048))
        except TimeoutError:
            pass
    to.send_signal(signal.SIGTERM)  # after the operator's run, however late it started
    to_summary, _ = finish(to)
    assert_healthy(op_summary, to_summary)
    assert rx(op_summary)["received"] > 150, "the reflection path went to the operator"
    # The attacker got at most answers to its replayed HELLOs, which it cannot use; never DATA.
    assert all(d[1] == MessageType.RESPONSE for d in got)
    assert rx(to_summary)["statuses"]["unknown_session"] == 20


def test_a_2_to_the_40_sequence_jump_is_refused_in_constant_time(key_file: Path) -> None:
    jumps = {"sent": 0}

    def jump(data: bytes, direction: str, relay: Relay) -> None:
        if direction == "to_to" and data[1] == MessageType.DATA and jumps["sent"] < 50:
            # The live session's id, a sequence number 2^40 ahead, any ciphertext.
            forged = data[:6] + (2**40).to_bytes(8, "big") + os.urandom(len(data) - 14)
            relay.inject(forged, "to_to")
            jumps["sent"] += 1

    op, to = relayed_pair(key_file, Relay(tamper=jump))
    assert_healthy(op, to)
    assert rx(to)["statuses"]["seq_jump"] == jumps["sent"] == 50  # O(1): tests/wire


@pytest.mark.parametrize(
    ("op_args", "op_says", "to_says"),
    [
        (["--k", "20"], "peer has k = 10; this side k = 20", "peer has k = 20; this side k = 10"),
        (["--codec", "ids"], "peer has codec = eds; this side codec = ids",
         "peer has codec = ids; this side codec = eds"),
        (["--dof", "2"], "peer has dof = 1; this side dof = 2",
         "peer has dof = 2; this side dof = 1"),
    ],
)  # fmt: skip
def test_a_mismatch_is_refused_by_name_on_both_sides(
    key_file: Path, op_args: list[str], op_says: str, to_says: str
) -> None:
    port = free_port()
    to = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}")
    listening(to)
    op = daemon("operator", key_file, "--peer", f"127.0.0.1:{port}", "--seconds", "20", *op_args)
    op_summary, op_err = finish(op, rc=1)
    assert op_summary["ticks"] < 20_000, "the operator stops at once, not after --seconds"
    to.send_signal(signal.SIGTERM)  # it keeps serving (a corrected operator may come)
    to_summary, to_err = finish(to, rc=1)
    assert op_says in op_err and to_says in to_err
    assert op_summary["session"]["refused"] == op_says
    assert to_summary["session"]["refused"] == to_says
    assert op_summary["session"]["sessions"] == to_summary["session"]["sessions"] == 0


def test_a_mismatch_fails_no_run_once_a_matching_operator_is_served(key_file: Path) -> None:
    port = free_port()
    to = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}")
    listening(to)
    wrong = daemon("operator", key_file, "--peer", f"127.0.0.1:{port}", "--k", "20")
    finish(wrong, rc=1)
    right = daemon("operator", key_file, "--peer", f"127.0.0.1:{port}", "--seconds", "1")
    right_summary, _ = finish(right)
    to.send_signal(signal.SIGTERM)
    to_summary, to_err = finish(to)  # exit 0: it served the corrected operator
    assert "refused a handshake: peer has k = 20" in to_err
    assert "(a matching peer was served after it)" in to_err
    assert to_summary["session"]["refused"].startswith("peer has k = 20")
    assert_sessions_follow_stalls(right_summary, to_summary)


def test_a_restarted_teleoperator_is_back_within_a_second(key_file: Path) -> None:
    # Each step waits for the state it needs (a link line), not for a window a slow start eats.
    port = free_port()
    op = daemon("operator", key_file, "--peer", f"127.0.0.1:{port}")
    first = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}")
    wait_for_line(op, "link both_ways")
    first.send_signal(signal.SIGTERM)
    finish(first)
    wait_for_line(op, "link down")  # the goodbye
    second = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}")
    wait_for_line(op, "link both_ways")
    op.send_signal(signal.SIGTERM)
    op_summary, _ = finish(op)
    second.send_signal(signal.SIGTERM)
    second_summary, _ = finish(second)
    # Two sessions, one per teleoperator: the operator's watchdog saw the restart's silence
    # (and any silence a busy machine made would have added one session and one trip).
    op_sessions, op_trips = op_summary["session"]["sessions"], op_summary["watchdog_trips"]
    assert 2 <= op_sessions <= 1 + op_trips, (op_summary["session"], op_trips)
    assert 1 <= second_summary["session"]["sessions"] <= op_sessions - 1
    assert rx(second_summary)["received"] > 0 and min(rx(second_summary)["min_margin_j"]) >= 0
    assert "PeerRestarted" in op_summary["events"]
    # How soon is timing: on the virtual clock it is under 0.4 s (tests/core/test_endpoint.py).


def test_replay_send_runs_a_fresh_handshake_and_old_bytes_are_refused(
    tmp_path: Path, loopback_key_file: Path
) -> None:
    old_data, _ = _old_run(tmp_path)
    port = free_port()
    to = daemon(
        "teleoperator",
        loopback_key_file,
        "--listen",
        f"127.0.0.1:{port}",
        "--seconds",
        "60",
        "--accept-resent",
    )  # fmt: skip  (stopped by SIGTERM once the resender is done)
    listening(to)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:  # v1's way: old bytes again
        for data in old_data[:30]:
            raw.sendto(data, ("127.0.0.1", port))
    done = subprocess.run(
        [EXE, "replay", str(tmp_path / "old" / "operator.mcap"), "--send", f"127.0.0.1:{port}",
         "--key-file", str(loopback_key_file), "--speed", "2"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    to.send_signal(signal.SIGTERM)  # the resender is done only once every frame was acknowledged
    summary, _ = finish(to)
    # Every logged frame but the old run's goodbye (its last frame once more, marked closing).
    resendable = read_log(tmp_path / "old" / "operator.mcap").tx.values["closing"].count(False)
    assert resendable == len(old_data) - 1
    assert f"sent {resendable} frames, all acknowledged" in done.stderr
    assert rx(summary)["statuses"]["unknown_session"] == 30, "old bytes: refused"
    # Re-sealed frames: none refused (the 30 are the old bytes), every one received.
    assert rx(summary)["rejected"] == 30 and summary["session"]["sessions"] == 1
    assert rx(summary)["received"] == resendable


def test_replay_send_of_a_teleoperator_log_answers_the_operators_handshake(
    tmp_path: Path, loopback_key_file: Path
) -> None:
    _old_run(tmp_path)
    listen, operator_port = free_port(), free_port()
    log = tmp_path / "old" / "teleoperator.mcap"
    resender = subprocess.Popen(
        [EXE, "replay", str(log), "--send", f"127.0.0.1:{operator_port}", "--listen",
         f"127.0.0.1:{listen}", "--key-file", str(loopback_key_file), "--speed", "2"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert resender.stderr is not None and "handshake" in resender.stderr.readline()
    op = daemon("operator", loopback_key_file, "--listen", f"127.0.0.1:{operator_port}",
                "--peer", f"127.0.0.1:{listen}", "--seconds", "60", "--accept-resent")  # fmt: skip
    _, err = resender.communicate(timeout=60)
    assert resender.returncode == 0, err
    op.send_signal(signal.SIGTERM)  # every frame was acknowledged: all arrived
    summary, _ = finish(op)

    frames = read_log(log).tx.values["closing"].count(False)  # all but the goodbye
    assert f"sent {frames} frames, all acknowledged" in err
    assert rx(summary)["rejected"] == 0 and rx(summary)["received"] == frames


def test_a_daemon_refuses_a_resent_log_by_name_unless_it_accepts_one(
    tmp_path: Path, loopback_key_file: Path
) -> None:
    _old_run(tmp_path)
    port = free_port()
    to = daemon(
        "teleoperator", loopback_key_file, "--listen", f"127.0.0.1:{port}", "--seconds", "60"
    )  # fmt: skip
    listening(to)
    done = subprocess.run(
        [EXE, "replay", str(tmp_path / "old" / "operator.mcap"), "--send", f"127.0.0.1:{port}",
         "--key-file", str(loopback_key_file)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    to.send_signal(signal.SIGTERM)
    summary, _ = finish(to, rc=1)  # it never had a session: a run that failed
    assert done.returncode == 1 and "--accept-resent" in done.stderr
    assert "Traceback" not in done.stderr
    # Refused before any DH, each retried HELLO by name; no session was ever opened.
    assert rx(summary)["statuses"]["wrong_role"] >= 1 and summary["session"]["sessions"] == 0
    assert rx(summary)["statuses"].get("handshake", 0) == 0


def test_older_wire_versions_are_refused_with_a_reason(key_file: Path) -> None:
    from tests.wire.test_packet import GOLDEN_V1, GOLDEN_V2

    port = free_port()
    to = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}", "--seconds", "1")
    listening(to)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as old_peer:
        for golden in (GOLDEN_V1, GOLDEN_V1, GOLDEN_V2):
            old_peer.sendto(golden, ("127.0.0.1", port))
    summary, err = finish(to, rc=1)  # and no operator of this version came: a failed run
    assert rx(summary)["statuses"]["bad_version"] == 3
    assert "3 datagram(s) of another wire version refused" in err


def test_replay_send_needs_the_key(tmp_path: Path) -> None:
    log = tmp_path / "x.mcap"
    log.write_bytes(b"")
    result = CliRunner().invoke(main, ["replay", str(log), "--send", "127.0.0.1:9"])
    assert result.exit_code == 2 and "--key-file" in result.output


@pytest.fixture
def loopback_key_file(tmp_path: Path) -> Path:
    """The loopback demo's public key as a key file (to talk to a loopback run's logs)."""
    from hapnet.keys import LOOPBACK_KEY

    path = tmp_path / "loopback.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as handle:
        handle.write(LOOPBACK_KEY.hex() + "\n")
    return path


def test_a_flood_of_garbage_and_captured_hellos_costs_the_live_session_nothing(
    key_file: Path,
) -> None:
    hellos = captured_hellos(load_key_file(str(key_file)), 1500)
    garbage = [os.urandom(60) for _ in range(1500)]
    port = free_port()
    to = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}")
    listening(to)
    op = daemon("operator", key_file, "--peer", f"127.0.0.1:{port}", "--seconds", "3")
    wait_for_line(op, "link both_ways")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as flooder:  # another port: apart
        for data in [x for pair in zip(garbage, hellos, strict=True) for x in pair]:
            flooder.sendto(data, ("127.0.0.1", port))
    op_summary, _ = finish(op)
    to.send_signal(signal.SIGTERM)
    to_summary, _ = finish(to)
    # Not one of the session's datagrams was lost on either path (its own socket held none of
    # the flood), and nothing replaced the session but what the session rule allows (a silence
    # the operator's watchdog saw, which a busy machine can make).
    assert rx(to_summary)["lost"] == 0 and rx(op_summary)["lost"] == 0
    assert_sessions_follow_stalls(op_summary, to_summary)
    assert to_summary["socket"]["peer_sockets"] == 1
    # Every flooded datagram is counted, under the status that names why (those the kernel
    # dropped for a full buffer aside: counted there).
    statuses = rx(to_summary)["statuses"]
    garbage_counted = statuses.get("malformed", 0) + statuses.get("bad_version", 0)
    hellos_counted = sum(statuses.get(k, 0) for k in ("rate_limited", "stale_hello", "cookie"))
    drops = to_summary["socket"]["kernel_drops"]
    assert garbage_counted + hellos_counted + drops == len(garbage) + len(hellos)
    assert statuses.get("stale_hello", 0) <= 16, "the flooder's bucket: a few Noise reads"
    # Answered: the real operator's HELLOs only (a busy machine may make it retry), no capture.
    assert 1 <= statuses.get("handshake", 0) <= op_summary["session"]["hellos_sent"]


def _flood_from_many_addresses(
    hellos: list[bytes], port: int, sources: int, stop: threading.Event
) -> None:
    """Bursts of captured HELLOs, one from each of ``sources`` addresses (127.1.0.x: local here,
    as a flood that spoofs many hosts looks to the receiver), until ``stop``."""
    socks = []
    try:
        for i in range(sources):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            socks.append(sock)
            sock.bind((f"127.1.0.{i + 1}", 0))
        n = 0
        while not stop.is_set():
            for sock in socks:
                sock.sendto(hellos[n % len(hellos)], ("127.0.0.1", port))
                n += 1
            stop.wait(0.01)
    finally:
        for sock in socks:
            sock.close()


def test_under_a_flood_from_many_addresses_the_operator_proves_itself_with_a_cookie(
    key_file: Path,
) -> None:
    """A flood of captured HELLOs from 32 addresses, each with a full bucket, keeps a starting
    teleoperator under load: it answers HELLOs with cookies, and the real operator, which
    receives its cookie, is served through its proven HELLO."""
    hellos = captured_hellos(load_key_file(str(key_file)), 2000)
    port = free_port()
    to = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}")
    listening(to)
    stop = threading.Event()
    flood = threading.Thread(target=_flood_from_many_addresses, args=(hellos, port, 32, stop))
    flood.start()
    try:
        op = daemon("operator", key_file, "--peer", f"127.0.0.1:{port}", "--seconds", "1")
        wait_for_line(op, "link both_ways")
        op_summary, _ = finish(op)
    finally:
        stop.set()
        flood.join()
    to.send_signal(signal.SIGTERM)
    to_summary, _ = finish(to)
    assert rx(op_summary)["statuses"].get("cookie", 0) >= 1, "the operator was given a cookie"
    assert_sessions_follow_stalls(op_summary, to_summary)
    statuses = rx(to_summary)["statuses"]
    assert statuses.get("cookie", 0) >= 1
    # Noise work went to the real operator's HELLOs and to captures only in the ticks before
    # the load began (2 a tick), never to a capture under load: far fewer than the flood.
    answered = statuses.get("handshake", 0) + statuses.get("stale_hello", 0)
    assert answered <= op_summary["session"]["hellos_sent"] + 2 * 32


def test_forged_data_with_the_live_id_from_the_peers_address_and_elsewhere_changes_nothing(
    key_file: Path,
) -> None:
    """The direction id is in clear: forged DATA that carries it, with sequence numbers just
    ahead of the window, reaches the AEAD and no further, whether it spoofs the peer's own
    4-tuple (it then shares the session socket) or comes from another address."""
    forged = {"peer": 0, "other": 0}
    elsewhere = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def forge(data: bytes, direction: str, relay: Relay) -> None:
        if direction != "to_to" or data[1] != MessageType.DATA or forged["peer"] >= 400:
            return
        seq = int.from_bytes(data[6:14], "big")
        for ahead in range(1, 5):
            fake = data[:6] + (seq + ahead).to_bytes(8, "big") + os.urandom(len(data) - 14)
            relay.inject(fake, "to_to")  # from the peer's own address: the session socket
            forged["peer"] += 1
            assert relay.to_addr is not None
            elsewhere.sendto(fake, relay.to_addr)  # from another port: the listening socket
            forged["other"] += 1

    try:
        op, to = relayed_pair(key_file, Relay(tamper=forge))
    finally:
        elsewhere.close()
    assert_healthy(op, to)
    assert forged["peer"] == 400
    statuses = rx(to)["statuses"]
    # Each was refused by its tag; the genuine datagrams that followed with those sequence
    # numbers were still accepted (a forgery never advances the replay window).
    assert statuses.get("bad_auth", 0) + to["socket"]["kernel_drops"] == sum(forged.values())
    assert rx(to)["lost"] == 0 and rx(op)["lost"] == 0
