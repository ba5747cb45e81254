"""What a moving peer, a one-way link and a stall cost (prints a table; not a test).

python bench/bench_roam.py [--skip-netns] [--long-stall-s 20]

Real daemon processes (eDS k = 10, --realtime off so the two daemons and the relay share the
2-core machine fairly) on loopback through a NAT relay that can rebind (tests/cli/natrelay.py):

1. A NAT rebinding of the operator (new source port), with and without --peer on the
   teleoperator; the operator's address changing (127.0.0.1 → 127.0.0.2); the teleoperator's
   address changing as the operator sees it (its datagrams from 127.0.0.3, the old address
   gone). Per case: DATA lost on each path (each is one frame interval, 10 ms, of force or
   motion held by the ledger), sessions (1: no new handshake), peer moves, wrong-session frames
   played, the smallest ledger margin.
2. A one-way link: the operator's datagrams dropped for 1.5 s. The time from the first dropped
   datagram to the operator's "link one_way_in" line (its hand is held safe at that tick), and to
   the teleoperator's watchdog trip.
3. SIGSTOP of the teleoperator for 0.2 s, 2 s and --long-stall-s: datagrams the relay saw from it
   in the 100 ms after SIGCONT (the burst), frames late at the operator, frames not sent.
4. SIGTERM of the operator: the time to its exit, and to the teleoperator's "link down" (its
   robot held safe on the operator's goodbye).
5. In network namespaces (root): a teleoperator restarted on a new address under the same name
   (/etc/netns/NS/hosts re-pointed): the time from its "listening" line to the operator's
   "link both_ways" line.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hapnet.keys import generate_key_file
from tests.cli.natrelay import TO_OP, TO_TO, NatRelay

EXE = [sys.executable, "-m", "hapnet.cli.main"]
K = 10


@dataclass
class Watched:
    """A daemon whose stderr lines are read (and timed) on a thread."""

    proc: subprocess.Popen[str]
    lines: list[tuple[float, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._cv = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            with self._cv:
                self.lines.append((time.monotonic(), line))
                self._cv.notify_all()

    def wait(self, marker: str, after: float = 0.0, timeout_s: float = 60.0) -> float:
        """The time of the first line with ``marker`` read after ``after``."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while True:
                for at, line in self.lines:
                    if at >= after and marker in line:
                        return at
                left = deadline - time.monotonic()
                if left <= 0:
                    said = "".join(text for _, text in self.lines)
                    raise RuntimeError(f"no '{marker}': {said[-2000:]}")
                self._cv.wait(left)

    def stop(self) -> dict[str, Any]:
        import json

        self.proc.send_signal(signal.SIGCONT)
        self.proc.send_signal(signal.SIGTERM)
        out, _ = self.proc.communicate(timeout=60)
        summary: dict[str, Any] = json.loads(out)
        return summary


def start(role: str, key: Path, *args: str) -> Watched:
    proc = subprocess.Popen(
        [*EXE, role, "--key-file", str(key), "--json", "--realtime", "off", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    return Watched(proc)


def free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pair(key: Path, relay: NatRelay, *to_args: str) -> tuple[Watched, Watched]:
    to = start("teleoperator", key, "--listen", "{}:{}".format(*relay.to_addr), *to_args)
    to.wait("listening on")
    op = start("operator", key, "--peer", "{}:{}".format(*relay.listen))
    relay.wait_for(TO_OP, 200)
    relay.wait_for(TO_TO, 200)
    return op, to


def rx(side: dict[str, Any]) -> dict[str, Any]:
    path: dict[str, Any] = side["reflection"] if side["role"] == "operator" else side["command"]
    return path


def margin(side: dict[str, Any]) -> float:
    paths = (side["command"]["min_margin_j"], side["reflection"]["min_margin_j"])
    return float(min(min(p) for p in paths))


def moves(key: Path) -> list[str]:
    cases: list[tuple[str, Callable[[NatRelay], None], tuple[str, ...]]] = [
        ("NAT rebinding, no --peer", lambda r: r.rebind_outward(), ()),
        ("NAT rebinding, --peer host", lambda r: r.rebind_outward(), ("--peer", "127.0.0.1:1")),
        ("operator's address changes", lambda r: r.rebind_outward("127.0.0.2"), ()),
        ("teleoperator's address changes", lambda r: r.rebind_inward("127.0.0.3"), ()),
    ]
    rows = [
        f"{'case':34} {'lost cmd':>8} {'lost refl':>9} {'held ms':>7} {'sessions':>8} "
        f"{'moves':>5} {'wrong':>5} {'min margin J':>12}"
    ]
    for name, change, to_args in cases:
        relay = NatRelay(("127.0.0.1", free_port())).start()
        op, to = pair(key, relay, *to_args)
        before = dict(relay.counts)
        change(relay)
        relay.wait_for(TO_OP, before[TO_OP] + 200)
        relay.wait_for(TO_TO, before[TO_TO] + 200)
        o, t = op.stop(), to.stop()
        relay.close()
        lost_cmd, lost_refl = rx(t)["lost"], rx(o)["lost"]
        wrong = rx(o)["statuses"].get("wrong_session", 0) + rx(t)["statuses"].get(
            "wrong_session", 0
        )
        rows.append(
            f"{name:34} {lost_cmd:>8} {lost_refl:>9} {K * max(lost_cmd, lost_refl):>7} "
            f"{o['session']['sessions']}/{t['session']['sessions']:<6} "
            f"{o['link']['roams'] + t['link']['roams']:>5} {wrong:>5} "
            f"{min(margin(o), margin(t)):>12.3g}"
        )
    return rows


def one_way(key: Path) -> list[str]:
    relay = NatRelay(("127.0.0.1", free_port())).start()
    op, to = pair(key, relay)
    dropped_at = time.monotonic()
    relay.drop.add(TO_TO)
    reported = op.wait("link one_way_in", after=dropped_at)
    tripped = to.wait("link ", after=dropped_at)
    relay.wait_for(TO_OP, relay.counts[TO_OP] + 150)
    relay.drop.clear()
    back = op.wait("link both_ways", after=reported)
    o, t = op.stop(), to.stop()
    relay.close()
    return [
        f"operator's datagrams dropped from t = 0: the teleoperator's link changed at "
        f"{1e3 * (tripped - dropped_at):.0f} ms (its watchdog: 250 ms); the operator reported "
        f"one_way_in (hand held safe) at {1e3 * (reported - dropped_at):.0f} ms; both ways again "
        f"{1e3 * (back - dropped_at):.0f} ms after the drop began (dropped for "
        f"{relay.dropped[TO_TO]} datagrams); operator one_way_in "
        f"{o['link']['seconds']['one_way_in']:.2f} s, "
        f"watchdog trips op {o['watchdog_trips']} / to {t['watchdog_trips']}, "
        f"sessions {o['session']['sessions']}/{t['session']['sessions']}, "
        f"min margin {min(margin(o), margin(t)):.3g} J"
    ]


def stalls(key: Path, long_s: float) -> list[str]:
    rows = [
        f"{'SIGSTOP':>8} {'burst/100 ms':>12} {'late at op':>10} {'not sent':>8} "
        f"{'skipped ticks':>13} {'sessions':>8} {'min margin J':>12}"
    ]
    for seconds in (0.2, 2.0, long_s):
        relay = NatRelay(("127.0.0.1", free_port()), seconds=long_s + 120).start()
        op, to = pair(key, relay)
        to.proc.send_signal(signal.SIGSTOP)
        time.sleep(seconds)
        before = relay.counts[TO_OP]
        to.proc.send_signal(signal.SIGCONT)
        time.sleep(0.1)
        burst = relay.counts[TO_OP] - before
        relay.wait_for(TO_OP, relay.counts[TO_OP] + 100)
        o, t = op.stop(), to.stop()
        relay.close()
        rows.append(
            f"{seconds:>7g}s {burst:>12} {rx(o)['late']:>10} "
            f"{t['link']['stall_frames_dropped']:>8} {t['overruns']['skipped_ticks']:>13} "
            f"{o['session']['sessions']}/{t['session']['sessions']:<6} "
            f"{min(margin(o), margin(t)):>12.3g}"
        )
    return rows


def sigterm(key: Path) -> list[str]:
    """SIGTERM to exit (the device's safe state and close come before it), and how soon the peer
    held its own device safe on the goodbye."""
    rows = []
    for _ in range(3):
        relay = NatRelay(("127.0.0.1", free_port())).start()
        op, to = pair(key, relay)
        sent = time.monotonic()
        op.proc.send_signal(signal.SIGTERM)
        op.proc.communicate(timeout=60)
        exited = time.monotonic()
        down = to.wait("link down", after=sent)
        to.stop()
        relay.close()
        rows.append(
            f"operator SIGTERM to exit {1e3 * (exited - sent):.0f} ms; the teleoperator's link "
            f"down (robot held safe) {1e3 * (down - sent):.0f} ms after the SIGTERM"
        )
    return rows


def restart_by_name(key: Path) -> list[str]:
    from hapnet.netlab import Lab, can_make_namespaces, get_profile, hapnet_exe

    reason = can_make_namespaces()
    if reason is not None:
        return [f"skipped: {reason}"]
    rows = []
    with Lab(get_profile("clean")) as lab:
        folder = Path("/etc/netns") / lab.op_ns
        folder.mkdir(parents=True, exist_ok=True)
        hosts = folder / "hosts"
        try:
            hosts.write_text(f"{lab.to_ip} teleop.lab\n")
            new_ip = lab.to_ip.rsplit(".", 1)[0] + ".3"
            subprocess.run(
                ["ip", "netns", "exec", lab.to_ns, "ip", "addr", "add", f"{new_ip}/24", "dev",
                 lab.to_dev], check=True,
            )  # fmt: skip
            args = ["--key-file", str(key), "--json", "--realtime", "off"]

            def spawn(ns: str, *more: str) -> Watched:
                return Watched(lab.spawn(ns, [*hapnet_exe(), *more, *args]))

            to = spawn(lab.to_ns, "teleoperator", "--listen", f"{lab.to_ip}:47100")
            to.wait("listening on")
            op = spawn(lab.op_ns, "operator", "--listen", f"{lab.op_ip}:47100", "--peer",
                       "teleop.lab:47100")  # fmt: skip
            op.wait("link both_ways")
            stopped = time.monotonic()
            to.stop()
            hosts.write_text(f"{new_ip} teleop.lab\n")
            moved = spawn(lab.to_ns, "teleoperator", "--listen", f"{new_ip}:47100")
            listening = moved.wait("listening on")
            found = op.wait("link both_ways", after=stopped)
            o, t = op.stop(), moved.stop()
            rows.append(
                f"teleoperator restarted on {new_ip} under its name: new session "
                f"{1e3 * (found - listening):.0f} ms after it listened (sessions "
                f"{o['session']['sessions']}/{t['session']['sessions']}, min margin "
                f"{min(margin(o), margin(t)):.3g} J)"
            )
        finally:
            hosts.unlink(missing_ok=True)
            folder.rmdir()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--skip-netns", action="store_true")
    parser.add_argument("--long-stall-s", type=float, default=20.0)
    args = parser.parse_args()
    key = Path(f"/tmp/bench_roam_{os.getpid()}.key")
    generate_key_file(key)
    try:
        load = os.getloadavg()
        print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; eDS k = {K}, loopback")
        print("\n1. a peer that moves")
        print("\n".join(moves(key)))
        print("\n2. a one-way link")
        print("\n".join(one_way(key)))
        print("\n3. a stall of the teleoperator")
        print("\n".join(stalls(key, args.long_stall_s)))
        print("\n4. SIGTERM")
        print("\n".join(sigterm(key)))
        if not args.skip_netns:
            print("\n5. a restart on a new address, by name (network namespaces)")
            print("\n".join(restart_by_name(key)))
        load = os.getloadavg()
        print(f"\nload average after {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    finally:
        key.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
