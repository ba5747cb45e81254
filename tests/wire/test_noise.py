"""hapnet's NNpsk0 against an independent Noise implementation (``noiseprotocol``), byte for byte.

``noiseprotocol`` is a test-only dependency: hapnet's own state machine runs on ``cryptography``;
this checks that both produce the same messages, split keys and handshake hash for any keys,
prologue and payloads, so "Noise_NNpsk0_25519_ChaChaPoly_SHA256" is what hapnet speaks.
"""

from __future__ import annotations

import warnings

import pytest
from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.errors import WireError
from hapnet.wire.noise import PROTOCOL_NAME, Initiator, Responder, nonce

connection = pytest.importorskip("noise.connection", reason="pip install -e '.[dev]'")

keys32 = st.binary(min_size=32, max_size=32)


def _reference(initiator: bool, psk: bytes, prologue: bytes, e_seed: bytes) -> object:
    conn = connection.NoiseConnection.from_name(PROTOCOL_NAME)
    conn.set_psks(psk)
    conn.set_prologue(prologue)
    if initiator:
        conn.set_as_initiator()
    else:
        conn.set_as_responder()
    with warnings.catch_warnings():  # it warns that a fixed ephemeral is for tests only
        warnings.simplefilter("ignore")
        conn.set_keypair_from_private_bytes(connection.Keypair.EPHEMERAL, e_seed)
        conn.start_handshake()
    return conn


@settings(max_examples=60)
@given(
    psk=keys32,
    prologue=st.binary(max_size=40),
    ie=keys32,
    re=keys32,
    hello=st.binary(max_size=80),
    reply=st.binary(max_size=80),
    data=st.binary(max_size=40),
)
def test_messages_keys_and_hash_equal_the_reference(
    psk: bytes, prologue: bytes, ie: bytes, re: bytes, hello: bytes, reply: bytes, data: bytes
) -> None:
    ref_i = _reference(True, psk, prologue, ie)
    ref_r = _reference(False, psk, prologue, re)
    initiator, first = Initiator.write_first(psk, prologue, ie, hello)
    assert bytes(ref_i.write_message(hello)) == first  # type: ignore[attr-defined]
    responder, got = Responder.read_first(psk, prologue, first)
    assert got == hello and bytes(ref_r.read_message(first)) == hello  # type: ignore[attr-defined]
    second, keys = responder.write_second(re, reply)
    assert bytes(ref_r.write_message(reply)) == second  # type: ignore[attr-defined]
    back, initiator_keys = initiator.read_second(second)
    assert back == reply and initiator_keys == keys
    assert bytes(ref_i.read_message(second)) == reply  # type: ignore[attr-defined]
    assert bytes(ref_i.get_handshake_hash()) == keys.handshake_hash  # type: ignore[attr-defined]
    # Transport: the reference's first message each way equals ours with counter 0.
    mine = ChaCha20Poly1305(keys.initiator_to_responder).encrypt(nonce(0), data, b"")
    assert bytes(ref_i.encrypt(data)) == mine  # type: ignore[attr-defined]
    mine = ChaCha20Poly1305(keys.responder_to_initiator).encrypt(nonce(0), data, b"")
    assert bytes(ref_r.encrypt(data)) == mine  # type: ignore[attr-defined]


def test_another_psk_or_prologue_never_opens() -> None:
    _, first = Initiator.write_first(bytes(32), b"p", bytes(range(32)), b"hi")
    with pytest.raises(WireError) as info:
        Responder.read_first(bytes([1]) * 32, b"p", first)
    assert info.value.reason == "bad_auth"
    with pytest.raises(WireError):
        Responder.read_first(bytes(32), b"q", first)


def test_a_forged_response_leaves_the_initiator_able_to_finish() -> None:
    initiator, first = Initiator.write_first(bytes(32), b"p", bytes(range(32)), b"")
    responder, _ = Responder.read_first(bytes(32), b"p", first)
    second, keys = responder.write_second(bytes(range(1, 33)), b"ok")
    forged = second[:-1] + bytes([second[-1] ^ 1])
    with pytest.raises(WireError):
        initiator.read_second(forged)
    assert initiator.read_second(second) == (b"ok", keys)


def test_a_low_order_ephemeral_is_refused() -> None:
    initiator, _ = Initiator.write_first(bytes(32), b"p", bytes(range(32)), b"")
    with pytest.raises(WireError, match="low-order"):
        initiator.read_second(bytes(32) + bytes(16))
