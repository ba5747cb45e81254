"""Wave ports in floats and in arrays: the adapters between the tick and the batch loop.

The tick hands its device one flat list of floats a sample, and takes one back
(:mod:`hapnet.core.tick`; numpy only at the edges): one float per DoF on a wave path, mm's
``width`` rows of ``dof`` in turn (:mod:`hapnet.core.mm.tick`). hapnet's own ports (the plants of
:mod:`hapnet.plant.tick`, the measured ports of :mod:`hapnet.devices.port` and
:mod:`hapnet.devices.mm`) say so with ``wave_floats = True``. Two edges meet the other form:

* a port written against arrays (a user's own, given to ``hapnet.Link``) is stepped through
  :class:`FloatWaves`, which gives it the sample's array (``(dof,)``, or mm's ``(width, dof)``)
  and returns its own flattened;
* the simulator's closed loop (:func:`hapnet.sim.loop.run_loop`) carries arrays of any channel
  shape, and steps a float port through :class:`ArrayWaves`.

Everything else a port has (its state, faults, ``close``) is read through either adapter.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.endpoint import WavePort


def speaks_floats(port: Any) -> bool:
    """Whether ``port`` takes and returns a tick's waves as floats."""
    return bool(getattr(port, "wave_floats", False))


class _Adapter:
    """Delegates every attribute but the two steps to the port it wraps."""

    def __init__(self, port: Any) -> None:
        self.port = port

    def __getattr__(self, name: str) -> Any:
        return getattr(self.port, name)


class FloatWaves(_Adapter):
    """An array port as a float one (the tick's side): the tick's flat sample in as the array
    of ``shape`` (``(dof,)`` waves; mm's ``(width, dof)``), the port's array out flattened,
    row-major, as the tick carries it."""

    wave_floats = True

    def __init__(self, port: Any, shape: tuple[int, ...] | None = None) -> None:
        super().__init__(port)
        self.shape = shape

    def step(self, wave_in: list[float]) -> list[float]:
        given = np.array(wave_in) if self.shape is None else np.reshape(wave_in, self.shape)
        wave_out: list[float] = np.ravel(np.asarray(self.port.step(given), float)).tolist()
        return wave_out

    def safe_step(self) -> list[float]:
        wave_out: list[float] = np.ravel(np.asarray(self.port.safe_step(), float)).tolist()
        return wave_out


class ArrayWaves(_Adapter):
    """A float wave port as an array one (the batch loop's side)."""

    wave_floats = False

    def step(self, wave_in: FloatArray) -> FloatArray:
        return np.array(self.port.step(wave_in.tolist()))

    def safe_step(self) -> FloatArray:
        return np.array(self.port.safe_step())


def tick_port(port: Any, shape: tuple[int, ...] | None = None) -> WavePort:
    """``port`` as the tick steps it: itself if it speaks floats, else through
    :class:`FloatWaves` (``shape``: the received sample's array, ``(dof,)`` or mm's
    ``(width, dof)``)."""
    adapted: WavePort = port if speaks_floats(port) else FloatWaves(port, shape)
    return adapted


def array_port(port: Any) -> Any:
    """``port`` as the batch loop steps it: through :class:`ArrayWaves` if it speaks floats."""
    return ArrayWaves(port) if speaks_floats(port) else port
