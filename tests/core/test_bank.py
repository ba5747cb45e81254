"""A bank of independent event codecs is, channel by channel, the streaming codec run on that
channel alone: the same frames at the same samples and the same output, to the bit; and on the
simulator's closed loop the bank's channels are independent stimuli."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core.codecs import get_codec
from hapnet.core.codecs.bank import BankFrame, bank_of
from hapnet.core.codecs.base import Decoder, Encoder

TS = 1e-3
EVENT_CODECS = [
    ("db", 10),
    ("dbp", 10),
    ("dbp", 3),
    ("edsev", 10),
    ("edsev", 3),
    ("edslin", 10),
    ("edslin", 4),
]


def waves(seed: int, samples: int, channels: int) -> np.ndarray:
    """Piecewise-smooth waves with jumps (impacts), different in every channel."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, 0.02, (samples, channels))
    jumps = (rng.random((samples, channels)) < 0.01) * rng.normal(0.0, 1.0, (samples, channels))
    result: np.ndarray = np.cumsum(steps + jumps, axis=0)
    return result


def run(encoder: Encoder, decoder: object, x: np.ndarray) -> tuple[np.ndarray, list[object]]:
    """Encode, deliver at once and play, one sample per step (the order of the stream)."""
    out = np.empty_like(x)
    frames: list[object] = []
    for n in range(x.shape[0]):
        for emission in encoder.push(x[n : n + 1]):
            decoder.receive(emission.frame)  # type: ignore[attr-defined]
            frames.append(emission.frame)
        out[n] = decoder.play(1).values[0]  # type: ignore[attr-defined]
    return out, frames


def alone(codec: str, k: int, x: np.ndarray) -> tuple[np.ndarray, list[list[object]]]:
    """Each channel through its own streaming codec."""
    spec = get_codec(codec)
    outs, frames = [], []
    for c in range(x.shape[1]):
        encoder = spec.make_encoder(k, (1,), TS)
        decoder: Decoder = spec.make_decoder(k, (1,), TS)
        out, sent = run(encoder, decoder, x[:, c : c + 1])
        outs.append(out[:, 0])
        frames.append(sent)
    return np.stack(outs, axis=1), frames


def check_equal(codec: str, k: int, x: np.ndarray) -> None:
    expected, expected_frames = alone(codec, k, x)
    encoder, decoder = bank_of(
        codec, k, (x.shape[1],), TS, get_codec(codec).make_decoder(k, (1,), TS).policy
    )
    got, bank_frames = run(encoder, decoder, x)
    np.testing.assert_array_equal(got, expected)
    for c in range(x.shape[1]):
        mine = [f for f in bank_frames if isinstance(f, BankFrame) and f.sent[c]]
        assert [f.first_sample for f in mine] == [f.first_sample for f in expected_frames[c]]  # type: ignore[attr-defined]
        for f, g in zip(mine, expected_frames[c], strict=True):
            np.testing.assert_array_equal(f.values[:, c], g.values[:, 0])  # type: ignore[attr-defined]
            assert f.modes[c] == g.modes[0]  # type: ignore[attr-defined]
            assert f.energy_in_j[c] == g.energy_in_j[0]  # type: ignore[attr-defined]


@pytest.mark.parametrize(("codec", "k"), EVENT_CODECS)
def test_each_channel_is_the_codec_alone_to_the_bit(codec: str, k: int) -> None:
    check_equal(codec, k, waves(1, 1500, 6))


@settings(max_examples=15, deadline=None)
@given(
    codec=st.sampled_from(["db", "dbp", "edsev", "edslin"]),
    k=st.integers(1, 12),
    seed=st.integers(0, 10_000),
    scale=st.sampled_from([1e-3, 0.1, 1.0, 30.0]),
)
def test_each_channel_is_the_codec_alone_for_any_signal(
    codec: str, k: int, seed: int, scale: float
) -> None:
    check_equal(codec, k, scale * waves(seed, 300, 3))


def test_channels_do_not_trigger_each_other() -> None:
    """One channel's events do not send frames for a quiet one, as one encoder over both would
    (there, one packet carries every DoF): the quiet channel sends what it sends alone."""
    x = np.zeros((400, 2))
    x[:, 0] = waves(2, 400, 1)[:, 0] * 10  # busy
    x[:, 1] = 0.0  # quiet: only the horizon sends
    policy = get_codec("edsev").make_decoder(10, (1,), TS).policy
    encoder, decoder = bank_of("edsev", 10, (2,), TS, policy)
    _, frames = run(encoder, decoder, x)
    quiet = sum(bool(f.sent[1]) for f in frames)  # type: ignore[attr-defined]
    _, quiet_alone = alone("edsev", 10, x[:, 1:])
    spec = get_codec("edsev")
    _, shared = run(spec.make_encoder(10, (2,), TS), spec.make_decoder(10, (2,), TS), x)
    assert quiet == len(quiet_alone[0]) < len(shared)
