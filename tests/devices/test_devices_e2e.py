"""Devices over real UDP: a device module written here drives both daemons; the embedding API
is stepped by a fake servo callback; the registry refuses what it cannot use, by name."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from textwrap import dedent

import numpy as np
import pytest
from click.testing import CliRunner
from hapnet.cli.main import main

from hapnet import Link
from hapnet.devices.registry import load_factory, open_device
from hapnet.errors import ConfigError
from hapnet.keys import LOOPBACK_KEY, generate_key_file
from hapnet.record.reader import read_log
from tests.procs import free_port, run_pair
from tests.results import load_result

pytestmark = pytest.mark.slow

DEVICES = dedent(
    '''
    """Written by the test: a hand that presses 40 mm and a robot against a spring at 10 mm."""
    import math
    import numpy as np

    class Hand:
        def __init__(self, dof, dt):
            self.dt, self.x, self.v, self.t = dt, np.zeros(dof), np.zeros(dof), 0.0
        def measure(self):
            return self.x.copy(), self.v.copy()
        def actuate(self, force):
            target = 0.02 * (1 - math.cos(math.pi * self.t))
            self.v = self.v + self.dt * (300 * (target - self.x) - 20 * self.v + force) / 1.5
            self.x = self.x + self.dt * self.v
            self.t += self.dt

    class Robot:
        def __init__(self, dof, dt):
            self.dt, self.x, self.v = dt, np.zeros(dof), np.zeros(dof)
        def measure(self):
            return self.x.copy(), np.where(self.x > 0.01, -300 * (self.x - 0.01), 0.0)
        def actuate(self, velocity):
            self.v = self.v + (self.dt / 0.005) * (velocity - self.v)
            self.x = self.x + self.dt * self.v

    class ReversedHand(Hand):
        """A module that took actuate()'s force as the hand's on the device (the other sign)."""
        def actuate(self, force):
            super().actuate(-force)

    def hand(dof, period_s):
        return Hand(dof, period_s)

    def reversed_hand(dof, period_s):
        return ReversedHand(dof, period_s)

    class FlakyHand(Hand):
        """A hand whose measure() fails once every 200 calls (a USB hiccup)."""
        calls = 0
        def measure(self):
            self.calls += 1
            if self.calls % 200 == 0:
                raise OSError("USB hiccup")
            return super().measure()

    def flaky_hand(dof, period_s):
        return FlakyHand(dof, period_s)

    def robot(dof, period_s):
        return Robot(dof, period_s)

    not_a_factory = 3

    def broken(dof, period_s):
        raise OSError("no device on /dev/ttyUSB0")

    def mute(dof, period_s):
        return object()
    '''
)


@pytest.fixture
def devices(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "testdevices.py").write_text(DEVICES)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def _free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_a_device_module_drives_both_daemons_over_udp(devices: Path) -> None:
    key = devices / "link.key"
    generate_key_file(key)
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": f"{devices}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    exe = [sys.executable, "-m", "hapnet.cli.main"]
    # Not --realtime auto: two SCHED_FIFO daemons on this 2-core machine starved the rest of
    # the suite (handshakes in other tests timed out).
    common = ["--key-file", str(key), "--json", "--realtime", "off"]
    to = subprocess.Popen(
        [*exe, "teleoperator", "--listen", f"127.0.0.1:{port}", "--device", "testdevices:robot",
         "--log", str(devices / "to.mcap"), *common],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        # Start the operator once the teleoperator is up (its log file is open), not after a
        # guess: on a busy machine the teleoperator took long enough to start that the session
        # began after the hand's press (CI: the robot reached 10.25 mm, 0.08 N). The hand then
        # presses three times in 6 s (at 1, 3 and 5 s), so a late handshake still meets one,
        # 30 mm into the spring (9 N undisturbed): CI saw 0.86 N from a 15 mm press while a
        # SCHED_FIFO loopback ran beside the suite, its device late and safe for 100 ms at a
        # time; the press is deeper so that such a run still presses, not the bound lower.
        deadline = time.monotonic() + 30
        while not (devices / "to.mcap").exists():
            assert to.poll() is None and time.monotonic() < deadline, (
                "the teleoperator never started"
            )
            time.sleep(0.05)
        op = subprocess.run(
            [*exe, "operator", "--peer", f"127.0.0.1:{port}", "--device", "testdevices:hand",
             "--seconds", "6", "--log", str(devices / "op.mcap"), *common],
            capture_output=True, text=True, timeout=60, env=env,
        )  # fmt: skip
        assert op.returncode == 0, op.stderr
    finally:
        to.terminate()
        to_out, _ = to.communicate(timeout=30)
    op_summary, to_summary = load_result(op.stdout), load_result(to_out)
    for summary in (op_summary, to_summary):
        faults = summary["device"]["faults"]
        # A stall of this busy machine may make a measure() late (counted, and safe meanwhile);
        # nothing else may fault.
        assert all(n == 0 for kind, n in faults.items() if kind != "late"), faults
        for name in ("command", "reflection"):
            assert min(summary[name]["min_margin_j"]) >= 0, (name, summary[name])
    assert op_summary["command"]["sent"] > 2000 // 10 and op_summary["reflection"]["received"] > 0
    assert to_summary["command"]["received"] > 0 and to_summary["reflection"]["sent"] > 0
    robot, hand = read_log(devices / "to.mcap"), read_log(devices / "op.mcap")
    contact = robot.signals.array("force_n")
    felt = hand.signals.array("force_n")
    assert robot.signals.array("position_m").max() > 0.01, "the robot reached the wall"
    assert contact.max() > 1.0, "and pressed it"
    assert felt.max() > 1.0, "the hand felt it"


def test_a_device_with_the_other_sign_of_force_ends_the_run_saying_why(
    devices: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The operator's module pushes the hand the wrong way: its side is held safe with the
    ``sign`` fault once the handle moved against its force, and the daemon exits 1 at once
    naming the convention (its --seconds is only a bound; the test waits for the exit)."""
    monkeypatch.setenv("PYTHONPATH", f"{devices}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    key = devices / "link.key"
    generate_key_file(key)
    port = free_port()
    common = ["--key-file", str(key), "--json", "--realtime", "off"]
    op, _ = run_pair(
        ["--listen", f"127.0.0.1:{port}", "--device", "testdevices:robot", *common],
        ["--peer", f"127.0.0.1:{port}", "--device", "testdevices:reversed_hand",
         "--seconds", "60", *common],
    )  # fmt: skip
    assert op.returncode == 1, op.stderr
    assert "device fault sign, held in its safe state" in op.stderr
    assert "the device's force has the other sign: DoF 0" in op.stderr
    assert "docs/devices.md §Convention" in op.stderr
    summary = load_result(op.stdout)
    assert summary["device"]["faults"]["sign"] == 1
    assert summary["ticks"] < 30_000, "ended by the fault, not by --seconds"


@pytest.mark.parametrize("limit", [None, 0])
def test_fail_on_fault_turns_device_faults_into_an_exit_status(
    devices: Path, monkeypatch: pytest.MonkeyPatch, limit: int | None
) -> None:
    """A flaky device is said on stderr at its first fault and counted by kind at the exit; it
    fails the run only past --fail-on-fault N."""
    monkeypatch.setenv("PYTHONPATH", f"{devices}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    key = devices / "link.key"
    generate_key_file(key)
    port = free_port()
    common = ["--key-file", str(key), "--json", "--realtime", "off"]
    bound = [] if limit is None else ["--fail-on-fault", str(limit)]
    op, _ = run_pair(
        ["--listen", f"127.0.0.1:{port}", "--device", "testdevices:robot", *common],
        ["--peer", f"127.0.0.1:{port}", "--device", "testdevices:flaky_hand", "--seconds", "1",
         *bound, *common],
    )  # fmt: skip
    by_kind = load_result(op.stdout)["device"]["faults"]
    faults, total = by_kind["exception"], sum(by_kind.values())
    assert faults >= 1, op.stderr
    assert op.stderr.count("device fault exception, held in its safe state: measure()") == 1
    # A busy machine may add late measurements (their own kind, in the same headline).
    assert f"the device faulted {total} time(s) (exception {faults}" in op.stderr
    if limit is None:
        assert op.returncode == 0, op.stderr
    else:
        assert op.returncode == 1 and f"{total} device faults > --fail-on-fault {limit}" in (
            op.stderr
        )


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("testdevices:nope", "MODULE:FACTORY naming a callable"),
        ("testdevices:not_a_factory", "MODULE:FACTORY naming a callable"),
        ("no_such_module_xyz:hand", "an importable module (ModuleNotFoundError"),
        ("nameless", "one of sim, sim-measured"),
    ],
)
def test_the_registry_names_what_it_cannot_load(devices: Path, spec: str, message: str) -> None:
    with pytest.raises(ConfigError, match="device") as info:
        load_factory(spec)
    assert message in str(info.value)


def test_a_factory_that_fails_or_a_device_without_the_protocol_is_refused(devices: Path) -> None:
    with pytest.raises(ConfigError, match="no device on /dev/ttyUSB0"):
        open_device("testdevices:broken", 1, 1e-3)
    with pytest.raises(ConfigError, match="no measure, actuate"):
        open_device("testdevices:mute", 1, 1e-3)
    assert callable(open_device("testdevices:hand", 1, 1e-3).measure)


def test_a_bad_device_flag_is_a_usage_error_naming_it(devices: Path) -> None:
    key = devices / "k.key"
    generate_key_file(key)
    result = CliRunner().invoke(
        main, ["teleoperator", "--key-file", str(key), "--device", "testdevices:broken"]
    )
    assert result.exit_code == 2 and "--device testdevices:broken" in result.output
    assert "Traceback" not in result.output


class FakeServo(threading.Thread):
    """What a device SDK does: calls back at 1 kHz on its own thread, to absolute deadlines."""

    def __init__(
        self, callback: object, seconds: float, until: Callable[[], bool] = lambda: True
    ) -> None:
        """At least ``seconds`` of callbacks, then on until ``until()`` holds (at most 60 s:
        a busy machine may take seconds to set the session up)."""
        super().__init__(daemon=True)
        self.callback, self.ticks, self.until = callback, round(seconds * 1000), until

    def run(self) -> None:
        start = time.monotonic_ns()
        n = 0
        while n < 60_000 and (n < self.ticks or not self.until()):
            delay = (start + n * 1_000_000 - time.monotonic_ns()) / 1e9
            if delay > 0:
                time.sleep(delay)
            self.callback()  # type: ignore[operator]
            n += 1


@pytest.mark.parametrize(("codec", "k"), [("eds", 10), ("mm", 18)])
def test_the_embedding_api_stepped_by_a_servo_callback(devices: Path, codec: str, k: int) -> None:
    """Both sides through hapnet.Link, a measured device each; on mm the operator renders the
    spring the teleoperator estimates (the ports and codec in floats, hapnet.core.mm.tick)."""
    import testdevices  # type: ignore[import-not-found]

    hand = testdevices.hand(1, 1e-3)
    displayed_n = [0.0]
    actuate = hand.actuate

    def noting_actuate(force_n: np.ndarray) -> None:
        # The device pushes the pressing hand back, along -x (docs/devices.md §Convention).
        displayed_n[0] = max(displayed_n[0], float(np.max(-np.asarray(force_n))))
        actuate(force_n)

    hand.actuate = noting_actuate
    operator = Link("operator", hand, LOOPBACK_KEY, log=devices / "op.mcap", codec=codec, k=k)
    robot = testdevices.robot(1, 1e-3)
    teleoperator = Link("teleoperator", robot, LOOPBACK_KEY, codec=codec, k=k)
    with operator, teleoperator:
        assert operator.service is not None and teleoperator.service is not None
        operator.set_peer(teleoperator.service.listen)

        def servo() -> None:  # one callback steps both sides here (one SDK, two devices)
            now = time.monotonic_ns()  # the callback's time, for both (see hapnet.link)
            operator.step(now)
            teleoperator.step(now)

        # 2 s is one press to 40 mm into the 10 mm spring; a slow start may miss it, so the
        # servo goes on (the hand presses every 2 s) until a press has been felt.
        thread = FakeServo(servo, 2.0, until=lambda: displayed_n[0] > 1.0)
        thread.start()
        thread.join(timeout=60)
    assert operator.summary is not None and teleoperator.summary is not None
    op, to = operator.summary, teleoperator.summary
    # One session, unless the busy machine stalled the servo past the 250 ms silence: then the
    # operator opens a new one (hapnet.session), and its watchdog saw each such silence. The
    # teleoperator takes only sessions the operator opened.
    trips = op.watchdog_trips
    assert 1 <= to.session.sessions <= op.session.sessions <= 1 + trips, (op.session, trips)
    if codec == "mm":  # the press was felt from the model, rendered on the operator's side
        # Within the byte budget: the model is sent on a perceptible change or every 100 ms.
        assert op.tx.sent > 50 and to.tx.sent > 10 and op.rx.received > 10
        assert displayed_n[0] > 1.0 and op.device is not None
        assert op.device.faults["exception"] == 0
        return
    assert op.tx.sent > 100 and to.tx.sent > 100 and op.rx.received > 100
    # Not "none late" (a busy machine): but not most, which a timeline off the servo's gives.
    assert to.rx.late < to.rx.received // 2 and op.rx.late < op.rx.received // 2
    assert min(op.tx.min_margin_j + op.rx.min_margin_j + to.rx.min_margin_j) >= 0
    assert op.device is not None and op.device.faults["exception"] == 0
    assert np.max(read_log(devices / "op.mcap").signals.array("force_n")) > 1.0


def test_the_examples_run() -> None:
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root / "docs" / "examples")}
    done = subprocess.run(
        [sys.executable, str(root / "docs" / "examples" / "servo_link.py"), "1"],
        capture_output=True, text=True, timeout=60, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "operator: sent" in done.stdout and "teleoperator: sent" in done.stdout


def test_a_link_whose_live_view_cannot_open_leaves_no_socket_behind(devices: Path) -> None:
    import socket

    import testdevices

    udp_port = _free_port()
    with socket.socket() as busy:  # the live view's TCP port, taken
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        link = Link(
            "operator", testdevices.hand(1, 1e-3), LOOPBACK_KEY,
            listen=f"127.0.0.1:{udp_port}", foxglove=f"127.0.0.1:{taken}",
        )  # fmt: skip
        with pytest.raises(OSError, match="did not start"):
            link.open()
    assert link.service is None
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as again:
        again.bind(("127.0.0.1", udp_port))  # free: the failed open() closed its socket
