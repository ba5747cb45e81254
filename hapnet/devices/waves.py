"""Wave ports in floats and in arrays: the adapters between the tick and the batch loop.

On a wave path the tick hands its device one float per DoF, as a list, and takes a list back
(:mod:`hapnet.core.tick`; numpy only at the edges). hapnet's own ports (the plants of
:mod:`hapnet.plant.tick`, the measured ports of :mod:`hapnet.devices.port`) say so with
``wave_floats = True``. Two edges meet the other form:

* a wave port written against arrays (a user's own, given to ``hapnet.Link``) is stepped through
  :class:`FloatWaves`, which gives it an array and returns its wave as floats;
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
    """An array wave port as a float one (the tick's side)."""

    wave_floats = True

    def step(self, wave_in: list[float]) -> list[float]:
        wave_out: list[float] = np.asarray(self.port.step(np.array(wave_in)), float).tolist()
        return wave_out

    def safe_step(self) -> list[float]:
        wave_out: list[float] = np.asarray(self.port.safe_step(), float).tolist()
        return wave_out


class ArrayWaves(_Adapter):
    """A float wave port as an array one (the batch loop's side)."""

    wave_floats = False

    def step(self, wave_in: FloatArray) -> FloatArray:
        return np.array(self.port.step(wave_in.tolist()))

    def safe_step(self) -> FloatArray:
        return np.array(self.port.safe_step())


def tick_port(port: Any) -> WavePort:
    """``port`` as the tick steps it: itself if it speaks floats, else through
    :class:`FloatWaves`."""
    adapted: WavePort = port if speaks_floats(port) else FloatWaves(port)
    return adapted


def array_port(port: Any) -> Any:
    """``port`` as the batch loop steps it: through :class:`ArrayWaves` if it speaks floats."""
    return ArrayWaves(port) if speaks_floats(port) else port
