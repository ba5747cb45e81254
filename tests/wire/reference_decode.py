"""The wire v3 body decoder as first written (numpy per field), kept as the reference that the
lean decoder (:func:`hapnet.wire.packet.decode_body`) must equal on every input: the same
datagram, or the same :class:`~hapnet.errors.WireError` message."""

from __future__ import annotations

import numpy as np

from hapnet.core.codecs import FrameMode, codec_by_wire_id
from hapnet.core.codecs.base import Frame
from hapnet.core.energy import FloatArray
from hapnet.errors import WireError

# The msgpack read and the integer checks are unchanged: only the float and mode checks went lean.
from hapnet.wire.packet import _FLAG_BITS, MAX_DOF, Datagram, _int, _unpack

_U63 = (1 << 63) - 1
_BODY_FIELDS = 12


def decode_body(plaintext: bytes, session: int, seq: int) -> Datagram:
    """Strictly decode a frame body; raises only WireError."""
    fields = _unpack(plaintext, _BODY_FIELDS)
    first_sample = _int(fields[0], "first_sample", 0, _U63)
    codec_id = _int(fields[1], "codec", 0, 255)
    spec = codec_by_wire_id(codec_id)
    if spec is None:
        raise WireError(f"codec {codec_id} unknown")
    k = _int(fields[2], "k", 1, 1_000_000)
    dof = _int(fields[3], "dof", 1, MAX_DOF)
    if first_sample % spec.frame_k(k):
        raise WireError(f"first_sample {first_sample} not aligned to k = {k}")
    values = _floats(
        fields[4], "values", _widths(spec.frame_widths or (spec.values_per_frame,), dof)
    )
    width = values.shape[0] // dof
    energy = _floats(fields[5], "energy_in_j", dof)
    if np.any(energy < 0):
        raise WireError("energy_in_j: negative")
    modes_raw = fields[6]
    if type(modes_raw) is not bytes or len(modes_raw) != dof:
        raise WireError(f"modes: expected {dof} bytes")
    modes = np.frombuffer(modes_raw, dtype=np.uint8).copy()
    if np.any(modes > max(FrameMode)):
        raise WireError("modes: unknown mode")
    send_ns = _int(fields[7], "send_ns", 0, _U63)
    echo_ns = _int(fields[8], "echo_ns", 0, _U63)
    hold_ns = _int(fields[9], "hold_ns", 0, _U63)
    flags = _int(fields[10], "flags", 0, 255)
    if flags & ~_FLAG_BITS:
        raise WireError(f"flags {flags:#04x}: unknown bits")
    ack_seq = _int(fields[11], "ack_seq", 0, _U63)
    frame = Frame(first_sample, values.reshape(width, dof), energy, modes)
    return Datagram(session, seq, codec_id, k, frame, send_ns, echo_ns, hold_ns, flags, ack_seq)


def _widths(widths: tuple[int, ...], dof: int) -> tuple[int, ...]:
    return tuple(w * dof for w in widths)


def _floats(value: object, name: str, count: int | tuple[int, ...]) -> FloatArray:
    counts = (count,) if isinstance(count, int) else count
    if type(value) is not bytes or len(value) not in {8 * c for c in counts}:
        expected = " or ".join(str(8 * c) for c in counts)
        raise WireError(f"{name}: expected {expected} bytes of float64")
    array = np.frombuffer(value, dtype="<f8").astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise WireError(f"{name}: non-finite value")
    return array
