"""The adapters between the tick's float waves and array wave ports (hapnet.devices.waves)."""

from __future__ import annotations

import numpy as np

from hapnet.devices.waves import ArrayWaves, FloatWaves, array_port, speaks_floats, tick_port
from hapnet.plant import HsiArm, make_intent
from hapnet.plant.tick import TickHsiArm


def test_an_array_port_steps_in_floats_and_a_float_port_in_arrays() -> None:
    intent = make_intent("probe", 0.02, 2, seed=3)
    arrays, floats = HsiArm(40.0, 1e-3, intent), TickHsiArm(40.0, 1e-3, intent)
    as_floats, as_arrays = tick_port(arrays), array_port(floats)
    assert isinstance(as_floats, FloatWaves) and isinstance(as_arrays, ArrayWaves)
    assert tick_port(floats) is floats and array_port(arrays) is arrays
    assert speaks_floats(as_floats) and not speaks_floats(as_arrays)
    for n, wave in enumerate(np.random.default_rng(0).normal(0.0, 2.0, (300, 2))):
        out = as_floats.safe_step() if n % 50 == 7 else as_floats.step(wave.tolist())
        back = as_arrays.safe_step() if n % 50 == 7 else as_arrays.step(wave)
        assert isinstance(out, list) and all(type(v) is float for v in out)
        assert isinstance(back, np.ndarray) and np.array_equal(back, out)
    # Everything else is the port's own, read through the adapter.
    assert as_floats.position_m is arrays.position_m and as_arrays.force_n is floats.force_n


def test_link_steps_a_wave_port_written_for_arrays_through_the_adapter() -> None:
    """hapnet.Link's tick hands its device floats: an array wave port of the user's own is
    wrapped; hapnet's float plants are not."""
    from hapnet import Link
    from hapnet.keys import LOOPBACK_KEY

    intent = make_intent("probe", 0.02, 1, seed=0)
    user_port = HsiArm(40.0, 1e-3, intent)
    wrapped = Link("operator", user_port, LOOPBACK_KEY)._port((1,))
    assert isinstance(wrapped, FloatWaves) and wrapped.port is user_port
    ours = TickHsiArm(40.0, 1e-3, intent)
    assert Link("operator", ours, LOOPBACK_KEY)._port((1,)) is ours


class _ModelPort:
    """An mm operator port of a user's own, written for arrays: ``(3, dof)`` models in,
    ``(2, dof)`` ``(x, v)`` out."""

    position_m = velocity_m_per_s = force_n = np.zeros(2)

    def __init__(self) -> None:
        self.models: list[np.ndarray] = []

    def step(self, model: np.ndarray) -> np.ndarray:
        self.models.append(model)
        return np.array([[0.01, 0.02], [0.3, -0.4]])

    def safe_step(self) -> np.ndarray:
        return np.zeros((2, 2))


def test_an_mm_port_written_for_arrays_gets_its_arrays_and_is_read_back_flat() -> None:
    """On an mm link the tick's sample is a flat list (width rows of dof in turn): a port of
    the user's own that works on arrays gets the (width, dof) model and is read back flat."""
    from hapnet import Link
    from hapnet.keys import LOOPBACK_KEY

    user = _ModelPort()
    link = Link("operator", user, LOOPBACK_KEY, codec="mm", k=18, dof=2)
    port = link._port((3, 2))
    assert isinstance(port, FloatWaves)
    out = port.step([0.0, 0.1, 400.0, 300.0, 5.0, 6.0])
    np.testing.assert_array_equal(user.models[0], [[0.0, 0.1], [400.0, 300.0], [5.0, 6.0]])
    assert out == [0.01, 0.02, 0.3, -0.4] and port.safe_step() == [0.0] * 4
