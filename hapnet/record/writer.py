"""The log writer process: framed records in on stdin, one MCAP file out.

Run by :class:`~hapnet.record.sink.McapSink` as ``python -m hapnet.record.writer FD``, with the
log file already created by the daemon and passed as file descriptor ``FD``. JSON serialisation,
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

import json
import os
import select
import signal
import struct
import sys
import time
from typing import IO, Any

import msgpack
from mcap.writer import CompressionType, Writer

from hapnet.record.records import Record
from hapnet.record.schema import (
    MESSAGE_ENCODING,
    PROFILE,
    SCHEMA_ENCODING,
    SCHEMAS,
    config_schema,
)

FLUSH_INTERVAL_S = 1.0
"""A chunk is closed and flushed at least this often: what a SIGKILL of both processes can lose."""
CHUNK_SIZE = 4 << 20
"""A chunk also closes at this many uncompressed bytes (about 4 s of a 1-DoF raw log)."""
_LENGTH = struct.Struct("<I")


def pack_frame(records: list[Record]) -> bytes:
    """One input frame."""
    body: bytes = msgpack.packb(records, use_bin_type=True)
    return _LENGTH.pack(len(body)) + body


def unpack_frames(buffer: bytearray) -> list[list[Record]]:
    """Take every complete frame off the front of ``buffer``."""
    frames: list[list[Record]] = []
    while len(buffer) >= _LENGTH.size:
        (length,) = _LENGTH.unpack_from(buffer)
        end = _LENGTH.size + length
        if len(buffer) < end:
            break
        frames.append(msgpack.unpackb(bytes(buffer[_LENGTH.size : end]), raw=False))
        del buffer[:end]
    return frames


class LogWriter:
    """An MCAP file of hapnet topics: chunked, zstd-compressed, with message and chunk indexes."""

    def __init__(self, stream: IO[bytes], config: Record, chunk_size: int = CHUNK_SIZE) -> None:
        self._stream = stream
        self._writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="hapnet")
        self._channels: dict[str, int] = {}
        for topic, schema in {"/hapnet/config": config_schema(config[2]), **SCHEMAS}.items():
            schema_id = self._writer.register_schema(
                schema["title"], SCHEMA_ENCODING, json.dumps(schema).encode()
            )
            self._channels[topic] = self._writer.register_channel(
                topic, MESSAGE_ENCODING, schema_id
            )
        self.written = 0
        self.errors = 0
        """Records that could not be written (an unknown topic, a value JSON cannot hold)."""
        self.write([config])

    def write(self, records: list[Record]) -> None:
        """Add records to the open chunk."""
        for topic, log_time_ns, message in records:
            channel = self._channels.get(topic)
            try:
                data = json.dumps(message, allow_nan=False, separators=(",", ":")).encode()
            except (TypeError, ValueError):
                channel = None
            if channel is None:
                self.errors += 1
                continue
            self._writer.add_message(channel, log_time_ns, data, log_time_ns)
            self.written += 1

    def flush(self) -> None:
        """Close the open chunk and flush it to the file."""
        self._writer.flush()  # type: ignore[no-untyped-call]

    def finish(self) -> None:
        """Write the summary section and the footer; close the file."""
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._stream.close()


def serve(source_fd: int, writer_factory: Any) -> LogWriter:
    """Copy frames from ``source_fd`` into the writer until end of input; return the writer."""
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
                    writer = writer_factory(frame[0])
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
    """``python -m hapnet.record.writer FD``: prints ``ready``, and ``{"written": n, "errors": m}``
    at the end."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    stream = os.fdopen(int(argv[1]), "wb")
    print("ready", flush=True)  # imports done: the daemon starts ticking only after this
    writer = serve(sys.stdin.fileno(), lambda config: LogWriter(stream, config))
    print(json.dumps({"written": writer.written, "errors": writer.errors}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
