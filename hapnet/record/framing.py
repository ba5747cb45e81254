"""The pipe between a daemon and its log writer process: length-prefixed msgpack frames, one
per tick's batch of records. Its own module so that the daemon, which only packs, never imports
the MCAP library (only the writer process needs it: 18 ms of a daemon's start here)."""

from __future__ import annotations

import struct

import msgpack

from hapnet.record.records import Record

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
