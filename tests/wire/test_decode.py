"""The lean body decoder equals the first numpy-per-check version on every input: valid bodies
of every codec, the same bodies mutated byte by byte, and twelve-field arrays of mistyped
fields. Equal means the same datagram (every field, arrays to the bit and of the same dtype) or
the same WireError message; nothing else is ever raised."""

from __future__ import annotations

import math
import struct

import msgpack
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.codecs import Frame, codec_by_wire_id, codec_names, get_codec
from hapnet.errors import WireError
from hapnet.wire.packet import Datagram, body, decode_body
from tests.wire.reference_decode import decode_body as reference_decode

WIRE_IDS = sorted({get_codec(name).wire_id for name in codec_names()})
U63 = (1 << 63) - 1


def outcome(decode: object, plaintext: bytes) -> tuple[object, ...]:
    """What a decoder makes of ``plaintext``: its datagram's fields, or its error's message."""
    try:
        datagram = decode(plaintext, 7, 9)  # type: ignore[operator]
    except WireError as exc:
        return ("error", str(exc))
    assert isinstance(datagram, Datagram)
    frame = datagram.frame
    arrays = [(a.dtype.str, a.shape, a.tobytes()) for a in (frame.values, frame.energy_in_j)]
    modes = (frame.modes.dtype.str, frame.modes.shape, frame.modes.tobytes())
    header = (datagram.session, datagram.seq, datagram.codec, datagram.k, frame.first_sample)
    tail = (datagram.send_ns, datagram.echo_ns, datagram.hold_ns, datagram.flags)
    return ("ok", header, *arrays, modes, tail, datagram.ack_seq)


def assert_same(plaintext: bytes) -> None:
    assert outcome(decode_body, plaintext) == outcome(reference_decode, plaintext)


@st.composite
def valid_bodies(draw: st.DrawFn) -> bytes:
    spec = codec_by_wire_id(draw(st.sampled_from(WIRE_IDS)))
    assert spec is not None
    k = draw(st.integers(1, 40))
    dof = draw(st.integers(1, 6))
    width = draw(st.sampled_from(spec.frame_widths or (spec.values_per_frame,)))
    first = spec.frame_k(k) * draw(st.integers(0, 1 << 40))
    finite = st.floats(allow_nan=False, allow_infinity=False)
    values = np.array(draw(st.lists(finite, min_size=width * dof, max_size=width * dof)))
    energy = np.array(draw(st.lists(st.floats(0.0, 1e300), min_size=dof, max_size=dof)))
    modes = np.array(draw(st.lists(st.integers(0, 2), min_size=dof, max_size=dof)), np.uint8)
    frame = Frame(first, values.reshape(width, dof), energy, modes)
    send_ns, echo_ns, hold_ns, ack_seq = (draw(st.integers(0, U63)) for _ in range(4))
    flags = draw(st.integers(0, 7))
    datagram = Datagram(1, 2, spec.wire_id, k, frame, send_ns, echo_ns, hold_ns, flags, ack_seq)
    return body(datagram)


@settings(max_examples=300)
@given(valid_bodies())
def test_valid_bodies_decode_the_same(plaintext: bytes) -> None:
    assert outcome(decode_body, plaintext)[0] == "ok"
    assert_same(plaintext)


@settings(max_examples=300)
@given(valid_bodies(), st.data())
def test_mutated_bodies_decode_or_fail_the_same(plaintext: bytes, data: st.DataObject) -> None:
    mutated = bytearray(plaintext)
    for _ in range(data.draw(st.integers(1, 4))):
        kind = data.draw(st.sampled_from(["flip", "cut", "insert"]))
        at = data.draw(st.integers(0, max(len(mutated) - 1, 0)))
        if kind == "flip" and mutated:
            mutated[at] ^= data.draw(st.integers(1, 255))
        elif kind == "cut":
            del mutated[at : at + data.draw(st.integers(1, 8))]
        else:
            mutated[at:at] = data.draw(st.binary(min_size=1, max_size=8))
    assert_same(bytes(mutated))


def _float_bytes(count: int, special: float) -> bytes:
    return struct.pack(f"<{count}d", *([1.0] * (count - 1) + [special]))


ANY_FIELD = st.one_of(
    st.integers(-(1 << 64), 1 << 64),
    st.booleans(),
    st.none(),
    st.floats(),
    st.text(max_size=3),
    st.binary(max_size=80),
    st.lists(st.integers(0, 3), max_size=3),
    st.sampled_from([_float_bytes(n, x) for n in (1, 2, 6, 12) for x in (math.nan, -1.0, 1e308)]),
    st.sampled_from([bytes([m] * n) for n in (1, 2, 6) for m in (0, 2, 3, 255)]),
)


@settings(max_examples=400)
@given(valid_bodies(), st.lists(st.tuples(st.integers(0, 11), ANY_FIELD), min_size=1, max_size=3))
def test_mistyped_fields_fail_the_same(plaintext: bytes, swaps: list[tuple[int, object]]) -> None:
    fields = msgpack.unpackb(plaintext)
    for index, value in swaps:
        fields[index] = value
    try:
        packed = msgpack.packb(fields, use_bin_type=True)
    except (OverflowError, ValueError):  # not representable in msgpack at all
        return
    assert_same(packed)


@given(st.binary(max_size=200))
def test_any_bytes_decode_or_fail_the_same(plaintext: bytes) -> None:
    assert_same(plaintext)
