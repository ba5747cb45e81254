"""The log writer process: framed records in on stdin, one MCAP file and a live view out.

Run by :class:`~hapnet.record.sink.McapSink` as ``python -m hapnet.record.writer FD [HOST:PORT]``,
with the log file already created by the daemon and passed as file descriptor ``FD`` (``-``: no
file), and with ``HOST:PORT`` a Foxglove WebSocket server (``foxglove-sdk``, subprotocol
``foxglove.sdk.v1``) serving the same channels, with the same schemas, live. The server runs here,
in the writer's process and its own threads, so a slow or absent viewer costs the daemon's tick
nothing beyond what a log costs: the records it hands over without blocking. JSON serialisation,
chunking and zstd compression happen here, in their own process, so they never hold the daemon's
GIL (a writer thread did, and stretched the daemon's ticks to 20 ms while a chunk closed).

Input frames: a 4-byte little-endian length, then a msgpack array of records
``[topic, log_time_ns, message]``; the first frame holds only the ``/hapnet/config`` record, whose
keys give that channel's schema. The writer closes a chunk and flushes the file every
``FLUSH_INTERVAL_S``; at end of input (the daemon closed the pipe, or died) it writes the summary
and indexes and exits. It ignores SIGINT and SIGTERM, which a terminal or systemd sends to the
whole process group: the daemon decides when logging ends, by closing the pipe after its last
records.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import json
import os
import select
import signal
import sys
import time
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from hapnet.record.framing import unpack_frames
from hapnet.record.records import Record
from hapnet.record.schema import (
    EVENTS_LOG_TOPIC,
    FOXGLOVE_LOG_SCHEMA,
    MESSAGE_ENCODING,
    PROFILE,
    SCHEMA_ENCODING,
    SCHEMAS,
    config_schema,
    event_log,
)

FLUSH_INTERVAL_S = 1.0
"""A chunk is closed and flushed at least this often: what a SIGKILL of both processes can lose."""
CHUNK_SIZE = 4 << 20
"""A chunk also closes at this many uncompressed bytes (about 4 s of a 1-DoF raw log)."""


def _schemas(config: Record) -> dict[str, dict[str, Any]]:
    """Every channel's schema: the config's (from its values), the topics', foxglove.Log's."""
    return {
        "/hapnet/config": config_schema(config[2]),
        **SCHEMAS,
        EVENTS_LOG_TOPIC: FOXGLOVE_LOG_SCHEMA,
    }


_HANDSHAKE_BYTES_TOPICS = frozenset({"/hapnet/handshake", "/hapnet/rx"})
_HANDSHAKE_TYPE_BYTES = frozenset({1, 2, 4, 5})
"""HELLO, RESPONSE, COOKIE, COOKIE_HELLO (PROTOCOL.md; tests/record/test_writer.py holds these to
``hapnet.wire.MessageType``: this process does not import the wire)."""


def _carries_a_handshake(message: Any) -> bool:
    """Whether a ``/hapnet/handshake`` or ``/hapnet/rx`` message holds a handshake datagram's
    bytes (its ``datagram`` field, base64: the type is its second byte)."""
    if not isinstance(message, dict) or not isinstance(message.get("datagram"), str):
        return False
    try:
        head = base64.b64decode(message["datagram"][:4])
    except (binascii.Error, ValueError):
        return True  # unreadable: keep it off the live view
    return len(head) < 2 or head[1] in _HANDSHAKE_TYPE_BYTES


class LiveView:
    """A Foxglove WebSocket server with one JSON channel per topic (``foxglove-sdk``)."""

    def __init__(self, address: str) -> None:
        import foxglove  # the live extra: only this process needs it

        self._foxglove = foxglove
        host, _, port = address.rpartition(":")
        self.server = foxglove.start_server(name="hapnet", host=host.strip("[]"), port=int(port))
        self._channels: dict[str, Any] = {}

    def open_channels(self, schemas: dict[str, dict[str, Any]]) -> None:
        """One JSON channel per topic, with its schema (once the config record came)."""
        foxglove = self._foxglove
        self._channels = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(
                    name=schema["title"], encoding=SCHEMA_ENCODING, data=json.dumps(schema).encode()
                ),
                message_encoding=MESSAGE_ENCODING,
            )
            for topic, schema in schemas.items()
        }

    def add(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Publish one message (the server drops it when nobody subscribes)."""
        self._channels[topic].log(data, log_time=log_time_ns)

    def stop(self) -> None:
        """Close the server."""
        self.server.stop()


class LogWriter:
    """An MCAP file of hapnet topics (chunked, zstd-compressed, with message and chunk indexes,
    the configuration also as MCAP metadata), and/or the same records served live."""

    def __init__(
        self,
        stream: IO[bytes] | None,
        config: Record,
        chunk_size: int = CHUNK_SIZE,
        live: LiveView | None = None,
    ) -> None:
        self._stream = stream
        self._live = live
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        schemas = _schemas(config)
        if live is not None:
            live.open_channels(schemas)
        if stream is not None:
            self._writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            self._writer.start(profile=PROFILE, library="hapnet")
            for topic, schema in schemas.items():
                schema_id = self._writer.register_schema(
                    schema["title"], SCHEMA_ENCODING, json.dumps(schema).encode()
                )
                self._channels[topic] = self._writer.register_channel(
                    topic, MESSAGE_ENCODING, schema_id
                )
            self._writer.add_metadata("hapnet.config", {k: str(v) for k, v in config[2].items()})
        self._known = set(schemas)
        self._name = str(config[2].get("role", "hapnet"))
        self.written = 0
        self.errors = 0
        """Records that could not be written (an unknown topic, a value JSON cannot hold)."""
        self.live_errors = 0
        """Records the live view could not publish (the file has them)."""
        self.write([config])

    def write(self, records: list[Record]) -> None:
        """Add records to the open chunk and publish them; each event also as a foxglove.Log."""
        for topic, log_time_ns, message in records:
            written = self._add(topic, log_time_ns, message)
            if written and topic == "/hapnet/events" and isinstance(message, dict):
                self._add(
                    EVENTS_LOG_TOPIC, log_time_ns, event_log(log_time_ns, message, self._name)
                )

    def _add(self, topic: str, log_time_ns: int, message: Any) -> bool:
        try:
            data = json.dumps(message, allow_nan=False, separators=(",", ":")).encode()
        except (TypeError, ValueError):
            topic = ""
        if topic not in self._known:
            self.errors += 1
            return False
        if self._writer is not None:
            self._writer.add_message(self._channels[topic], log_time_ns, data, log_time_ns)
        if self._live is not None:
            try:
                if topic in _HANDSHAKE_BYTES_TOPICS and _carries_a_handshake(message):
                    # Captured handshake bytes could be replayed at a teleoperator: the file
                    # keeps them, the unauthenticated live view does not.
                    safe = {k: v for k, v in message.items() if k != "datagram"}
                    data = json.dumps(safe, allow_nan=False, separators=(",", ":")).encode()
                self._live.add(topic, log_time_ns, data)
            except Exception:  # the viewer's side must never cost the file its records
                self.live_errors += 1
        self.written += 1
        return True

    def flush(self) -> None:
        """Close the open chunk and flush it to the file."""
        if self._writer is not None:
            self._writer.flush()  # type: ignore[no-untyped-call]

    def finish(self) -> None:
        """Write the summary section and the footer; close the file and the live view."""
        if self._writer is not None:
            self._writer.finish()  # type: ignore[no-untyped-call]
        if self._stream is not None:
            self._stream.close()
        if self._live is not None:
            self._live.stop()


class WriterFailedError(Exception):
    """The file could not be written (``No space left on device``...): the writer stops."""

    def __init__(self, writer: LogWriter | None, reason: str) -> None:
        super().__init__(reason)
        self.writer = writer
        self.reason = reason


def serve(source_fd: int, writer_factory: Any) -> LogWriter:
    """Copy frames from ``source_fd`` into the writer until end of input; return the writer.
    Raises :class:`WriterFailedError` when the file cannot be written (the disk is full)."""
    _CURRENT[0] = None
    try:
        return _serve(source_fd, writer_factory)
    except OSError as exc:
        raise WriterFailedError(_CURRENT[0], exc.strerror or str(exc)) from None


_CURRENT: list[LogWriter | None] = [None]
"""The writer being served (for the counts of a failure report)."""


def _serve(source_fd: int, writer_factory: Any) -> LogWriter:
    buffer = bytearray()
    writer: LogWriter | None = None
    next_flush = time.monotonic() + FLUSH_INTERVAL_S
    while True:
        ready, _, _ = select.select([source_fd], [], [], max(0.0, next_flush - time.monotonic()))
        data = os.read(source_fd, 1 << 20) if ready else None
        if data is not None:
            buffer += data
            for frame in unpack_frames(buffer):
                if writer is None:
                    writer = _CURRENT[0] = writer_factory(frame[0])
                    writer.write(frame[1:])
                else:
                    writer.write(frame)
        if writer is not None and (not data or time.monotonic() >= next_flush):
            writer.flush()
            next_flush = time.monotonic() + FLUSH_INTERVAL_S
        if data == b"":
            break
    if writer is None:
        raise SystemExit("hapnet log writer: no config record before end of input")
    writer.finish()
    return writer


def main(argv: list[str]) -> int:
    """``python -m hapnet.record.writer FD|- [HOST:PORT]``: prints ``ready`` (or ``error: ...``
    when the live view cannot start), and ``{"written": n, "errors": m}`` at the end."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    stream = None if argv[1] == "-" else os.fdopen(int(argv[1]), "wb")
    live = None
    if len(argv) > 2:  # bind now: a port in use is the daemon's error at start, not later
        try:
            live = LiveView(argv[2])
        except ImportError:
            print("error: --foxglove needs foxglove-sdk: pip install 'hapnet[live]'", flush=True)
            return 1
        except Exception as exc:  # the SDK's bind error: named for the daemon to print
            print(f"error: cannot serve --foxglove {argv[2]}: {exc}", flush=True)
            return 1
    print("ready", flush=True)  # imports done: the daemon starts ticking only after this
    try:
        writer = serve(sys.stdin.fileno(), lambda config: LogWriter(stream, config, live=live))
    except WriterFailedError as failed:
        # The daemon goes on without its log; it reads this line when its next write finds the
        # pipe closed, and says why in one headline. No traceback.
        done = failed.writer
        _report({"written": done.written if done else 0, "errors": done.errors if done else 0,
                 "failure": failed.reason})  # fmt: skip
        return 3
    _report({"written": writer.written, "errors": writer.errors})
    return 0


def _report(counts: dict[str, Any]) -> None:
    """The last line for the daemon; quietly nothing if it is gone (a broken pipe at exit)."""
    try:
        print(json.dumps(counts), flush=True)
    except (BrokenPipeError, OSError):
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115  # the interpreter's own flush


if __name__ == "__main__":
    sys.exit(main(sys.argv))
