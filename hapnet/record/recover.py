"""``hapnet log recover``: a log cut short (SIGKILL, a power cut, a full disk) rewritten as a
complete MCAP file that any reader opens.

A daemon killed mid-run leaves a file without its summary section and footer, often with a
partial last chunk: the standard ``mcap`` reader's ``make_reader`` refuses it, and only a
streaming read gets the messages back (``hapnet replay`` does that itself). This reads the
damaged file as a stream, with CRCs checked, up to the last record that is whole, and writes
every schema, channel, metadata record and message into a new file with an index, a summary and
a footer. What was lost is said: the recovered file holds exactly the messages before the cut.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hapnet.errors import HapnetError
from hapnet.record.sink import LOG_MODE


class RecoverError(HapnetError):
    """The input is no MCAP log at all, or the output cannot be written."""


@dataclass(frozen=True, slots=True)
class Recovered:
    """What a recovery found."""

    messages: int
    channels: int
    complete: bool
    """The input was whole already (it had its footer)."""
    cut: str
    """Why the read stopped early (empty for a whole file)."""


def recover(source: Path, target: Path) -> Recovered:
    """Rewrite ``source`` (possibly truncated) as a complete MCAP file at ``target`` (which must
    not exist: nothing is overwritten)."""
    try:
        stream = source.open("rb")
    except OSError as exc:
        raise RecoverError(f"cannot open {source}: {exc.strerror}") from exc
    try:
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, LOG_MODE)
    except OSError as exc:
        stream.close()
        raise RecoverError(f"cannot create {target}: {exc.strerror}") from exc
    with stream, os.fdopen(fd, "wb") as out:
        return _copy(source, StreamReader(stream, validate_crcs=True), out)


def _copy(source: Path, reader: StreamReader, out: object) -> Recovered:
    writer = Writer(out, compression=CompressionType.ZSTD)  # type: ignore[arg-type]
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    messages, complete, cut, started = 0, False, "", False
    try:
        for record in reader.records:
            if isinstance(record, Header):
                writer.start(profile=record.profile, library=record.library or "hapnet")
                started = True
            elif isinstance(record, Schema) and record.id not in schemas:
                schemas[record.id] = writer.register_schema(
                    record.name, record.encoding, record.data
                )
            elif isinstance(record, Channel) and record.id not in channels:
                channels[record.id] = writer.register_channel(
                    record.topic,
                    record.message_encoding,
                    schemas.get(record.schema_id, 0),
                    dict(record.metadata),
                )
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channels:
                writer.add_message(
                    channels[record.channel_id],
                    record.log_time,
                    record.data,
                    record.publish_time,
                    record.sequence,
                )
                messages += 1
            elif isinstance(record, Footer):
                complete = True
    except (McapError, ValueError, KeyError, struct.error, EOFError) as exc:
        cut = f"{type(exc).__name__}: {exc}"[:200]
    if not started:
        raise RecoverError(f"{source} is not an MCAP log (no header)")
    writer.finish()  # type: ignore[no-untyped-call]
    return Recovered(messages, len(channels), complete, cut)
