"""hapnet datagrams, version 3 (PROTOCOL.md documents the bytes).

Every datagram starts with ``version`` (3) and ``type``; then:

* ``HELLO`` (1) and ``RESPONSE`` (2): a 4-byte hello id, the Noise ``NNpsk0`` message
  (:mod:`hapnet.wire.noise`), whose payload is a msgpack :class:`HandshakePayload`, and ``mac1``:
  a 16-byte keyed BLAKE2b over everything before it, keyed from the PSK (WireGuard's ``mac1``),
  so a forged handshake message is refused for the cost of one hash, before any Noise work.
* ``COOKIE`` (4): a responder under load answers a HELLO with a cookie instead of a DH: the
  HELLO's id, a 12-byte random nonce and a 16-byte cookie sealed with ChaCha20-Poly1305 under a
  key from the PSK, with the HELLO's ``mac1`` as associated data (WireGuard's cookie reply).
* ``COOKIE_HELLO`` (5): a HELLO whose sender holds a cookie: the HELLO's bytes (type 5), then
  ``mac2``, a 16-byte keyed BLAKE2b under the cookie over everything before it. The cookie is a
  keyed hash of the sender's address under a secret the responder changes every 2 minutes, so
  a valid ``mac2`` proves that the sender receives at its address (a spoofed flood cannot).
  Types 4 and 5 came after version 3's first release, in version 3: a peer without them
  refuses them as an unknown type, and a responder sends a cookie only under load.
* ``DATA`` (3): a 4-byte session id and an 8-byte sequence number in the clear, then the msgpack
  frame body sealed with ChaCha20-Poly1305 under the direction's session key, with the sequence
  number as the nonce and the 14 header bytes as associated data. Besides the frame, the body
  carries what the peer needs to judge the link from its own side (:class:`LinkFlags`, and the
  newest sequence number received from it): version 3's addition to version 2.

Decoding is strict and cheap first: size, version and type, then (in the session layer) the
session lookup, then the AEAD, and only then msgpack with exact types, ranges, lengths, finite
floats, non-negative energies and aligned frames. Anything else raises
:class:`~hapnet.errors.WireError` and nothing else: any bytes either decode or raise that one error
(h11's fuzz invariant, tested with hypothesis).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from typing import NamedTuple

import msgpack
import numpy as np
from cryptography.exceptions import InvalidTag
from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305

from hapnet.core.codecs import FrameMode, codec_by_wire_id, get_codec
from hapnet.core.codecs.base import Frame
from hapnet.core.mm.budget import Budget
from hapnet.errors import WireError
from hapnet.wire.noise import AEAD_TAG_BYTES, DH_BYTES, nonce

VERSION = 3
KEY_BYTES = 32
TAG_BYTES = AEAD_TAG_BYTES
MAX_DATAGRAM_BYTES = 1400
"""Fits one Ethernet MTU with IP and UDP headers: the largest datagram sent or accepted."""
UDP_IP_HEADER_BYTES = 28
"""IPv4 (20) and UDP (8) headers: what a datagram costs on the wire beyond its payload."""
MAX_DOF = 64
PROLOGUE = b"hapnet wire v3"
"""Mixed into every handshake (Noise's prologue): a peer of another protocol never agrees."""
_V1_FIRST_BYTE = 0x9E
"""Version 1 datagrams were a bare msgpack array of 14 fields."""
_U32 = (1 << 32) - 1
_U63 = (1 << 63) - 1
_BODY_FIELDS = 12
_DATA_HEADER = struct.Struct(">BBIQ")
_HANDSHAKE_HEADER = struct.Struct(">BBI")
DATA_HEADER_BYTES = _DATA_HEADER.size
HANDSHAKE_HEADER_BYTES = _HANDSHAKE_HEADER.size
MAC1_BYTES = 16
_MAC1_PERSON = b"hapnet-v3-mac1"
MAC2_BYTES = 16
COOKIE_BYTES = 16
COOKIE_NONCE_BYTES = 12
COOKIE_MESSAGE_BYTES = HANDSHAKE_HEADER_BYTES + COOKIE_NONCE_BYTES + COOKIE_BYTES + TAG_BYTES
"""50 bytes: smaller than the HELLO it answers (at least 70), so a cookie reply to a spoofed
source amplifies nothing."""
_COOKIE_PERSON = b"hapnet-v3-cook"


class LinkFlags(IntFlag):
    """What a DATA datagram says about its sender's side of the link (field 10 of the body).

    The sender sets them from its own state only, never from the peer's flags, so two sides
    that each go safe because the other said so cannot hold each other there: a side keeps
    sending DATA in its safe state, so its peer hears it and clears ``DEAF``.
    """

    DEAF = 1
    """The sender hears nothing from this peer: no authentic DATA of the session within its
    watchdog time (or none yet). Its device is then in its safe state."""
    SAFE = 2
    """The sender's device is in its safe state for a reason of its own (its watchdog, a device
    fault): it does not follow or display what this peer sends."""
    CLOSING = 4
    """The sender is stopping: this is its last datagram, and the silence after it is expected."""


_FLAG_BITS = int(LinkFlags.DEAF | LinkFlags.SAFE | LinkFlags.CLOSING)
_MAX_MODE = int(max(FrameMode))


class MessageType(IntEnum):
    """Wire values for the datagram type; never renumber."""

    HELLO = 1
    """Initiator (operator) → responder: Noise ``-> psk, e`` with the initiator's parameters."""
    RESPONSE = 2
    """Responder → initiator: Noise ``<- e, ee`` with the responder's link parameters."""
    DATA = 3
    """One codec frame of one wave path, sealed under the direction's session key."""
    COOKIE = 4
    """Responder → initiator, under load: a cookie for the HELLO's source address, instead of
    an answer (no Noise work)."""
    COOKIE_HELLO = 5
    """A HELLO carrying ``mac2`` under a cookie: proof that its sender receives at its address."""


HELLO_TYPES = frozenset({MessageType.HELLO, MessageType.COOKIE_HELLO})

_DATA_LEAD = bytes([VERSION, MessageType.DATA])
"""A DATA datagram's first two bytes: :func:`peek` tests for it first."""


@dataclass(frozen=True, slots=True)
class LinkParams:
    """What both sides must agree on, carried in both handshake messages."""

    version: int
    codec: int
    """Codec wire id."""
    k: int
    dof: int
    b_n_s_per_m: float
    """Wave impedance b, N·s/m."""
    fs_hz: float

    def describe(self, name: str) -> str:
        """One field, as a user would write it (``k = 20``, ``codec = ids``)."""
        value = getattr(self, name)
        if name == "codec":
            spec = codec_by_wire_id(value)
            return f"codec = {spec.name if spec else value}"
        label = {"b_n_s_per_m": "b", "version": "wire version"}.get(name, name)
        return f"{label} = {value:g}" if isinstance(value, float) else f"{label} = {value}"


PARAM_FIELDS = ("version", "codec", "k", "dof", "b_n_s_per_m", "fs_hz")


def mismatch(ours: LinkParams, theirs: LinkParams) -> str | None:
    """``peer has k = 20; this side k = 10`` for every differing field, or None if they agree."""
    fields = [n for n in PARAM_FIELDS if getattr(ours, n) != getattr(theirs, n)]
    if not fields:
        return None
    return "; ".join(f"peer has {theirs.describe(n)}; this side {ours.describe(n)}" for n in fields)


RESENT = " (a re-sent log)"
"""Appended to the role of a side that re-sends a log (``hapnet replay --send``): a daemon
refuses such a peer by name unless it was started with ``--accept-resent`` (PROTOCOL.md)."""
ROLE_IDS = {
    "operator": 1,
    "teleoperator": 2,
    "operator" + RESENT: 3,
    "teleoperator" + RESENT: 4,
}
_ROLE_NAMES = {v: k for k, v in ROLE_IDS.items()}


@dataclass(frozen=True, slots=True)
class HandshakePayload:
    """The encrypted payload of HELLO and RESPONSE."""

    role: str
    params: LinkParams
    timestamp_ns: int
    """Sender's wall clock (Unix ns) when sent; the responder refuses hellos not newer than the
    newest it answered while its session is alive (WireGuard's TAI64N rule, without clock sync)."""

    def pack(self) -> bytes:
        p = self.params
        packed: bytes = msgpack.packb(
            [
                ROLE_IDS[self.role],
                p.version,
                p.codec,
                p.k,
                p.dof,
                float(p.b_n_s_per_m),
                float(p.fs_hz),
                self.timestamp_ns,
            ],
            use_bin_type=True,
        )
        return packed

    @classmethod
    def unpack(cls, data: bytes) -> HandshakePayload:
        fields = _unpack(data, 8)
        role = _ROLE_NAMES.get(_int(fields[0], "role", 1, 4), "")
        version = _int(fields[1], "version", 0, 255)
        codec = _int(fields[2], "codec", 0, 255)
        k = _int(fields[3], "k", 1, 1_000_000)
        dof = _int(fields[4], "dof", 1, MAX_DOF)
        b = _float(fields[5], "b")
        fs = _float(fields[6], "fs_hz")
        timestamp = _int(fields[7], "timestamp_ns", 0, _U63)
        return cls(role, LinkParams(version, codec, k, dof, b, fs), timestamp)


class Datagram(NamedTuple):
    """One decoded DATA datagram."""

    session: int
    """The direction id: names the session and the direction the datagram travels (from the
    handshake hash; PROTOCOL.md's key schedule)."""
    seq: int
    """Per-session, per-direction sequence number, +1 per datagram (nonce and replay key)."""
    codec: int
    """Codec wire id."""
    k: int
    frame: Frame
    send_ns: int
    """Sender's clock when sent (only ever compared with the sender's own clock)."""
    echo_ns: int
    """The last ``send_ns`` the sender received from us (0: none yet)."""
    hold_ns: int
    """How long the sender held that echo before this send, for the round-trip estimate."""
    flags: int = 0
    """:class:`LinkFlags`: the sender's side of the link."""
    ack_seq: int = 0
    """The newest sequence number the sender has received from us this session, plus one
    (0: none yet): whether, and how far, the peer hears this side."""


_HANDSHAKE_TYPES = frozenset({MessageType.HELLO, MessageType.RESPONSE, MessageType.COOKIE_HELLO})


class Header:
    """What can be read of a datagram before any cryptography (read per datagram: a plain
    slotted class, half a frozen dataclass's cost to build)."""

    __slots__ = ("index", "seq", "type")

    def __init__(self, type: MessageType, index: int, seq: int) -> None:
        self.type = type
        self.index = index
        """DATA: the direction id; the handshake types and COOKIE: the hello id."""
        self.seq = seq
        """DATA: the sequence number; 0 otherwise."""

    def __repr__(self) -> str:
        return f"Header(type={self.type!r}, index={self.index}, seq={self.seq})"


def parse_key(data: bytes) -> bytes:
    """A key file's content: 64 hexadecimal digits (whitespace around them is ignored)."""
    text = data.decode("ascii", errors="replace").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a key is {2 * KEY_BYTES} hexadecimal digits ({KEY_BYTES} bytes)")
    return key


def peek(data: bytes) -> Header:
    """Size, version, type and the clear header fields: the cheapest rejection, no crypto."""
    if type(data) is bytes and len(data) <= MAX_DATAGRAM_BYTES and data[:2] == _DATA_LEAD:
        # The 1 kHz case first, with the same checks as below in the same order.
        if len(data) < DATA_HEADER_BYTES + TAG_BYTES + 1:
            raise WireError(f"size {len(data)}: too short for DATA")
        _, _, session, seq = _DATA_HEADER.unpack_from(data)
        if seq > _U63:
            raise WireError(f"seq {seq} exceeds 2^63 - 1")
        return Header(MessageType.DATA, session, seq)
    if not isinstance(data, bytes | bytearray | memoryview):
        raise WireError("not bytes")
    size = len(data)
    if size > MAX_DATAGRAM_BYTES:
        raise WireError(f"size {size} exceeds {MAX_DATAGRAM_BYTES}")
    if size < 2:
        raise WireError(f"size {size}: too short for a header")
    version, kind = data[0], data[1]
    if version != VERSION:
        if version == _V1_FIRST_BYTE:
            raise WireError(
                f"a wire v1 datagram (hapnet before the handshake); this build speaks v{VERSION}",
                "bad_version",
            )
        if 1 <= version < 16 and kind in set(MessageType):
            raise WireError(f"wire version {version}; this build speaks {VERSION}", "bad_version")
        raise WireError(f"first byte {version:#04x} is no hapnet version")
    if kind == MessageType.DATA:
        if size < DATA_HEADER_BYTES + TAG_BYTES + 1:
            raise WireError(f"size {size}: too short for DATA")
        _, _, session, seq = _DATA_HEADER.unpack_from(data)
        if seq > _U63:
            raise WireError(f"seq {seq} exceeds 2^63 - 1")
        return Header(MessageType.DATA, session, seq)
    if kind in _HANDSHAKE_TYPES:
        least = HANDSHAKE_HEADER_BYTES + DH_BYTES + TAG_BYTES + MAC1_BYTES
        if kind == MessageType.COOKIE_HELLO:
            least += MAC2_BYTES
        if size < least:
            raise WireError(f"size {size}: too short for a handshake message")
        _, _, hello_id = _HANDSHAKE_HEADER.unpack_from(data)
        return Header(MessageType(kind), hello_id, 0)
    if kind == MessageType.COOKIE:
        if size != COOKIE_MESSAGE_BYTES:
            raise WireError(f"size {size}: a cookie reply is {COOKIE_MESSAGE_BYTES} bytes")
        _, _, hello_id = _HANDSHAKE_HEADER.unpack_from(data)
        return Header(MessageType.COOKIE, hello_id, 0)
    raise WireError(f"type {kind} unknown")


def mac1_key(psk: bytes) -> bytes:
    """The ``mac1`` key: BLAKE2b-256 of the PSK under its own personalisation (WireGuard keys it
    from the responder's static key; hapnet's only long-term secret is the PSK)."""
    return hashlib.blake2b(psk, digest_size=32, person=_MAC1_PERSON).digest()


def _mac1(key: bytes, data: bytes) -> bytes:
    return hashlib.blake2b(data, digest_size=MAC1_BYTES, key=key).digest()


def handshake_message(kind: MessageType, hello_id: int, noise_message: bytes, key: bytes) -> bytes:
    """A HELLO, COOKIE_HELLO or RESPONSE datagram around a Noise message, with ``mac1`` under
    ``key`` (:func:`mac1_key`)."""
    data = _HANDSHAKE_HEADER.pack(VERSION, int(kind), hello_id & _U32) + noise_message
    return data + _mac1(key, data)


def noise_part(data: bytes, key: bytes) -> bytes:
    """The Noise message inside a HELLO, COOKIE_HELLO or RESPONSE, once its ``mac1`` checks (else
    bad_auth); a COOKIE_HELLO's ``mac2`` is not checked here (:func:`mac2_matches`)."""
    if data[1] == MessageType.COOKIE_HELLO:
        data = data[:-MAC2_BYTES]
    body, mac = bytes(data[:-MAC1_BYTES]), bytes(data[-MAC1_BYTES:])
    if not hmac.compare_digest(mac, _mac1(key, body)):
        raise WireError("handshake mac1 does not match", "bad_auth")
    return body[HANDSHAKE_HEADER_BYTES:]


def hello_mac1(data: bytes) -> bytes:
    """A HELLO's or COOKIE_HELLO's ``mac1``: what a cookie reply to it is bound to."""
    end = len(data) - (MAC2_BYTES if data[1] == MessageType.COOKIE_HELLO else 0)
    return bytes(data[end - MAC1_BYTES : end])


def cookie_hello(hello: bytes, cookie: bytes) -> bytes:
    """A COOKIE_HELLO: ``hello`` (a :func:`handshake_message` of that type, ``mac1`` last) and
    its ``mac2`` under ``cookie``."""
    return hello + _mac2(cookie, hello)


def mac2_matches(data: bytes, cookie: bytes) -> bool:
    """Whether a COOKIE_HELLO's ``mac2`` is the one ``cookie`` gives (constant time)."""
    body, mac = bytes(data[:-MAC2_BYTES]), bytes(data[-MAC2_BYTES:])
    return hmac.compare_digest(mac, _mac2(cookie, body))


def _mac2(cookie: bytes, data: bytes) -> bytes:
    return hashlib.blake2b(data, digest_size=MAC2_BYTES, key=cookie).digest()


def cookie_key(psk: bytes) -> bytes:
    """The key cookie replies are sealed under: BLAKE2b-256 of the PSK under its own
    personalisation (only a PSK holder reads a cookie, and only a responder makes one)."""
    return hashlib.blake2b(psk, digest_size=32, person=_COOKIE_PERSON).digest()


def address_cookie(secret: bytes, address: bytes) -> bytes:
    """The cookie of a source ``address`` (its host and port, :func:`address_bytes`) under the
    responder's current secret: a keyed BLAKE2b, so it proves nothing but that address."""
    return hashlib.blake2b(address, digest_size=COOKIE_BYTES, key=secret).digest()


def address_bytes(host: str, port: int) -> bytes:
    """A source address as the cookie hashes it."""
    return host.encode("ascii", "replace") + b"|" + port.to_bytes(2, "big")


def cookie_message(
    hello_id: int, nonce_bytes: bytes, cookie: bytes, hello_mac: bytes, cipher: ChaCha20Poly1305
) -> bytes:
    """A COOKIE datagram: ``cookie`` sealed to the HELLO it answers (``hello_mac``, its mac1)."""
    header = _HANDSHAKE_HEADER.pack(VERSION, int(MessageType.COOKIE), hello_id & _U32)
    return header + nonce_bytes + cipher.encrypt(nonce_bytes, cookie, hello_mac)


def open_cookie(data: bytes, hello_mac: bytes, cipher: ChaCha20Poly1305) -> bytes:
    """The cookie in a COOKIE datagram answering the HELLO whose mac1 is ``hello_mac``."""
    start = HANDSHAKE_HEADER_BYTES
    nonce_bytes = bytes(data[start : start + COOKIE_NONCE_BYTES])
    try:
        return cipher.decrypt(nonce_bytes, bytes(data[start + COOKIE_NONCE_BYTES :]), hello_mac)
    except InvalidTag:
        raise WireError("cookie reply does not open", "bad_auth") from None


def body(datagram: Datagram) -> bytes:
    """The frame body (the plaintext a DATA datagram seals)."""
    frame = datagram.frame
    values, energy = frame.flat_values(), frame.energy_floats()
    packed: bytes = msgpack.packb(
        [
            frame.first_sample,
            datagram.codec,
            datagram.k,
            len(energy),
            struct.pack(f"<{len(values)}d", *values),
            struct.pack(f"<{len(energy)}d", *energy),
            frame.mode_bytes(),
            datagram.send_ns,
            datagram.echo_ns,
            datagram.hold_ns,
            datagram.flags,
            datagram.ack_seq,
        ],
        use_bin_type=True,
    )
    return packed


def sealed_size(datagram: Datagram) -> int:
    """The size of the DATA datagram :func:`seal` would make (no key needed)."""
    return DATA_HEADER_BYTES + len(body(datagram)) + TAG_BYTES


# A frame's datagram sized without a session: the simulator and ``replay --recode`` use it. The
# two timestamps take their widest msgpack form (a real monotonic clock in ns needs 9 bytes; a
# simulated clock starting at 0 would not), the hold time and the acknowledged sequence number
# the 5-byte form (the session id and sequence number are a fixed 12-byte header): a rate judged
# against a hard cap should err high.
_WIDEST_CLOCK_NS = 1 << 62
_U32 = (1 << 32) - 1


def datagram_bytes(frame: Frame, codec_wire_id: int, k: int) -> int:
    """Size on the wire of the DATA datagram carrying ``frame``, IPv4 and UDP headers included,
    with its timestamps at their widest (an upper bound of what a daemon sends).

    Every field but the first sample has a size fixed by the codec, ``k`` and the frame's
    shapes, and msgpack writes the first sample in one of five widths, so the size is packed
    once per (codec, k, shapes, width) and remembered: the simulator sizes every frame it sends
    (``tests/wire/test_packet.py`` holds the remembered sizes to a fresh packing)."""
    key = (codec_wire_id, k, frame.shapes, _msgpack_uint_width(frame.first_sample))
    size = _SIZES.get(key)
    if size is None:
        if len(_SIZES) >= _MAX_SIZES:  # a bound, however many shapes a process sizes
            _SIZES.clear()
        size = _SIZES[key] = packed_datagram_bytes(frame, codec_wire_id, k)
    return size


_SIZES: dict[tuple[object, ...], int] = {}
_MAX_SIZES = 4096


def _msgpack_uint_width(value: int) -> int:
    """Which of msgpack's encodings of a non-negative int ``value`` takes (0: fixint … 4: u64)."""
    return (
        0
        if value < 128
        else 1
        if value < 256
        else 2
        if value < 1 << 16
        else 3
        if value < 1 << 32
        else 4
    )


def packed_datagram_bytes(frame: Frame, codec_wire_id: int, k: int) -> int:
    """:func:`datagram_bytes` by packing the datagram."""
    datagram = Datagram(
        0xFFFFFFFF,
        _U32,
        codec_wire_id,
        k,
        frame,
        _WIDEST_CLOCK_NS,
        _WIDEST_CLOCK_NS,
        _U32,
        _FLAG_BITS,
        _U32,
    )
    return sealed_size(datagram) + UDP_IP_HEADER_BYTES


def seal(datagram: Datagram, cipher: ChaCha20Poly1305) -> bytes:
    """The DATA datagram of ``datagram`` under its direction's session ``cipher``."""
    header = _DATA_HEADER.pack(VERSION, int(MessageType.DATA), datagram.session, datagram.seq)
    data = header + cipher.encrypt(nonce(datagram.seq), body(datagram), header)
    if len(data) > MAX_DATAGRAM_BYTES:
        raise ValueError(f"datagram of {len(data)} bytes exceeds {MAX_DATAGRAM_BYTES}")
    return data


def open_data(data: bytes, header: Header, cipher: ChaCha20Poly1305) -> Datagram:
    """Authenticate, decrypt and strictly decode a DATA datagram; raises only WireError."""
    if type(data) is not bytes:  # a bytearray or memoryview: one copy, so slices are bytes
        data = bytes(data)
    head = data[:DATA_HEADER_BYTES]
    try:
        plaintext = cipher.decrypt(nonce(header.seq), data[DATA_HEADER_BYTES:], head)
    except InvalidTag:
        raise WireError("does not authenticate under this session's key", "bad_auth") from None
    return decode_body(plaintext, header.index, header.seq)


def decode_body(plaintext: bytes, session: int, seq: int) -> Datagram:
    """Strictly decode a frame body; raises only WireError.

    The checks run on Python values (struct, ``math.isfinite``, ``min``/``max``) and the frame
    holds the floats it read (:meth:`Frame.of_floats`): no numpy per call.
    ``tests/wire/test_decode.py`` holds it equal, datagram or error message, to the first
    numpy-per-check version on valid, mutated and mistyped bodies."""
    fields = _unpack(plaintext, _BODY_FIELDS)
    first_sample = _int(fields[0], "first_sample", 0, _U63)
    codec_id = _int(fields[1], "codec", 0, 255)
    spec = codec_by_wire_id(codec_id)
    if spec is None:
        raise WireError(f"codec {codec_id} unknown")
    k = _int(fields[2], "k", 1, 1_000_000)
    dof = _int(fields[3], "dof", 1, MAX_DOF)
    if first_sample % (1 if spec.event else k):  # spec.frame_k(k), k checked above
        raise WireError(f"first_sample {first_sample} not aligned to k = {k}")
    values = _floats(fields[4], "values", spec.frame_widths or (spec.values_per_frame,), dof)
    energy = _floats(fields[5], "energy_in_j", (1,), dof)
    if min(energy) < 0:
        raise WireError("energy_in_j: negative")
    modes = fields[6]
    if type(modes) is not bytes or len(modes) != dof:
        raise WireError(f"modes: expected {dof} bytes")
    if max(modes) > _MAX_MODE:
        raise WireError("modes: unknown mode")
    send_ns = _int(fields[7], "send_ns", 0, _U63)
    echo_ns = _int(fields[8], "echo_ns", 0, _U63)
    hold_ns = _int(fields[9], "hold_ns", 0, _U63)
    flags = _int(fields[10], "flags", 0, 255)
    if flags & ~_FLAG_BITS:
        raise WireError(f"flags {flags:#04x}: unknown bits")
    ack_seq = _int(fields[11], "ack_seq", 0, _U63)
    frame = Frame.of_floats(first_sample, values, energy, modes)
    return Datagram(session, seq, codec_id, k, frame, send_ns, echo_ns, hold_ns, flags, ack_seq)


def _unpack(data: bytes, count: int) -> list[object]:
    try:
        fields = msgpack.unpackb(
            data,
            raw=False,
            use_list=True,
            strict_map_key=True,
            max_bin_len=MAX_DATAGRAM_BYTES,
            max_array_len=count,
            max_map_len=0,
            max_str_len=0,
            max_ext_len=0,
        )
    except Exception as exc:  # msgpack raises many types; all mean "malformed"
        raise WireError(f"not msgpack: {type(exc).__name__}") from None
    if type(fields) is not list or len(fields) != count:
        raise WireError(f"expected an array of {count} fields")
    return fields


def _int(value: object, name: str, low: int, high: int) -> int:
    if type(value) is not int or not low <= value <= high:
        raise WireError(f"{name} = {value!r}: expected an integer in [{low}, {high}]")
    return value


def _float(value: object, name: str) -> float:
    if type(value) is not float or not math.isfinite(value) or value <= 0:
        raise WireError(f"{name} = {value!r}: expected a finite float > 0")
    return value


def _floats(value: object, name: str, widths: tuple[int, ...], dof: int) -> tuple[float, ...]:
    """``widths`` samples of ``dof`` float64 each (little-endian), every one finite."""
    if type(value) is not bytes or len(value) not in {8 * w * dof for w in widths}:
        expected = " or ".join(str(8 * w * dof) for w in widths)
        raise WireError(f"{name}: expected {expected} bytes of float64")
    floats: tuple[float, ...] = struct.unpack(f"<{len(value) // 8}d", value)
    if not all(map(math.isfinite, floats)):
        raise WireError(f"{name}: non-finite value")
    return floats


def mm_budget(width: int, dof: int, k: int) -> Budget:
    """The byte budget of an ``mm`` path carrying ``width`` values per DoF (DESIGN.md §10):
    raw's datagram for each sample, divided by ``k``, against this path's own datagram, both
    sized as :func:`datagram_bytes` sizes them."""
    raw = get_codec("raw").wire_id
    mm = get_codec("mm").wire_id
    raw_frame = Frame(0, np.zeros((1, dof)), np.zeros(dof), np.zeros(dof, dtype=np.uint8))
    mm_frame = Frame(0, np.zeros((width, dof)), np.zeros(dof), np.zeros(dof, dtype=np.uint8))

    sizes: dict[tuple[bool, int], int] = {}  # per msgpack width of the sample: 5 at most

    def sized(frame: Frame, codec: int, ratio: int, sample: int) -> int:
        key = (codec == raw, _msgpack_uint_width(sample))
        size = sizes.get(key)
        if size is None:
            at_sample = Frame(sample, frame.values, frame.energy_in_j, frame.modes)
            size = datagram_bytes(at_sample, codec, ratio)
            sizes[key] = size
        return size

    def raw_bytes(sample: int) -> int:
        return sized(raw_frame, raw, 1, sample)

    def path_bytes(sample: int) -> int:
        return sized(mm_frame, mm, k, sample)

    return Budget(k, raw_bytes, path_bytes)
