"""The wire (pure): datagram encode and strict decode, authentication, replay window."""

from hapnet.wire.packet import (
    KEY_BYTES,
    MAX_DATAGRAM_BYTES,
    TAG_BYTES,
    VERSION,
    Datagram,
    DatagramType,
    decode,
    encode,
    parse_key,
)
from hapnet.wire.replay import ReplayWindow

__all__ = [
    "KEY_BYTES",
    "MAX_DATAGRAM_BYTES",
    "TAG_BYTES",
    "VERSION",
    "Datagram",
    "DatagramType",
    "ReplayWindow",
    "decode",
    "encode",
    "parse_key",
]
