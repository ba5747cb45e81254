"""What supervision and hostile files need, without a daemon: systemd's notify protocol on a
socket the test owns, key files that are not regular files, configs too large, values echoed."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest

from hapnet.aio.notify import Notifier
from hapnet.aio.resolver import literal_address
from hapnet.config import CONFIG_MAX_BYTES, load_config
from hapnet.errors import ConfigError, ConfigFileError
from hapnet.keys import generate_key_file, load_key_file
from hapnet.record.report import combined, verdict


@pytest.fixture
def notify_socket(tmp_path: Path) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "notify"))
    sock.settimeout(5)
    return sock


def test_ready_and_watchdog_pings_reach_the_notify_socket(
    notify_socket: socket.socket, tmp_path: Path
) -> None:
    env = {"NOTIFY_SOCKET": str(tmp_path / "notify"), "WATCHDOG_USEC": "2000000"}
    notifier = Notifier(env)
    assert notifier.enabled and notifier.watchdog_interval_ns == 1_000_000_000  # half of it
    assert notifier.send("READY=1")
    assert notify_socket.recv(64) == b"READY=1"
    notifier.ping(0)
    notifier.ping(999_999_999)  # not due yet: nothing sent
    notifier.ping(1_000_000_000)
    assert notify_socket.recv(64) == b"WATCHDOG=1"
    assert notify_socket.recv(64) == b"WATCHDOG=1"
    notify_socket.setblocking(False)
    with pytest.raises(BlockingIOError):
        notify_socket.recv(64)
    notifier.close()


def test_without_systemd_every_call_is_a_no_op_and_another_pids_watchdog_is_not_ours() -> None:
    assert not Notifier({}).enabled and not Notifier({}).send("READY=1")
    assert Notifier({"NOTIFY_SOCKET": "/x", "WATCHDOG_USEC": "1000", "WATCHDOG_PID": "1"})\
        .watchdog_interval_ns is None  # fmt: skip
    abstract = Notifier({"NOTIFY_SOCKET": "@hapnet-test"})
    assert abstract.address == b"\0hapnet-test"


def test_a_notify_socket_that_is_gone_is_counted_not_raised(tmp_path: Path) -> None:
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    assert not notifier.send("READY=1") and notifier.errors == 1


def test_key_files_that_are_not_small_regular_files_are_refused_by_name(tmp_path: Path) -> None:
    key = tmp_path / "link.key"
    generate_key_file(key)
    secret = key.read_text().strip()
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo, 0o600)
    link = tmp_path / "link"
    link.symlink_to(key)
    big = tmp_path / "big.key"
    big.write_text(secret + "\n" * 5000)
    big.chmod(0o600)
    cases = {
        "/dev/zero": "a regular file",
        str(fifo): "a regular file",  # at once: O_NONBLOCK, no wait for a writer
        str(link): "not a symbolic link",
        str(big): "a key file of 65 bytes",
    }
    for path, reason in cases.items():
        with pytest.raises(ConfigError, match=reason) as info:
            load_key_file(path)
        assert info.value.field == "key_file" and secret[:8] not in str(info.value)
    assert len(load_key_file(key)) == 32


def test_a_bad_key_never_echoes_its_bytes(tmp_path: Path) -> None:
    bad = tmp_path / "bad.key"
    bad.write_text("deadbeef" * 4 + "\n")  # 32 hex digits: half a key
    bad.chmod(0o600)
    with pytest.raises(ConfigError) as info:
        load_key_file(bad)
    assert "deadbeef" not in str(info.value)


def test_a_config_over_1_mib_is_refused_before_it_is_parsed(tmp_path: Path) -> None:
    path = tmp_path / "huge.toml"
    path.write_bytes(b"# " + b"x" * CONFIG_MAX_BYTES + b"\n")
    with pytest.raises(ConfigFileError, match="larger than 1 MiB"):
        load_config(path, "operator", {})


def test_an_echoed_bad_value_is_cut_to_80_characters() -> None:
    with pytest.raises(ConfigError) as info:
        load_config(None, "operator", {"env": "x" * 5000})
    message = str(info.value)
    assert "(5002 characters)" in message and len(message) < 400


def test_a_peer_written_as_an_address_that_is_none_is_refused_not_looked_up() -> None:
    assert literal_address("10.0.0.1") and literal_address("::1")
    assert not literal_address("teleoperator.lab")
    for typo in ("10.0.0.300", "fe80::g1"):
        with pytest.raises(ConfigError, match="an IPv4 or IPv6 address"):
            literal_address(typo)


def test_a_passivity_verdict_is_unknown_when_records_were_dropped() -> None:
    assert verdict(True, 0) is True and verdict(False, 0) is False
    assert verdict(True, 3) is None, "no negative margin logged, but ticks are missing"
    assert verdict(False, 3) is False, "a negative margin logged is known"
    assert combined([True, None]) is None and combined([None, False]) is False
    assert combined([True, True]) is True
