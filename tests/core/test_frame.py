"""A Frame reads the same in its two forms (the batch codecs' arrays, the tick's and the wire's
flat floats), and on the wire the two are the same bytes."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hapnet.core.codecs import Frame
from hapnet.core.codecs.bank import BankFrame
from hapnet.wire.packet import Datagram, body, datagram_bytes, decode_body, packed_datagram_bytes

FINITE = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def frames(draw: st.DrawFn) -> tuple[Frame, Frame]:
    """The same frame built as arrays and from its flat floats."""
    width, dof = draw(st.integers(1, 3)), draw(st.integers(1, 6))
    values = draw(st.lists(FINITE, min_size=width * dof, max_size=width * dof))
    energy = draw(st.lists(st.floats(0.0, 1e300), min_size=dof, max_size=dof))
    modes = draw(st.lists(st.integers(0, 10), min_size=dof, max_size=dof))
    first = draw(st.integers(0, 1 << 40))
    arrays = Frame(
        first,
        np.array(values).reshape(width, dof),
        np.array(energy),
        np.array(modes, np.uint8),
    )
    floats = Frame.of_floats(first, tuple(values), tuple(energy), bytes(modes))
    return arrays, floats


def _read(frame: Frame) -> tuple[object, ...]:
    v, e, m = frame.values, frame.energy_in_j, frame.modes
    arrays = tuple((a.dtype.str, a.shape, a.tobytes()) for a in (v, e, m))
    flat = (frame.flat_values(), frame.energy_floats(), frame.mode_bytes())
    return (frame.first_sample, frame.dof, frame.width, *arrays, *flat)


@given(frames())
def test_both_forms_read_the_same(pair: tuple[Frame, Frame]) -> None:
    arrays, floats = pair
    assert _read(arrays) == _read(floats)


@given(frames())
def test_both_forms_give_their_arrays_shapes_before_and_after_a_read(
    pair: tuple[Frame, Frame],
) -> None:
    arrays, floats = pair
    before = floats.shapes
    assert before == arrays.shapes == (arrays.values.shape, (arrays.dof,), (arrays.dof,))
    floats.values  # noqa: B018 (a reader makes one array: the shapes are still the frame's)
    assert floats.shapes == before
    floats.energy_in_j  # noqa: B018
    assert floats.shapes == before


@given(frames())
def test_both_forms_are_the_same_bytes_on_the_wire(pair: tuple[Frame, Frame]) -> None:
    sent = [body(Datagram(1, 2, 3, 10, frame, 4, 5, 6, 0, 7)) for frame in pair]
    assert sent[0] == sent[1]


def test_a_frame_of_floats_builds_no_array_that_nobody_reads() -> None:
    """The 1 kHz path (a tick's frame sent, a datagram's frame played) reads floats only."""
    frame = Frame.of_floats(10, (0.5,), (2.0,), bytes([2]))
    plaintext = body(Datagram(1, 2, 3, 10, frame, 4, 5, 6, 0, 7))
    assert datagram_bytes(frame, 1, 10) == packed_datagram_bytes(frame, 1, 10)  # sized too
    decoded = decode_body(plaintext, 1, 2).frame
    for f in (frame, decoded):
        assert (f.flat_values(), f.energy_floats(), f.mode_bytes()) == ((0.5,), (2.0,), b"\x02")
        assert f._values is None and f._energy is None and isinstance(f._modes, bytes)


@given(frames())
def test_a_frame_pickles_in_either_form(pair: tuple[Frame, Frame]) -> None:
    for frame in pair:
        assert _read(pickle.loads(pickle.dumps(frame))) == _read(frame)


def test_a_bank_frame_keeps_its_sent_channels_through_pickle() -> None:
    sent = np.array([True, False])
    frame = BankFrame(3, np.zeros((1, 2)), np.ones(2), np.zeros(2, np.uint8), sent)
    back = pickle.loads(pickle.dumps(frame))
    assert isinstance(back, BankFrame) and back.sent.tolist() == [True, False]
    assert _read(back) == _read(frame)


@pytest.mark.parametrize("name", ["first_sample", "values", "energy_in_j", "modes", "sent"])
def test_a_frame_is_read_only(name: str) -> None:
    frame = BankFrame(0, np.zeros((1, 1)), np.zeros(1), np.zeros(1, np.uint8), np.ones(1, bool))
    with pytest.raises(AttributeError):
        setattr(frame, name, None)
