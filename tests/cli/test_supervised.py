"""A daemon under supervision, on real processes (issue 24, items 5-7): systemd's notify socket
(owned by the test), exit codes a supervisor can act on, a --peer name that does not resolve yet,
atexit handlers, and the files a daemon makes or refuses."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path
from textwrap import dedent

import pytest

from tests.cli.test_sessions_udp import daemon, finish
from tests.procs import EXE, free_port, listening
from tests.results import assert_sessions_follow_stalls, load_result


def test_a_daemon_says_ready_and_pings_the_watchdog_from_its_tick_thread(
    key_file: Path, tmp_path: Path
) -> None:
    path = str(tmp_path / "notify")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(60)
    env = {**os.environ, "NOTIFY_SOCKET": path, "WATCHDOG_USEC": "200000"}
    proc = subprocess.Popen(
        [EXE, "teleoperator", "--key-file", str(key_file), "--json", "--realtime", "off"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        messages = [sock.recv(256).decode()]
        assert messages[0].startswith("READY=1\nSTATUS=teleoperator listening on 127.0.0.1:")
        while len(messages) < 4:  # the tick thread's pings, every 100 ms
            messages.append(sock.recv(256).decode())
        assert messages[1:] == ["WATCHDOG=1"] * 3
        proc.send_signal(signal.SIGSTOP)  # a hung tick thread: the pings stop
        sock.settimeout(0.5)
        queued = 0
        with pytest.raises(TimeoutError):
            while True:  # those sent before the stop may still be queued: a few, then silence
                assert sock.recv(256) == b"WATCHDOG=1"
                queued += 1
                assert queued < 10, "pings went on while the daemon was stopped"
    finally:
        proc.send_signal(signal.SIGCONT)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        sock.close()
    assert "Traceback" not in err


def test_a_run_whose_link_never_carried_data_both_ways_exits_1(key_file: Path) -> None:
    # Nobody answers: with --seconds the run is a failure a script or CI must see.
    op = daemon("operator", key_file, "--peer", f"127.0.0.1:{free_port()}", "--seconds", "1")
    summary, err = finish(op, rc=1)
    assert summary["link"]["both_ways_seen"] is False and summary["link"]["state"] == "down"
    assert "no session was established" in err


def test_exit_on_dead_link_ends_the_run_for_a_supervisor(key_file: Path) -> None:
    op = daemon("operator", key_file, "--peer", f"127.0.0.1:{free_port()}",
                "--exit-on-dead-link", "0.5")  # fmt: skip
    summary, err = finish(op, rc=1)
    assert "the link was down for 0.5 s (--exit-on-dead-link 0.5)" in err
    assert 0.5 <= summary["seconds"] < 5, "it ended the run, not a timeout"


def resolver_shim(tmp_path: Path, name: str, hosts: Path) -> dict[str, str]:
    """An environment whose getaddrinfo answers ``name`` from ``hosts`` (the address in it, or
    "Name or service not known" while it is empty or missing), so no DNS query leaves here."""
    (tmp_path / "sitecustomize.py").write_text(
        dedent(
            f"""
            import socket
            _real = socket.getaddrinfo
            def getaddrinfo(host, *args, **kwargs):
                if host == {name!r}:
                    try:
                        text = open({str(hosts)!r}).read().strip()
                    except OSError:
                        text = ""
                    if not text:
                        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")
                    host = text
                return _real(host, *args, **kwargs)
            socket.getaddrinfo = getaddrinfo
            """
        )
    )
    path = f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"
    return {**os.environ, "PYTHONPATH": path}


def test_a_peer_name_that_never_resolves_is_retried_and_the_run_fails_naming_it(
    key_file: Path, tmp_path: Path
) -> None:
    env = resolver_shim(tmp_path, "teleoperator.test", tmp_path / "hosts")
    done = subprocess.run(
        [EXE, "operator", "--key-file", str(key_file), "--peer", "teleoperator.test:47100",
         "--seconds", "1"],
        capture_output=True, text=True, env=env, timeout=60,
    )  # fmt: skip
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert "--peer teleoperator.test:47100: cannot resolve 'teleoperator.test'" in done.stderr
    assert "Name or service not known" in done.stderr and "retrying in 0.25 s" in done.stderr


def test_a_peer_name_that_does_not_resolve_yet_is_retried_then_found(
    key_file: Path, tmp_path: Path
) -> None:
    # The name resolves only once the test writes it into the shim's hosts file.
    hosts = tmp_path / "hosts"
    env = resolver_shim(tmp_path, "teleoperator.test", hosts)
    port = free_port()
    to = daemon("teleoperator", key_file, "--listen", f"127.0.0.1:{port}")
    listening(to)
    op = subprocess.Popen(
        [EXE, "operator", "--key-file", str(key_file), "--json",
         "--peer", f"teleoperator.test:{port}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    assert op.stderr is not None
    seen = ""
    while seen.count("retrying in") < 2:  # at least two attempts refused, each said
        line = op.stderr.readline()
        assert line, seen
        seen += line
    assert "--peer teleoperator.test:" in seen and "Name or service not known" in seen
    hosts.write_text("127.0.0.1\n")
    while "resolved" not in seen:
        line = op.stderr.readline()
        assert line, seen
        seen += line
    while "link both_ways" not in seen:  # found at the next HELLO: a session, data both ways
        line = op.stderr.readline()
        assert line, seen
        seen += line
    op.send_signal(signal.SIGTERM)
    out, err = op.communicate(timeout=60)
    to.send_signal(signal.SIGTERM)
    finish(to)
    summary = load_result(out)
    assert op.returncode == 0, err
    assert_sessions_follow_stalls(summary)
    assert summary["link"]["both_ways_seen"]


def test_atexit_handlers_run_before_the_fast_exit(key_file: Path, tmp_path: Path) -> None:
    # A device SDK often releases its hardware in an atexit handler.
    (tmp_path / "atexitdevice.py").write_text(
        dedent(
            f"""
            import atexit
            import numpy as np
            def _release():
                open({str(tmp_path / "released")!r}, "w").write("released")
            class Hand:
                def __init__(self, dof):
                    self.x = np.zeros(dof)
                def measure(self):
                    return self.x, self.x
                def actuate(self, force):
                    pass
            def hand(dof, period_s):
                atexit.register(_release)
                return Hand(dof)
            """
        )
    )
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    done = subprocess.run(
        [sys.executable, "-m", "hapnet.cli.main", "operator", "--key-file", str(key_file),
         "--peer", f"127.0.0.1:{free_port()}", "--device", "atexitdevice:hand", "--seconds",
         "0.3", "--realtime", "off"],
        capture_output=True, text=True, env=env, timeout=60,
    )  # fmt: skip
    assert done.returncode == 1  # nobody answered
    assert (tmp_path / "released").read_text() == "released"


def test_logs_are_private_and_a_directory_is_not_a_log(key_file: Path, tmp_path: Path) -> None:
    refused = subprocess.run(
        [EXE, "teleoperator", "--key-file", str(key_file), "--log", str(tmp_path), "--seconds",
         "0.2"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert refused.returncode == 2 and f"--log {tmp_path} is a directory" in refused.stderr
    log = tmp_path / "to.mcap"
    ran = subprocess.run(
        [EXE, "teleoperator", "--key-file", str(key_file), "--log", str(log), "--seconds", "0.2",
         "--realtime", "off"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert ran.returncode == 1, "no operator came"  # its log is written all the same
    assert log.stat().st_mode & 0o777 == 0o600


def test_a_key_file_that_is_a_device_is_refused_at_once(tmp_path: Path) -> None:
    done = subprocess.run(
        [EXE, "operator", "--key-file", "/dev/zero", "--peer", "127.0.0.1:9", "--seconds", "1"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2 and "--key-file /dev/zero is refused" in done.stderr
