"""hapnet impair on loopback: counters that add up, seeded reproducibility, the delay floor."""

from __future__ import annotations

import signal
import socket
import subprocess
import threading
import time
from typing import Any

import pytest

from tests.procs import EXE
from tests.results import load_result


def _echo_server() -> tuple[socket.socket, list[int], threading.Event]:
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    server.settimeout(0.2)
    seen: list[int] = []
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                data, addr = server.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:  # the test closed the socket first: the helper's run is over
                return
            seen.append(int.from_bytes(data[:4], "big"))
            server.sendto(data, addr)

    threading.Thread(target=serve, daemon=True).start()
    return server, seen, stop


def _relay_run(
    args: list[str], count: int = 400
) -> tuple[dict[str, Any], list[int], list[int], list[float]]:
    server, seen, stop = _echo_server()
    port = server.getsockname()[1]
    relay = subprocess.Popen(
        [
            EXE,
            "impair",
            "--listen",
            "127.0.0.1:0",
            "--forward",
            f"127.0.0.1:{port}",
            "--json",
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert relay.stderr is not None
    line = relay.stderr.readline()
    assert "impair relaying" in line, line
    listen = line.split()[2]
    host, relay_port = listen.rsplit(":", 1)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(0.05)
    sent_at: dict[int, float] = {}
    back: list[int] = []
    rtts: list[float] = []
    for i in range(count):
        sent_at[i] = time.monotonic()
        client.sendto(i.to_bytes(4, "big") + bytes(60), (host, int(relay_port)))
        time.sleep(0.001)
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        try:
            data = client.recv(2048)
        except TimeoutError:
            continue
        n = int.from_bytes(data[:4], "big")
        back.append(n)
        rtts.append((time.monotonic() - sent_at[n]) * 1e3)
    relay.send_signal(signal.SIGTERM)
    out, err = relay.communicate(timeout=10)
    stop.set()
    client.close()
    assert relay.returncode == 0, err
    server.close()
    return load_result(out), sorted(seen), back, rtts


def test_counters_add_up_and_a_seed_reproduces_the_losses() -> None:
    args = ["--loss", "0.2", "--loss-burst", "3", "--seed", "5"]
    summary, seen, back, _ = _relay_run(args)
    up, down = summary["up"], summary["down"]
    assert up["received"] == 400
    assert up["forwarded"] + up["lost"] == 400 and up["lost"] > 40
    assert len(seen) == up["forwarded"]
    assert down["received"] == len(seen)
    assert len(back) == down["forwarded"] == down["received"] - down["lost"]
    _again, seen_again, _, _ = _relay_run(args)
    assert seen_again == seen, "same seed, same datagrams lost"
    _other, seen_other, _, _ = _relay_run(["--loss", "0.2", "--loss-burst", "3", "--seed", "6"])
    assert seen_other != seen


def test_delay_is_a_floor_and_jitter_keeps_order() -> None:
    summary, _seen, back, rtts = _relay_run(["--delay-ms", "20", "--jitter-ms", "5"], count=200)
    assert len(back) == 200 and summary["up"]["lost"] == 0
    assert min(rtts) >= 2 * 15, "each way at least delay − jitter"
    assert back == sorted(back), "jitter alone does not reorder (FIFO, like a real path)"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--loss", "1.5"], "--loss 1.5 is out of range"),
        (["--jitter-ms", "5"], "--jitter-ms 5 is out of range"),
        (["--loss-burst", "0.5"], "link.loss_burst"),
    ],
)
def test_bad_options_name_the_field(args: list[str], message: str) -> None:
    done = subprocess.run(
        [EXE, "impair", "--listen", "127.0.0.1:0", "--forward", "127.0.0.1:9", *args],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert done.returncode != 0 and message in done.stderr


def test_a_forward_name_that_does_not_resolve_is_a_usage_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import socket as socket_module

    from click.testing import CliRunner
    from hapnet.cli.main import main

    real = socket_module.getaddrinfo

    def no_such_name(host: str, *args: object, **kwargs: object) -> object:
        if host == "teleoperator.example":  # never asked of a real resolver
            raise socket_module.gaierror(socket_module.EAI_NONAME, "Name or service not known")
        return real(host, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(socket_module, "getaddrinfo", no_such_name)
    args = ["impair", "--listen", "127.0.0.1:0", "--forward", "teleoperator.example:47100"]
    result = CliRunner().invoke(main, [*args, "--seconds", "0.1"])
    assert result.exit_code == 2
    assert "--forward teleoperator.example:47100: cannot resolve" in result.output
