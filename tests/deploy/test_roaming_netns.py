"""Roaming across two hosts with host names (issue 24, item 8): network namespaces the test makes
and removes, a veth pair, names in ``/etc/netns/NS/hosts``. A teleoperator restarted on a new
address under the same name is found at the next HELLO; a teleoperator or an operator whose
address changes mid-run is followed with no new handshake. Each waits for a state it can see
(a "listening" line, a link line), never for a guessed time."""

from __future__ import annotations

import contextlib
import json
import shutil
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hapnet.netlab import Lab, get_profile, hapnet_exe
from tests.results import load_result

PORT = 47100
NAME = "teleop.lab"


@contextlib.contextmanager
def hosts_file(ns: str, text: str) -> Iterator[Path]:
    """``/etc/netns/NS/hosts``: what ``ip netns exec NS`` shows a process as ``/etc/hosts``
    (bind-mounted, so rewriting it in place is seen at the next lookup)."""
    folder = Path("/etc/netns") / ns
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "hosts"
    path.write_text(text)
    try:
        yield path
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _ns(ns: str, *args: str) -> None:
    subprocess.run(["ip", "netns", "exec", ns, *args], check=True, capture_output=True)


def _wait(proc: subprocess.Popen[str], marker: str, seen: list[str]) -> float:
    """Read stderr until a line with ``marker``; the monotonic time it was read."""
    assert proc.stderr is not None
    for line in proc.stderr:
        seen.append(line)
        if marker in line:
            return time.monotonic()
    raise AssertionError(f"exited before '{marker}': {''.join(seen)[-3000:]}")


def _daemon(lab: Lab, ns: str, role: str, key: Path, *args: str) -> subprocess.Popen[str]:
    return lab.spawn(ns, [*hapnet_exe(), role, "--key-file", str(key), "--json", *args])


def _stop(proc: subprocess.Popen[str]) -> dict[str, Any]:
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err
    return load_result(out)


def _other_address(lab: Lab) -> str:
    return lab.to_ip.rsplit(".", 1)[0] + ".3"


def test_a_teleoperator_restarted_on_a_new_address_under_its_name_is_found(
    namespaces: None, key_file: Path
) -> None:
    with Lab(get_profile("clean")) as lab, hosts_file(lab.op_ns, f"{lab.to_ip} {NAME}\n") as hosts:
        new_ip = _other_address(lab)
        _ns(lab.to_ns, "ip", "addr", "add", f"{new_ip}/24", "dev", lab.to_dev)
        to = _daemon(lab, lab.to_ns, "teleoperator", key_file, "--listen", f"{lab.to_ip}:{PORT}")
        seen: list[str] = []
        _wait(to, "listening on", [])
        op = _daemon(lab, lab.op_ns, "operator", key_file, "--listen", f"{lab.op_ip}:{PORT}",
                     "--peer", f"{NAME}:{PORT}")  # fmt: skip
        _wait(op, "link both_ways", seen)
        _stop(to)
        _wait(op, "link down", seen)  # the goodbye: the hand is safe at once
        hosts.write_text(f"{new_ip} {NAME}\n")  # the name re-pointed (in place: same inode)
        moved = _daemon(lab, lab.to_ns, "teleoperator", key_file, "--listen", f"{new_ip}:{PORT}")
        listening = _wait(moved, "listening on", [])
        found = _wait(op, "link both_ways", seen)
        op_summary = _stop(op)
        to_summary = _stop(moved)
    print(f"new session {1e3 * (found - listening):.0f} ms after the new teleoperator listened")
    assert op_summary["session"]["sessions"] == 2
    assert to_summary["session"]["sessions"] == 1 and to_summary["link"]["both_ways_seen"]
    assert op_summary["reflection"]["statuses"].get("wrong_session", 0) == 0


@pytest.mark.parametrize("who", ["teleoperator", "operator"])
def test_an_address_that_changes_mid_run_is_followed_without_a_handshake(
    namespaces: None, key_file: Path, who: str
) -> None:
    # The mover listens on its wildcard address with two addresses on its veth; deleting the one
    # the peer knows makes the kernel send from the other (promoted, with its subnet route).
    with Lab(get_profile("clean")) as lab:
        mover_ns, dev, old_ip = (
            (lab.to_ns, lab.to_dev, lab.to_ip)
            if who == "teleoperator"
            else (lab.op_ns, lab.op_dev, lab.op_ip)
        )
        new_ip = old_ip.rsplit(".", 1)[0] + (".3" if who == "teleoperator" else ".4")
        _ns(mover_ns, "sysctl", "-qw", f"net.ipv4.conf.{dev}.promote_secondaries=1")
        _ns(mover_ns, "ip", "addr", "add", f"{new_ip}/24", "dev", dev)
        to_listen = f"0.0.0.0:{PORT}" if who == "teleoperator" else f"{lab.to_ip}:{PORT}"
        op_listen = f"0.0.0.0:{PORT}" if who == "operator" else f"{lab.op_ip}:{PORT}"
        to = _daemon(lab, lab.to_ns, "teleoperator", key_file, "--listen", to_listen)
        _wait(to, "listening on", [])
        op = _daemon(lab, lab.op_ns, "operator", key_file, "--listen", op_listen,
                     "--peer", f"{lab.to_ip}:{PORT}")  # fmt: skip
        op_seen: list[str] = []
        _wait(op, "link both_ways", op_seen)
        time.sleep(1.0)  # a second of data both ways before the change (not a wait for state)
        _ns(mover_ns, "ip", "addr", "del", f"{old_ip}/24", "dev", dev)
        time.sleep(1.0)  # and a second after it
        op_summary = _stop(op)
        to_summary = _stop(to)
    follower = to_summary if who == "operator" else op_summary
    for side in (op_summary, to_summary):
        rx = side["reflection" if side["role"] == "operator" else "command"]
        # Under a watchdog time's worth lost (25 at k = 10): followed, not re-found by a new
        # handshake. The cost when idle (1 datagram, the goal's 3) is measured in bench_roam.
        assert rx["lost"] < 25, rx
        assert rx["statuses"].get("wrong_session", 0) == 0
        assert side["link"]["both_ways_seen"], json.dumps(side["link"])
    assert follower["link"]["roams"] == 1
