"""A two-host lab on one machine: network namespaces joined by veth, a link profile, both daemons.

:class:`Lab` creates two namespaces (unique names), a veth pair with one end in each
(``10.77.N.1`` operator, ``10.77.N.2`` teleoperator), applies a profile and runs processes inside;
leaving the ``with`` block (normally, on an exception or on SIGTERM/SIGINT of the caller) kills
them and deletes both namespaces, which removes the veth and its qdiscs.

The profile's bandwidth cap is a ``tbf`` on each veth end's egress (so each direction has its
cap). Delay, jitter, loss and reordering use ``netem`` where the kernel has it; where it does not
(this project's CI kernel) the lab puts ``hapnet impair`` on the path inside the operator's
namespace, and says so in :attr:`Lab.notes`. The ``tc`` commands are the same as
``deploy/netem/hapnet-link`` prints (a test compares them).

Only ``ip`` and ``tc`` from iproute2 are used; addresses exist only inside the lab's namespaces.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from types import TracebackType

from hapnet.errors import ConfigError, HapnetError

TBF_BURST_BYTES = 1600
TBF_LATENCY_MS = 50


@dataclass(frozen=True, slots=True)
class Profile:
    """A link profile: a cap, delay ± jitter, loss (random or bursty), reordering."""

    name: str
    rate_kbit: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss_pct: float = 0.0
    loss_burst: float = 1.0
    reorder_pct: float = 0.0

    def describe(self) -> str:
        """One line for people."""
        cap = f"{self.rate_kbit:g} kbit/s cap" if self.rate_kbit else "no cap"
        loss = f"loss {self.loss_pct:g} %" + (
            f" in bursts of {self.loss_burst:g}" if self.loss_burst > 1 else ""
        )
        return (
            f"{self.name}: {cap}, delay {self.delay_ms:g} ± {self.jitter_ms:g} ms, {loss}, "
            f"reorder {self.reorder_pct:g} %"
        )

    @property
    def needs_netem(self) -> bool:
        """Whether anything beyond the cap is asked for."""
        return any((self.delay_ms, self.jitter_ms, self.loss_pct, self.reorder_pct))


# The same table as deploy/netem/profiles.conf (tests/deploy checks that they agree).
PROFILES = {
    p.name: p
    for p in (
        Profile("clean"),
        Profile("cap200k", 200),
        Profile("cap100k", 100),
        Profile("cap1m", 1000),
        Profile("wan20", 0, 20, 5, 5),
        Profile("cap200k-wan20", 200, 20, 5, 5),
        Profile("dsl", 1000, 15, 2, 0.5),
        Profile("mobile", 2000, 40, 15, 2, 3, 1),
    )
}


def get_profile(name: str) -> Profile:
    """A named profile, or a ConfigError listing them."""
    if name not in PROFILES:
        raise ConfigError("profile", name, "one of " + ", ".join(PROFILES))
    return PROFILES[name]


def _num(value: float) -> str:
    return f"{value:g}"


def tc_commands(profile: Profile, dev: str, netem: bool) -> list[str]:
    """The tc commands that apply ``profile`` on ``dev`` (``deploy/netem/hapnet-link``'s)."""
    tbf = (
        f"tbf rate {_num(profile.rate_kbit)}kbit burst {TBF_BURST_BYTES} latency {TBF_LATENCY_MS}ms"
    )
    commands = [f"tc qdisc del dev {dev} root"]
    if profile.needs_netem and netem:
        args = f"delay {_num(profile.delay_ms)}ms"
        if profile.jitter_ms:
            args += f" {_num(profile.jitter_ms)}ms distribution normal"
        if profile.loss_pct:
            if profile.loss_burst > 1:
                p = profile.loss_pct / 100
                good_to_bad = 100 * p / (profile.loss_burst * (1 - p))
                args += f" loss gemodel {good_to_bad:.6g}% {100 / profile.loss_burst:.6g}%"
            else:
                args += f" loss {_num(profile.loss_pct)}%"
        if profile.reorder_pct:
            args += f" reorder {_num(profile.reorder_pct)}%"
        commands.append(f"tc qdisc add dev {dev} root handle 1: netem {args}")
        if profile.rate_kbit:
            commands.append(f"tc qdisc add dev {dev} parent 1:1 handle 10: {tbf}")
    elif profile.rate_kbit:
        commands.append(f"tc qdisc add dev {dev} root handle 1: {tbf}")
    return commands


class LabError(HapnetError):
    """The lab could not be built (no permission, no iproute2)."""


def _run(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(list(args), capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise LabError(f"{' '.join(args)}: {done.stderr.strip() or done.returncode}")
    return done


def can_make_namespaces() -> str | None:
    """None if namespaces can be made here, else why not (for a test's skip reason)."""
    if shutil.which("ip") is None or shutil.which("tc") is None:
        return "iproute2 (ip, tc) is not installed"
    name = f"hnprobe{os.getpid()}"
    done = _run("ip", "netns", "add", name, check=False)
    if done.returncode != 0:
        return f"cannot create a network namespace: {done.stderr.strip()}"
    _run("ip", "netns", "del", name, check=False)
    return None


_counter = itertools.count()


@dataclass
class Lab:
    """Two namespaces joined by veth, with ``profile`` applied; a context manager."""

    profile: Profile
    netem: bool | None = None
    """Use netem for delay/jitter/loss (None: where the kernel has it)."""
    index: int = field(default_factory=lambda: (os.getpid() + next(_counter)) % 250 + 1)
    notes: list[str] = field(default_factory=list)
    processes: list[subprocess.Popen[str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        tag = f"{os.getpid() % 100_000}x{self.index}"
        self.op_ns, self.to_ns = f"hnop{tag}", f"hnto{tag}"
        self.op_dev, self.to_dev = f"hvo{tag}"[:15], f"hvt{tag}"[:15]
        self.op_ip, self.to_ip = f"10.77.{self.index}.1", f"10.77.{self.index}.2"
        self._created: list[str] = []

    def __enter__(self) -> Lab:
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def _build(self) -> None:
        for ns in (self.op_ns, self.to_ns):
            _run("ip", "netns", "add", ns)
            self._created.append(ns)
            _run("ip", "-n", ns, "link", "set", "lo", "up")
        _run(
            "ip", "link", "add", self.op_dev, "netns", self.op_ns, "type", "veth",
            "peer", "name", self.to_dev, "netns", self.to_ns,
        )  # fmt: skip
        for ns, dev, ip in (
            (self.op_ns, self.op_dev, self.op_ip),
            (self.to_ns, self.to_dev, self.to_ip),
        ):
            _run("ip", "-n", ns, "addr", "add", f"{ip}/24", "dev", dev)
            _run("ip", "-n", ns, "link", "set", dev, "up")
        if self.netem is None:
            self.netem = self._has_netem()
        if self.profile.needs_netem and not self.netem:
            self.notes.append(
                "this kernel has no netem: the cap is a tbf, delay/jitter/loss come from "
                "hapnet impair in the operator's namespace"
            )
        for ns, dev in ((self.op_ns, self.op_dev), (self.to_ns, self.to_dev)):
            for command in tc_commands(self.profile, dev, self.netem):
                _run("ip", "netns", "exec", ns, *command.split(), check=" del " not in command)

    def _has_netem(self) -> bool:
        probe = _run(
            "tc", "-n", self.op_ns, "qdisc", "replace", "dev", self.op_dev, "root", "netem",
            "delay", "0ms", check=False,
        )  # fmt: skip
        _run("tc", "-n", self.op_ns, "qdisc", "del", "dev", self.op_dev, "root", check=False)
        return probe.returncode == 0

    @property
    def uses_relay(self) -> bool:
        """Whether delay/jitter/loss come from ``hapnet impair`` rather than netem."""
        return self.profile.needs_netem and not self.netem

    def spawn(self, ns: str, args: list[str]) -> subprocess.Popen[str]:
        """Start ``args`` inside namespace ``ns``; it is killed when the lab closes."""
        proc = subprocess.Popen(
            ["ip", "netns", "exec", ns, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.processes.append(proc)
        return proc

    def qdiscs(self, ns: str, dev: str) -> str:
        """``tc qdisc show`` of one end."""
        return _run("tc", "-n", ns, "qdisc", "show", "dev", dev).stdout

    def close(self) -> None:
        """Kill what runs inside and delete both namespaces (never raises)."""
        for proc in self.processes:
            if proc.poll() is None:
                proc.kill()
            with contextlib.suppress(Exception):
                proc.communicate(timeout=10)
        for ns in self._created:
            pids = _run("ip", "netns", "pids", ns, check=False).stdout.split()
            for pid in pids:
                with contextlib.suppress(ProcessLookupError, ValueError):
                    os.kill(int(pid), signal.SIGKILL)
            _run("ip", "netns", "del", ns, check=False)
        self._created.clear()


def hapnet_exe() -> list[str]:
    """How to start hapnet inside a namespace (this interpreter, so a venv carries over)."""
    return [sys.executable, "-m", "hapnet.cli.main"]


def impair_args(profile: Profile, seed: int) -> list[str]:
    """``hapnet impair`` options for the parts of ``profile`` netem would do."""
    return [
        "--delay-ms", _num(profile.delay_ms),
        "--jitter-ms", _num(profile.jitter_ms),
        "--jitter-dist", "normal",
        "--loss", _num(profile.loss_pct / 100),
        "--loss-burst", _num(profile.loss_burst),
        "--reorder", _num(profile.reorder_pct / 100),
        "--seed", str(seed),
    ]  # fmt: skip


def _wait_line(proc: subprocess.Popen[str], marker: str) -> None:
    """Read the process's stderr until ``marker`` (it is up), or fail with what it said."""
    assert proc.stderr is not None
    seen: list[str] = []
    for line in proc.stderr:
        seen.append(line)
        if marker in line:
            return
    raise LabError(f"process exited before '{marker}': {''.join(seen)[-2000:]}")


@dataclass(frozen=True, slots=True)
class PairRun:
    """What one lab run asks for."""

    codec: str = "eds"
    k: int = 10
    seconds: float = 5.0
    margin_ms: float = 5.0
    """The daemons' playout margin (their --margin-ms)."""
    seed: int = 0
    log_dir: str | None = None
    env: str = "medium"


def run_pair(lab: Lab, key_file: str, run: PairRun) -> dict[str, object]:
    """Run the teleoperator and the operator across the lab; returns both summaries (and the
    relay's counters when there is one)."""
    import json

    exe = hapnet_exe()
    port = 47100
    common = [
        "--codec", run.codec, "--k", str(run.k), "--key-file", key_file, "--json",
        "--margin-ms", _num(run.margin_ms),
    ]  # fmt: skip

    def log(role: str) -> list[str]:
        return ["--log", os.path.join(run.log_dir, f"{role}.mcap")] if run.log_dir else []

    to_args = [*exe, "teleoperator", "--listen", f"{lab.to_ip}:{port}", "--env", run.env]
    relay = None
    if lab.uses_relay:
        relay = lab.spawn(
            lab.op_ns,
            [
                *exe, "impair", "--listen", f"127.0.0.1:{port + 1}",
                "--forward", f"{lab.to_ip}:{port}", "--forward-from", f"{lab.op_ip}:0",
                *impair_args(lab.profile, run.seed), "--json",
            ],
        )  # fmt: skip
        _wait_line(relay, "impair relaying")
        op_listen, op_peer = f"127.0.0.1:{port}", f"127.0.0.1:{port + 1}"
    else:
        op_listen, op_peer = f"{lab.op_ip}:{port}", f"{lab.to_ip}:{port}"
        to_args += ["--peer", op_listen]
    # The teleoperator listens before the operator starts, and runs until the operator's run of
    # --seconds is over (then SIGTERM): on a busy machine a start-up can take seconds, and an
    # operator started beside it spent a short run handshaking with nobody (such a run now
    # fails, as it should, instead of passing with nothing measured).
    to = lab.spawn(lab.to_ns, [*to_args, *common, *log("teleoperator")])
    _wait_line(to, "listening on")
    op_args = ["operator", "--listen", op_listen, "--peer", op_peer, "--seconds", _num(run.seconds)]
    op = lab.spawn(lab.op_ns, [*exe, *op_args, *common, *log("operator")])
    _wait_line(op, "listening on")
    result: dict[str, object] = {"profile": lab.profile.name, "notes": list(lab.notes)}
    for role, proc in (("operator", op), ("teleoperator", to)):
        if role == "teleoperator":
            proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=run.seconds + 60)
        if proc.returncode != 0:
            raise LabError(f"{role} exited with {proc.returncode}: {err[-2000:]}")
        result[role] = json.loads(out)
    if relay is not None:
        relay.send_signal(signal.SIGTERM)
        out, err = relay.communicate(timeout=30)
        if relay.returncode != 0:
            raise LabError(f"hapnet impair exited with {relay.returncode}: {err[-2000:]}")
        result["relay"] = json.loads(out)
    return result
