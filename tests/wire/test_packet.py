"""Wire v3: golden bytes of every message type, round trips, and "any bytes decode or raise
WireError, nothing else" (with sealed nonsense that reaches every field check)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import msgpack
import numpy as np
import pytest
from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.codecs.base import Frame
from hapnet.errors import WireError
from hapnet.wire import (
    MAX_DATAGRAM_BYTES,
    MAX_SEQ_JUMP,
    PROLOGUE,
    Datagram,
    HandshakePayload,
    LinkFlags,
    LinkParams,
    MessageType,
    ReplayWindow,
    body,
    mismatch,
    open_data,
    parse_key,
    peek,
    seal,
    sealed_size,
)
from hapnet.wire.noise import Initiator, Responder, nonce
from hapnet.wire.packet import (
    COOKIE_MESSAGE_BYTES,
    DATA_HEADER_BYTES,
    address_bytes,
    address_cookie,
    cookie_hello,
    cookie_key,
    cookie_message,
    datagram_bytes,
    handshake_message,
    hello_mac1,
    mac1_key,
    mac2_matches,
    noise_part,
    open_cookie,
    packed_datagram_bytes,
)

KEY = bytes(range(32))
CIPHER = ChaCha20Poly1305(KEY)
# PROTOCOL.md's example: eDS k = 10, one DoF, horizon 2 (first sample 20), value 0.5 √W,
# E_in 1.25 J, mode ELS, seq 7, session 0x1234abcd, sent at 1 ms, no echo yet, sealed under the
# direction key 00 01 … 1f.
GOLDEN_DATA = bytes.fromhex(
    "03031234abcd00000000000000076d1b8642232c728962364e33fc682f5e3a9da241f1ed09f1955e32e529e9d8"
    "5e502d9619ca4ec73cdd4334ffa1252ac9c6b00801e8"
)
# The same example in wire v2 (a body of 10 fields, no link flags or ack): what v3 must refuse.
GOLDEN_V2 = bytes.fromhex(
    "02031234abcd00000000000000076b1b8642232c728962364e33fc682f5e3a9da241f1ed09f1955e32e529e9d8"
    "5e502d9637a8cf5cdec16caea78a3cb2681b8cd3"
)
# The same example in wire v1 (msgpack array + keyed BLAKE2b): what a v3 receiver must refuse.
GOLDEN_V1 = bytes.fromhex(
    "9e0101ce1234abcd0714020a01c408000000000000e03fc408000000000000f43fc40102ce000f4240"
    "00008a3496264026295bff4b080616c4b246"
)
# An edslin frame (codec 5): budget k = 11, value 0.5 and slope -0.01 √W per sample, starting at
# sample 23 (event frames start anywhere), E_in 1.25 J, mode EVENT; otherwise as above.
GOLDEN_DATA_EDSLIN = bytes.fromhex(
    "03031234abcd00000000000000076d188143232c6a8962364e33fc682fe12633e5a08b69b6c1a29a33e7e7e9d7"
    "e82fe9971c04e7fc5bf91841e854e7f45f366692afff63a65375f2bebeb7"
)
# An mm model frame (codec 6, reflection path): byte budget k = 18, the wall at 19.5 mm, K̂ 250
# N/m, B̂ 5 N·s/m (three values per DoF), from sample 23, E_in 0 (no power variables), mode MODEL;
# otherwise as above.
GOLDEN_DATA_MM = bytes.fromhex(
    "03031234abcd00000000000000076d18825a232c62a2e52097fd0b1b2f9a329da241b1824905aa9a33e7e7fd97"
    "d8182d9619cae7f319b9dc40e09ae47558946727ee09851eac05e4a7b635a2f89a21942cac7a"
)
# The handshake of PROTOCOL.md: PSK 00 01 … 1f, hello id 0x0badcafe, eDS k = 10, 1 DoF, b = 40,
# 1 kHz; initiator ephemeral seed 20 20 … 20, responder's 40 40 … 40; timestamps 1.7e18 ns and
# 1 ms later.
PARAMS = LinkParams(3, 2, 10, 1, 40.0, 1000.0)
HELLO_TS, RESPONSE_TS = 1_700_000_000_000_000_000, 1_700_000_000_001_000_000
GOLDEN_HELLO = bytes.fromhex(
    "03010badcafe06453fcd9cef5a1f53acc4f942104c0c8e9e27d5c7b37f5507cdcd16281059635358e7977f7e4a"
    "354d722ae7a048d9194f973f5271820e1394d0c345ffa6bbd8caac4ab281e6ce5b8895ce3325fc8758c9a7dd8f"
    "35e1f990bcb4496a0872aa0203"
)
GOLDEN_RESPONSE = bytes.fromhex(
    "03020badcafed7b5e81d336e578b13b8d706e82d061e3038c96bce66cdcf50d566b96ddbba104db8e771c6a6c8"
    "79bfd8fb19d6c757c271f435259b4e0e40c6e91d06b3f7ae8dd905e73fd42280309d0e6e5524c8ae09e9f7b756"
    "1e8f2c2aa36bcfa558f6316307"
)
MAC1_KEY = mac1_key(KEY)
GOLDEN_KEYS = (
    "d603a9deba639b834b1508d281e15588eff270d178378368a52ba524f3a94de8",
    "06306eb18116c29f043396a3ac955e61dec80d3bd185397bb92f845e446465cb",
)


def example() -> Datagram:
    frame = Frame(20, np.array([[0.5]]), np.array([1.25]), np.array([2], dtype=np.uint8))
    return Datagram(0x1234ABCD, 7, 2, 10, frame, 1_000_000, 0, 0)


def test_golden_bytes_data() -> None:
    assert seal(example(), CIPHER) == GOLDEN_DATA
    assert sealed_size(example()) == len(GOLDEN_DATA) == 67
    header = peek(GOLDEN_DATA)
    assert (header.type, header.index, header.seq) == (MessageType.DATA, 0x1234ABCD, 7)
    decoded = open_data(GOLDEN_DATA, header, CIPHER)
    assert decoded.seq == 7 and decoded.session == 0x1234ABCD and decoded.frame.first_sample == 20
    assert decoded.frame.values.tolist() == [[0.5]]


def test_golden_bytes_data_event_codec() -> None:
    frame = Frame(23, np.array([[0.5], [-0.01]]), np.array([1.25]), np.array([5], dtype=np.uint8))
    datagram = Datagram(0x1234ABCD, 7, 5, 11, frame, 1_000_000, 0, 0)
    assert seal(datagram, CIPHER) == GOLDEN_DATA_EDSLIN
    decoded = open_data(GOLDEN_DATA_EDSLIN, peek(GOLDEN_DATA_EDSLIN), CIPHER)
    assert decoded.k == 11 and decoded.frame.first_sample == 23
    assert decoded.frame.values.tolist() == [[0.5], [-0.01]]


def test_golden_bytes_data_model_mediated() -> None:
    values = np.array([[0.0195], [250.0], [5.0]])
    frame = Frame(23, values, np.array([0.0]), np.array([8], dtype=np.uint8))
    datagram = Datagram(0x1234ABCD, 7, 6, 18, frame, 1_000_000, 0, 0)
    assert seal(datagram, CIPHER) == GOLDEN_DATA_MM
    decoded = open_data(GOLDEN_DATA_MM, peek(GOLDEN_DATA_MM), CIPHER)
    assert (
        decoded.codec == 6 and decoded.k == 18 and decoded.frame.values.tolist() == values.tolist()
    )
    assert decoded.frame.modes.tolist() == [8]


def test_an_mm_frame_of_another_width_is_malformed() -> None:
    frame = Frame(23, np.zeros((4, 1)), np.zeros(1), np.array([8], dtype=np.uint8))
    data = seal(Datagram(1, 1, 6, 18, frame, 1, 0, 0), CIPHER)
    with pytest.raises(WireError, match="expected 16 or 24 bytes"):
        open_data(data, peek(data), CIPHER)


def test_golden_bytes_handshake() -> None:
    hello_payload = HandshakePayload("operator", PARAMS, HELLO_TS).pack()
    initiator, first = Initiator.write_first(KEY, PROLOGUE, bytes([0x20]) * 32, hello_payload)
    assert handshake_message(MessageType.HELLO, 0x0BADCAFE, first, MAC1_KEY) == GOLDEN_HELLO
    assert MAC1_KEY.hex() == "08d2d4688325bea9491821231f9f85feaa658de5ba15f9a304b8b80a615803f6"
    responder, raw = Responder.read_first(KEY, PROLOGUE, noise_part(GOLDEN_HELLO, MAC1_KEY))
    assert HandshakePayload.unpack(raw) == HandshakePayload("operator", PARAMS, HELLO_TS)
    reply = HandshakePayload("teleoperator", PARAMS, RESPONSE_TS).pack()
    second, keys = responder.write_second(bytes([0x40]) * 32, reply)
    assert handshake_message(MessageType.RESPONSE, 0x0BADCAFE, second, MAC1_KEY) == GOLDEN_RESPONSE
    back, initiator_keys = initiator.read_second(noise_part(GOLDEN_RESPONSE, MAC1_KEY))
    assert HandshakePayload.unpack(back).role == "teleoperator"
    assert initiator_keys == keys
    assert (keys.initiator_to_responder.hex(), keys.responder_to_initiator.hex()) == GOLDEN_KEYS
    assert len(GOLDEN_HELLO) == len(GOLDEN_RESPONSE) == 103


# Under load (PROTOCOL.md): the cookie of 192.0.2.1:40000 under the secret 50 50 … 50, sealed
# with the nonce 60 … 60 to the golden HELLO's mac1, and the same HELLO as a COOKIE_HELLO.
GOLDEN_COOKIE = bytes.fromhex(
    "03040badcafe6060606060606060606060600464299fdee738a6ce4c95eb7badd3d526d95894b3224b9c1ff5"
    "03d9a75c1abe"
)
GOLDEN_COOKIE_HELLO = bytes.fromhex(
    "03050badcafe06453fcd9cef5a1f53acc4f942104c0c8e9e27d5c7b37f5507cdcd16281059635358e7977f7e"
    "4a354d722ae7a048d9194f973f5271820e1394d0c345ffa6bbd8caac4ab281e6ce5b8895ce3325fc8758c931"
    "c58e0e4a8f350dd6ab2488dfaada6d96b8232e0bf93fceb2c2c27291c2667b"
)


def test_golden_bytes_cookie_reply_and_cookie_hello() -> None:
    key = cookie_key(KEY)
    assert key.hex() == "96db0cc42ba9d48277c24ed2769ef867cd1f223d2f1217ddc621ce849a23ed49"
    cookie = address_cookie(bytes([0x50]) * 32, address_bytes("192.0.2.1", 40000))
    assert cookie.hex() == "42de093f2ec2ab489c67311e8b5a8607"
    cipher = ChaCha20Poly1305(key)
    reply = cookie_message(0x0BADCAFE, bytes([0x60]) * 12, cookie, hello_mac1(GOLDEN_HELLO), cipher)
    assert reply == GOLDEN_COOKIE and len(reply) == COOKIE_MESSAGE_BYTES == 50
    assert peek(reply).type is MessageType.COOKIE and peek(reply).index == 0x0BADCAFE
    assert open_cookie(reply, hello_mac1(GOLDEN_HELLO), cipher) == cookie
    with pytest.raises(WireError, match="does not open"):  # bound to the HELLO it answers
        open_cookie(reply, bytes(16), cipher)
    hello_payload = HandshakePayload("operator", PARAMS, HELLO_TS).pack()
    _, first = Initiator.write_first(KEY, PROLOGUE, bytes([0x20]) * 32, hello_payload)
    cookied = handshake_message(MessageType.COOKIE_HELLO, 0x0BADCAFE, first, MAC1_KEY)
    assert cookie_hello(cookied, cookie) == GOLDEN_COOKIE_HELLO
    assert len(GOLDEN_COOKIE_HELLO) == len(GOLDEN_HELLO) + 16
    assert noise_part(GOLDEN_COOKIE_HELLO, MAC1_KEY) == first  # mac1 as a HELLO's
    assert mac2_matches(GOLDEN_COOKIE_HELLO, cookie)
    assert not mac2_matches(GOLDEN_COOKIE_HELLO, bytes(16))
    with pytest.raises(WireError, match="a cookie reply is 50 bytes"):
        peek(reply + b"\0")


@settings(max_examples=300)
@given(position=st.integers(0, len(GOLDEN_HELLO) - 1), flip=st.integers(1, 255))
def test_any_flipped_byte_of_a_handshake_message_fails_mac1(position: int, flip: int) -> None:
    damaged = bytearray(GOLDEN_HELLO)
    damaged[position] ^= flip
    with pytest.raises(WireError) as info:
        peek(bytes(damaged))
        noise_part(bytes(damaged), MAC1_KEY)
    assert info.value.reason in ("bad_auth", "bad_version", "malformed")


def test_a_v1_datagram_is_refused_with_its_reason() -> None:
    with pytest.raises(WireError, match="wire v1") as info:
        peek(GOLDEN_V1)
    assert info.value.reason == "bad_version"
    with pytest.raises(WireError, match="wire version 4; this build speaks 3") as info:
        peek(bytes([4]) + GOLDEN_DATA[1:])
    assert info.value.reason == "bad_version"


def test_a_v2_datagram_is_refused_with_its_version() -> None:
    with pytest.raises(WireError, match="wire version 2; this build speaks 3") as info:
        peek(GOLDEN_V2)
    assert info.value.reason == "bad_version"


def test_the_link_flags_and_ack_round_trip_and_unknown_bits_are_malformed() -> None:
    frame = example().frame
    flags = int(LinkFlags.DEAF | LinkFlags.CLOSING)
    sealed = seal(Datagram(1, 9, 2, 10, frame, 5, 4, 3, flags, 1234), CIPHER)
    back = open_data(sealed, peek(sealed), CIPHER)
    assert (back.flags, back.ack_seq) == (flags, 1234)
    fields = _valid_fields()
    fields[10] = 8  # a bit no version-3 sender sets
    bad = _seal_fields(fields)
    with pytest.raises(WireError, match="unknown bits") as info:
        open_data(bad, peek(bad), CIPHER)
    assert info.value.reason == "malformed"


@pytest.mark.parametrize(("wire_id", "values"), [(2, 1), (1, 1)])
def test_fixed_rate_frames_must_be_aligned(wire_id: int, values: int) -> None:
    frame = Frame(23, np.zeros((values, 1)), np.array([1.0]), np.array([2], dtype=np.uint8))
    data = seal(Datagram(1, 1, wire_id, 10, frame, 1, 0, 0), CIPHER)
    with pytest.raises(WireError, match="not aligned"):
        open_data(data, peek(data), CIPHER)


floats = st.floats(-1e100, 1e100, allow_nan=False)


@settings(max_examples=300)
@given(
    dof=st.integers(1, 8),
    codec=st.sampled_from([(0, 1), (1, 1), (2, 1), (3, 1), (4, 1), (5, 2), (6, 2), (6, 3)]),
    k=st.integers(1, 500),
    index=st.integers(0, 10**9),
    seq=st.integers(0, 2**63 - 1),
    session=st.integers(0, 2**32 - 1),
    data=st.data(),
)
def test_round_trip(
    dof: int,
    codec: tuple[int, int],
    k: int,
    index: int,
    seq: int,
    session: int,
    data: st.DataObject,
) -> None:
    wire_id, per_frame = codec
    k = 1 if wire_id == 0 else k
    rows = [data.draw(st.lists(floats, min_size=dof, max_size=dof)) for _ in range(per_frame)]
    values = np.array(rows)
    # Event codecs (3-6) start frames at any sample; the others at multiples of k.
    first = index if wire_id >= 3 else index * k
    energy = np.array(data.draw(st.lists(st.floats(0, 1e100), min_size=dof, max_size=dof)))
    modes = np.array(
        data.draw(st.lists(st.integers(0, 10), min_size=dof, max_size=dof)), dtype=np.uint8
    )
    times = data.draw(st.lists(st.integers(0, 2**63 - 1), min_size=3, max_size=3))
    original = Datagram(session, seq, wire_id, k, Frame(first, values, energy, modes), *times)
    sealed = seal(original, CIPHER)
    assert len(sealed) == sealed_size(original)
    back = open_data(sealed, peek(sealed), CIPHER)
    assert (back.session, back.seq, back.codec, back.k) == (session, seq, wire_id, k)
    assert (back.send_ns, back.echo_ns, back.hold_ns) == tuple(times)
    assert np.array_equal(back.frame.values, values)
    assert np.array_equal(back.frame.energy_in_j, energy)
    assert np.array_equal(back.frame.modes, modes)


def _open_any(data: bytes) -> None:
    header = peek(data)
    if header.type is MessageType.DATA:
        open_data(data, header, CIPHER)
    else:
        Responder.read_first(KEY, PROLOGUE, noise_part(data, MAC1_KEY))


@settings(max_examples=1000)
@given(garbage=st.binary(max_size=MAX_DATAGRAM_BYTES + 50))
def test_any_bytes_decode_or_raise_wire_error(garbage: bytes) -> None:
    with contextlib.suppress(WireError):
        _open_any(garbage)


@settings(max_examples=300)
@given(prefix=st.sampled_from([b"\x02\x01", b"\x02\x02", b"\x02\x03"]), rest=st.binary())
def test_any_bytes_behind_a_valid_header_raise_only_wire_error(prefix: bytes, rest: bytes) -> None:
    with contextlib.suppress(WireError):
        _open_any(prefix + rest)


@settings(max_examples=500)
@given(position=st.integers(2, len(GOLDEN_DATA) - 1), flip=st.integers(1, 255))
def test_any_flipped_byte_fails_authentication(position: int, flip: int) -> None:
    # Session id and seq are associated data, the rest ciphertext or tag: every flip is caught.
    damaged = bytearray(GOLDEN_DATA)
    damaged[position] ^= flip
    with pytest.raises(WireError) as info:
        open_data(bytes(damaged), peek(bytes(damaged)), CIPHER)
    seq_too_large = position == 6 and damaged[6] & 0x80  # refused before the AEAD
    assert info.value.reason == ("malformed" if seq_too_large else "bad_auth")


def _seal_fields(fields: list[object], seq: int = 7) -> bytes:
    """A DATA datagram whose (authentic) body is ``fields``: the tag is right, the content not."""
    header = GOLDEN_DATA[:6] + seq.to_bytes(8, "big")
    plaintext = msgpack.packb(fields, use_bin_type=True)
    return header + CIPHER.encrypt(nonce(seq), plaintext, header)


def _valid_fields() -> list[object]:
    plaintext = CIPHER.decrypt(nonce(7), GOLDEN_DATA[DATA_HEADER_BYTES:], GOLDEN_DATA[:14])
    fields: list[object] = msgpack.unpackb(plaintext)
    return fields


NONSENSE = st.one_of(
    st.integers(-(2**63), 2**64 - 1),
    st.floats(),
    st.binary(max_size=40),
    st.text(max_size=5),
    st.booleans(),
    st.none(),
)


@settings(max_examples=400)
@given(position=st.integers(0, 11), value=NONSENSE, data=st.data())
def test_well_sealed_nonsense_is_malformed(
    position: int, value: object, data: st.DataObject
) -> None:
    # One field of a valid body replaced by anything (and sometimes the array's length changed):
    # every field check is reached, and only WireError('malformed') may come out.
    fields = _valid_fields()
    fields[position] = value
    if data.draw(st.booleans(), label="resize"):
        fields = fields[: data.draw(st.integers(0, 11))] + data.draw(st.lists(NONSENSE, max_size=3))
    sealed = _seal_fields(fields)
    try:
        open_data(sealed, peek(sealed), CIPHER)
    except WireError as exc:
        assert exc.reason == "malformed"


def test_the_nonsense_strategy_reaches_every_field_check() -> None:
    # Each position, given a wrong value, fails with its own field's name: the strategy above
    # gets past the field count and reaches each check.
    names = ["first_sample", "codec", "k", "dof", "values", "energy_in_j", "modes", "send_ns",
             "echo_ns", "hold_ns", "flags", "ack_seq"]  # fmt: skip
    for position, name in enumerate(names):
        fields = _valid_fields()
        fields[position] = None  # msgpack nil: decodes, then fails its own field check
        sealed = _seal_fields(fields)
        with pytest.raises(WireError, match=name):
            open_data(sealed, peek(sealed), CIPHER)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda f: f.__setitem__(0, 21), "not aligned"),
        (lambda f: f.__setitem__(4, np.array([np.nan]).tobytes()), "non-finite"),
        (lambda f: f.__setitem__(5, np.array([-1.0]).tobytes()), "negative"),
        (lambda f: f.__setitem__(6, b"\x0b"), "unknown mode"),
        (lambda f: f.__setitem__(1, 99), "codec 99"),
        (lambda f: f.__setitem__(7, True), "send_ns"),
        (lambda f: f.__setitem__(4, b"\x00" * 16), "values"),
    ],
)
def test_each_bad_field_is_named(mutate: Callable[[list[object]], None], message: str) -> None:
    fields = _valid_fields()
    mutate(fields)
    sealed = _seal_fields(fields)
    with pytest.raises(WireError, match=message):
        open_data(sealed, peek(sealed), CIPHER)


def test_wrong_key_and_oversize() -> None:
    with pytest.raises(WireError) as info:
        open_data(GOLDEN_DATA, peek(GOLDEN_DATA), ChaCha20Poly1305(bytes(32)))
    assert info.value.reason == "bad_auth"
    with pytest.raises(WireError, match="size"):
        peek(b"\x02\x03" * (MAX_DATAGRAM_BYTES // 2 + 1))


@settings(max_examples=200)
@given(payload=st.binary(max_size=60))
def test_handshake_payload_decode_is_strict(payload: bytes) -> None:
    with contextlib.suppress(WireError):
        HandshakePayload.unpack(payload)


def test_mismatch_names_every_differing_field() -> None:
    theirs = LinkParams(3, 1, 20, 2, 40.0, 1000.0)
    assert mismatch(PARAMS, PARAMS) is None
    assert mismatch(PARAMS, theirs) == (
        "peer has codec = ids; this side codec = eds; peer has k = 20; this side k = 10; "
        "peer has dof = 2; this side dof = 1"
    )
    assert mismatch(PARAMS, LinkParams(3, 2, 10, 1, 80.0, 1000.0)) == (
        "peer has b = 80; this side b = 40"
    )


def test_parse_key() -> None:
    assert parse_key((KEY.hex() + "\n").encode()) == KEY
    with pytest.raises(ValueError, match="64 hexadecimal"):
        parse_key(b"abc")


@settings(max_examples=300)
@given(seqs=st.lists(st.integers(0, 3000), max_size=300), size=st.sampled_from([16, 64, 1024]))
def test_replay_window_accepts_each_seq_once_and_nothing_too_old(
    seqs: list[int], size: int
) -> None:
    window = ReplayWindow(size)
    accepted: set[int] = set()
    for seq in seqs:
        highest_before = window.highest
        ok = window.accept(seq)
        fresh = seq not in accepted and (seq > highest_before or highest_before - seq < size)
        assert ok == fresh
        if ok:
            accepted.add(seq)


@given(
    steps=st.lists(st.sampled_from([1, 1, 1, 1, 2, 0, -1, -5, 40, 2000]), max_size=300),
    size=st.sampled_from([16, 1024]),
)
def test_replay_window_in_order_mostly(steps: list[int], size: int) -> None:
    """The same oracle on what a live session sends: the next number nearly always (the fast
    path), with duplicates, reordering, small losses and a long one mixed in."""
    window = ReplayWindow(size)
    accepted: set[int] = set()
    seq = 0
    for step in steps:
        seq = max(0, seq + step)
        highest_before = window.highest
        ok = window.accept(seq)
        assert ok == (seq not in accepted and (seq > highest_before or highest_before - seq < size))
        if ok:
            accepted.add(seq)


@settings(max_examples=200)
@given(jumps=st.lists(st.integers(1, 2**62), max_size=30))
def test_replay_window_is_bounded_for_any_jump(jumps: list[int]) -> None:
    window = ReplayWindow(1024)
    seq = 0
    for jump in jumps:
        verdict = window.verdict(seq + jump)
        assert verdict == ("ok" if jump <= MAX_SEQ_JUMP else "seq_jump")
        if window.accept(seq + jump):
            seq += jump
        assert window._seen.bit_length() <= 1024  # memory never grows with the jump


def test_a_2_to_the_40_jump_is_refused_without_allocating() -> None:
    window = ReplayWindow(1024)
    assert window.accept(0)
    assert window.verdict(2**40) == "seq_jump" and not window.accept(2**40)
    assert window.accept(MAX_SEQ_JUMP) and window._seen == 1
    assert window.verdict(0) == "stale" and window.verdict(MAX_SEQ_JUMP) == "replayed"


def test_body_is_the_sealed_plaintext() -> None:
    plaintext = CIPHER.decrypt(nonce(7), GOLDEN_DATA[DATA_HEADER_BYTES:], GOLDEN_DATA[:14])
    assert plaintext == body(example())


@settings(max_examples=200, deadline=None)
@given(
    first=st.one_of(st.integers(0, 300), st.integers(65_000, 66_000), st.integers(0, 1 << 40)),
    dof=st.integers(1, 8),
    values_per_frame=st.integers(1, 2),
    codec=st.integers(0, 5),
    k=st.sampled_from([1, 10, 127, 128, 255, 256, 70_000]),
)
def test_remembered_datagram_sizes_are_what_packing_gives(
    first: int, dof: int, values_per_frame: int, codec: int, k: int
) -> None:
    frame = Frame(
        first, np.ones((values_per_frame, dof)), np.ones(dof), np.zeros(dof, dtype=np.uint8)
    )
    assert datagram_bytes(frame, codec, k) == packed_datagram_bytes(frame, codec, k)
