"""The Noise ``NNpsk0`` handshake, ``Noise_NNpsk0_25519_ChaChaPoly_SHA256`` (Noise spec rev. 34).

Pattern (§7.4 ``NN`` with the ``psk0`` modifier, §9)::

    NNpsk0:
      -> psk, e
      <- e, ee

The first message is authenticated by the pre-shared key alone (``psk`` is mixed in before ``e``);
the second by the pre-shared key and a Diffie-Hellman of both fresh ephemeral keys, so it proves
that the responder saw *this* first message. After it, :func:`split` gives one ChaCha20-Poly1305
key per direction: initiator → responder and responder → initiator. Both keys depend on the PSK
and on both ephemerals, so a message of an earlier run, or of the other direction, never opens.

The primitives come from ``cryptography`` (X25519, ChaCha20-Poly1305, HKDF-SHA256); this module
is only the Noise state machine (CipherState, SymmetricState, the two messages), checked byte for
byte against an independent implementation in the tests. Pure: the ephemeral private keys are
passed in, so the shell owns all randomness.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

from cryptography.exceptions import InvalidTag
from cryptography.hazmat.primitives import hashes
from cryptography.hazmat.primitives.asymmetric.x25519 import X25519PrivateKey, X25519PublicKey
from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305
from cryptography.hazmat.primitives.kdf.hkdf import HKDF

from hapnet.errors import WireError

PROTOCOL_NAME = b"Noise_NNpsk0_25519_ChaChaPoly_SHA256"
DH_BYTES = 32
HASH_BYTES = 32
AEAD_TAG_BYTES = 16
PSK_BYTES = 32


def nonce(n: int) -> bytes:
    """ChaCha20-Poly1305 nonce for counter ``n``: 32 zero bits then ``n`` little-endian (§12.3)."""
    return b"\x00\x00\x00\x00" + n.to_bytes(8, "little")


def _hkdf(chaining_key: bytes, material: bytes, outputs: int) -> list[bytes]:
    """Noise's HKDF (§4.3) is RFC 5869 HKDF with salt = chaining key and empty info."""
    okm = HKDF(hashes.SHA256(), HASH_BYTES * outputs, salt=chaining_key, info=b"").derive(material)
    return [okm[i * HASH_BYTES : (i + 1) * HASH_BYTES] for i in range(outputs)]


def _sha256(data: bytes) -> bytes:
    return hashlib.sha256(data).digest()


@dataclass(slots=True, repr=False)  # every state here is key material: no repr shows it
class _Symmetric:
    """Noise's SymmetricState with its CipherState (``k`` None: no key yet)."""

    ck: bytes
    h: bytes
    k: bytes | None = None
    n: int = 0

    @classmethod
    def start(cls, prologue: bytes) -> _Symmetric:
        h = PROTOCOL_NAME if len(PROTOCOL_NAME) == HASH_BYTES else _sha256(PROTOCOL_NAME)
        state = cls(h, h)
        state.mix_hash(prologue)
        return state

    def mix_hash(self, data: bytes) -> None:
        self.h = _sha256(self.h + data)

    def mix_key(self, material: bytes) -> None:
        self.ck, key = _hkdf(self.ck, material, 2)
        self.k, self.n = key, 0

    def mix_key_and_hash(self, material: bytes) -> None:
        self.ck, temp_h, key = _hkdf(self.ck, material, 3)
        self.mix_hash(temp_h)
        self.k, self.n = key, 0

    def encrypt_and_hash(self, plaintext: bytes) -> bytes:
        assert self.k is not None, "NNpsk0 always has a key before a payload"
        ciphertext = ChaCha20Poly1305(self.k).encrypt(nonce(self.n), plaintext, self.h)
        self.n += 1
        self.mix_hash(ciphertext)
        return ciphertext

    def decrypt_and_hash(self, ciphertext: bytes) -> bytes:
        assert self.k is not None
        try:
            plaintext = ChaCha20Poly1305(self.k).decrypt(nonce(self.n), ciphertext, self.h)
        except InvalidTag:
            raise WireError("handshake message does not authenticate", "bad_auth") from None
        self.n += 1
        self.mix_hash(ciphertext)
        return plaintext

    def split(self) -> tuple[bytes, bytes]:
        first, second = _hkdf(self.ck, b"", 2)
        return first, second


@dataclass(frozen=True, slots=True, repr=False)
class SessionKeys:
    """What a completed handshake gives both sides."""

    initiator_to_responder: bytes
    responder_to_initiator: bytes
    handshake_hash: bytes
    """Noise's ``h`` after the last message: unique to this handshake (the session's name)."""


def _public(private: X25519PrivateKey) -> bytes:
    return private.public_key().public_bytes_raw()


def _dh(private: X25519PrivateKey, public: bytes) -> bytes:
    try:
        return private.exchange(X25519PublicKey.from_public_bytes(public))
    except ValueError:  # an all-zero shared secret (a low-order point): refuse, as §12.1 allows
        raise WireError("ephemeral key is a low-order point", "bad_auth") from None


def private_key(seed: bytes) -> X25519PrivateKey:
    """An X25519 private key from 32 random bytes (the shell's entropy)."""
    return X25519PrivateKey.from_private_bytes(seed)


@dataclass(slots=True, repr=False)
class Initiator:
    """The initiator between its first message and the responder's answer."""

    _state: _Symmetric
    _e: X25519PrivateKey
    ephemeral_public: bytes

    @classmethod
    def write_first(
        cls, psk: bytes, prologue: bytes, e_seed: bytes, payload: bytes
    ) -> tuple[Initiator, bytes]:
        """``-> psk, e`` with ``payload``: returns the state and the message."""
        state = _Symmetric.start(prologue)
        state.mix_key_and_hash(psk)
        e = private_key(e_seed)
        e_pub = _public(e)
        state.mix_hash(e_pub)
        state.mix_key(e_pub)  # psk modifier: every e is also mixed into the key (§9.2)
        message = e_pub + state.encrypt_and_hash(payload)
        return cls(state, e, e_pub), message

    def read_second(self, message: bytes) -> tuple[bytes, SessionKeys]:
        """``<- e, ee``: the responder's payload and the session keys; WireError if forged."""
        if len(message) < DH_BYTES + AEAD_TAG_BYTES:
            raise WireError("handshake response too short")
        state = _Symmetric(self._state.ck, self._state.h, self._state.k, self._state.n)
        re = message[:DH_BYTES]
        state.mix_hash(re)
        state.mix_key(re)
        state.mix_key(_dh(self._e, re))
        payload = state.decrypt_and_hash(message[DH_BYTES:])
        first, second = state.split()
        return payload, SessionKeys(first, second, state.h)


@dataclass(slots=True, repr=False)
class Responder:
    """The responder after reading a first message, before answering it."""

    _state: _Symmetric
    initiator_ephemeral: bytes

    @classmethod
    def read_first(cls, psk: bytes, prologue: bytes, message: bytes) -> tuple[Responder, bytes]:
        """Read ``-> psk, e``: the state and the initiator's payload; WireError if forged."""
        if len(message) < DH_BYTES + AEAD_TAG_BYTES:
            raise WireError("handshake hello too short")
        state = _Symmetric.start(prologue)
        state.mix_key_and_hash(psk)
        ie = message[:DH_BYTES]
        state.mix_hash(ie)
        state.mix_key(ie)
        payload = state.decrypt_and_hash(message[DH_BYTES:])
        return cls(state, ie), payload

    def write_second(self, e_seed: bytes, payload: bytes) -> tuple[bytes, SessionKeys]:
        """``<- e, ee`` with ``payload``: the message and the session keys."""
        state = self._state
        e = private_key(e_seed)
        e_pub = _public(e)
        state.mix_hash(e_pub)
        state.mix_key(e_pub)
        state.mix_key(_dh(e, self.initiator_ephemeral))
        message = e_pub + state.encrypt_and_hash(payload)
        first, second = state.split()
        return message, SessionKeys(first, second, state.h)


def warm_up() -> None:
    """Run one throwaway handshake, so the first real one (inside a tick) pays no one-time
    library initialisation: measured here at ~7 ms for the first HELLO of a process."""
    psk, prologue = bytes(PSK_BYTES), b"warm-up"
    initiator, first = Initiator.write_first(psk, prologue, bytes(range(32)), b"")
    responder, _ = Responder.read_first(psk, prologue, first)
    second, keys = responder.write_second(bytes(range(1, 33)), b"")
    initiator.read_second(second)
    ChaCha20Poly1305(keys.initiator_to_responder).encrypt(nonce(0), b"", b"")
