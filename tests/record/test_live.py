"""The live view: a WebSocket client subscribes to a running daemon and gets its channels, with
the log's schemas; events come as foxglove.Log too; a bad --foxglove is refused at start."""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import struct
import subprocess
import sys
import time
from typing import Any

import pytest
import websockets

from hapnet.record.schema import FOXGLOVE_LOG_SCHEMA, SCHEMAS

pytestmark = pytest.mark.slow

EXE = [sys.executable, "-m", "hapnet.cli.main"]
SUBPROTOCOL = "foxglove.sdk.v1"
"""What foxglove-sdk 0.30's server speaks."""
MESSAGE_DATA = 0x01
"""The server's binary opcode for a message: then u32 subscription id, u64 log time."""
TOPICS = [
    "/hapnet/signals",
    "/hapnet/energy",
    "/hapnet/stats",
    "/hapnet/events",
    "/hapnet/events/log",
]


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def _watch(
    url: str, seconds: float
) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    """Connect, read the advertisement, subscribe to TOPICS, collect messages for ``seconds``."""
    for _ in range(50):  # the daemon may still be starting
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL])  # type: ignore[list-item]
            break
        except OSError:
            await asyncio.sleep(0.1)
    else:
        raise AssertionError(f"no server at {url}")
    async with ws:
        assert ws.subprotocol == SUBPROTOCOL
        channels: dict[str, Any] = {}
        while not channels:
            message = json.loads(await asyncio.wait_for(ws.recv(), 5))
            if message["op"] == "advertise":
                channels = {c["topic"]: c for c in message["channels"]}
        subscriptions = [{"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(TOPICS)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        got: dict[str, list[dict[str, Any]]] = {t: [] for t in TOPICS}
        end = time.monotonic() + seconds
        # Until every topic has been seen (a busy machine may be slow), or a minute passed.
        while time.monotonic() < end or not all(got.values()):
            assert time.monotonic() < end + 60, {t: len(v) for t, v in got.items()}
            try:
                data = await asyncio.wait_for(ws.recv(), 1)
            except TimeoutError:
                continue
            if isinstance(data, bytes) and data[0] == MESSAGE_DATA:
                subscription, _ = struct.unpack_from("<IQ", data, 1)
                got[TOPICS[subscription]].append(json.loads(data[13:]))
    return channels, got


def test_a_client_subscribes_to_a_running_daemon() -> None:
    port = _free_tcp_port()
    daemon = subprocess.Popen(
        [
            *EXE,
            "loopback",
            "--seconds",
            "120",
            "--foxglove",
            f"127.0.0.1:{port}",
            "--realtime",
            "off",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip  (stopped by SIGTERM once the viewer has what it needs)
    try:
        channels, got = asyncio.run(_watch(f"ws://127.0.0.1:{port}", 2.5))
    finally:
        daemon.send_signal(signal.SIGTERM)
        _, err = daemon.communicate(timeout=60)
    assert daemon.returncode == 0, err
    assert f"serving live on ws://127.0.0.1:{port}" in err
    for topic in TOPICS:
        channel = channels[topic]
        assert channel["encoding"] == "json" and channel["schemaEncoding"] == "jsonschema"
        expected = FOXGLOVE_LOG_SCHEMA if topic.endswith("/log") else SCHEMAS[topic]
        assert json.loads(channel["schema"]) == expected, "the same schema as the MCAP file"
    signals = got["/hapnet/signals"]
    assert len(signals) > 100, "the 1 kHz signals stream live"
    assert {"tick", "position_m", "force_n", "wave_in", "safe"} <= set(signals[-1])
    assert got["/hapnet/energy"] and got["/hapnet/stats"], "energy every tick, stats each second"
    # Subscribed after the session started, so its events may have passed; those that came
    # came as foxglove.Log too, one for one, in order. The window may open or close between an
    # event and its log record, so each list may have one more at either end.
    logs = got["/hapnet/events/log"]
    assert all({"timestamp", "level", "message", "name"} <= set(log) for log in logs)
    from_events = [f"tick {e['tick']}: {e['kind']}: {e['reason']}" for e in got["/hapnet/events"]]
    assert _equal_but_for_the_ends([log["message"] for log in logs], from_events)


def _equal_but_for_the_ends(a: list[str], b: list[str]) -> bool:
    """True when ``a`` and ``b`` are the same sequence once at most one item is cut from either
    end of each (what a subscription window opening or closing mid-pair leaves)."""
    cuts = [(h, t) for h in (0, 1) for t in (0, 1)]
    return any(a[ha : len(a) - ta] == b[hb : len(b) - tb] for ha, ta in cuts for hb, tb in cuts)


def test_a_port_in_use_is_refused_at_start() -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        done = subprocess.run(
            [*EXE, "loopback", "--seconds", "1", "--foxglove", f"127.0.0.1:{port}"],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    assert done.returncode == 1
    assert f"cannot open --foxglove 127.0.0.1:{port}" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_bad_foxglove_address_is_a_usage_error() -> None:
    done = subprocess.run(
        [*EXE, "loopback", "--foxglove", "nowhere"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2 and "--foxglove nowhere" in done.stderr
