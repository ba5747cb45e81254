"""Each codec's path object answers what the endpoint asks of a codec (hapnet.core.paths)."""

from __future__ import annotations

import numpy as np
import pytest

from hapnet.core.codecs import Frame, codec_names, get_codec
from hapnet.core.paths import MmPath, WavePath, codec_path
from hapnet.errors import ConfigError

TS_S = 1e-3


def _k(name: str) -> int:
    return 1 if name == "raw" else 10


@pytest.mark.parametrize("name", [n for n in codec_names() if n != "mm"])
def test_a_wave_path_skips_with_a_zero_wave_and_filters(name: str) -> None:
    path = codec_path(get_codec(name), "command", _k(name), 3, TS_S)
    assert isinstance(path, WavePath)
    assert path.sample_shape == (3,) and path.wave_filter
    skipped = path.skipped(np.array([1.0, -2.0, 3.0]), 4)
    assert skipped.shape == (4, 3) and not skipped.any(), "no energy for samples not produced"
    encoder = path.encoder()
    encoder.run(skipped)
    assert encoder.energy_in_j == [0.0, 0.0, 0.0]
    frame = Frame(0, np.zeros((1, 3)), np.zeros(3), np.zeros(3, dtype=np.uint8))
    assert path.refusal(frame) is None


def test_an_mm_path_holds_information_and_refuses_the_other_paths_width() -> None:
    command = codec_path(get_codec("mm"), "command", 18, 2, TS_S)
    reflection = codec_path(get_codec("mm"), "reflection", 18, 2, TS_S)
    assert isinstance(command, MmPath) and isinstance(reflection, MmPath)
    assert command.sample_shape == (2, 2) and reflection.sample_shape == (3, 2)
    assert not command.wave_filter and not reflection.wave_filter
    last = [0.01, 0.02, 0.3, -0.4]  # the tick's flat sample: x per DoF, then v per DoF
    held = command.skipped(last, 3)
    np.testing.assert_array_equal(held, np.broadcast_to([0.01, 0.02, 0.0, 0.0], (3, 4)))
    # the position held, at rest: the robot holds there, and the encoder sends just that
    frames = command.encoder().run(command.skipped(last, 200))  # the bucket starts empty
    assert frames and all(f.flat_values() == (0.01, 0.02, 0.0, 0.0) for f in frames)
    model = [0.0, 0.0, 400.0, 300.0, 5.0, 6.0]
    np.testing.assert_array_equal(reflection.skipped(model, 2), np.stack([model, model]))
    modes = np.zeros(2, dtype=np.uint8)
    wide = Frame(0, np.zeros((3, 2)), np.zeros(2), modes)
    narrow = Frame(0, np.zeros((2, 2)), np.zeros(2), modes)
    assert command.refusal(narrow) is None and reflection.refusal(wide) is None
    assert "3 values per DoF on the command path" in str(command.refusal(wide))
    assert "2 values per DoF on the reflection path" in str(reflection.refusal(narrow))


def test_a_path_validates_k_for_its_codec() -> None:
    with pytest.raises(ConfigError, match="k"):
        codec_path(get_codec("raw"), "command", 10, 1, TS_S)
    with pytest.raises(ConfigError, match="k"):
        codec_path(get_codec("mm"), "reflection", 0, 1, TS_S)
    with pytest.raises(ValueError, match="command, reflection"):
        codec_path(get_codec("eds"), "sideways", 10, 1, TS_S)


@pytest.mark.parametrize("name", codec_names())
def test_the_batch_job_runs_over_any_channels(name: str) -> None:
    """The simulator's path (one channel per trial in perceive): the sample shape the decoder
    plays, a frame per k samples or events, and raw's bytes only where a byte ratio judges."""
    from hapnet.core.codecs.bank import BankDecoder, BankEncoder, DeadbandBankEncoder

    path = codec_path(get_codec(name), "reflection", _k(name), 2, TS_S)
    for channels, independent in (((2, 5), False), ((6,), True)):  # DoF × trials; trials
        shape = path.batch_sample_shape(channels)
        assert shape == ((3, *channels) if name == "mm" else channels)
        encoder = path.batch_encoder(channels, independent)
        decoder = path.batch_decoder(channels, independent)
        banked = independent and get_codec(name).event and get_codec(name).path == "wave"
        assert isinstance(encoder, BankEncoder | DeadbandBankEncoder) == banked
        assert isinstance(decoder, BankDecoder) == banked
        waves = np.random.default_rng(0).normal(0.0, 1.0, (40, *shape))
        assert encoder.push(waves), "frames come out"
    raw = path.raw_bytes(100)
    assert (raw is not None and raw > 0) if name == "mm" else raw is None
