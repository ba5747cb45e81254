"""The lowest of a path's energy margin over every tick, taken only where it can fall (pure).

An endpoint reports each path's lowest margin per channel (DESIGN.md §3): outgoing,
``E_in − E_out`` of the encoder's mirror (eq. 8-9); incoming, the ledger's ``credit − debit``
(eq. 15). Taken after every tick that is two list passes at 1 kHz for a number that can only
move at a few of them:

* **outgoing**, ``E_in`` only grows (each sample adds ``Ts·x² ≥ 0``) and ``E_out`` moves only
  when a frame is sent, so between frames the margin rises: its lowest is at the first tick
  after each frame (:class:`LowestAfterChanges`);
* **incoming**, the debit only grows (each play spends ``≥ 0``) and the credit moves only when
  a frame's claim arrives, so between claims the balance falls: its lowest is at the last tick
  that played before each claim (:class:`LowestBeforeChanges`).

Both are exact in floating point: adding a non-negative number never lowers a double, and
``a − b`` is monotone in each argument under IEEE rounding. ``tests/core/test_margins.py`` holds
each equal, at every prefix, to the minimum over every observation of any sequence that keeps
its premise; ``tests/core/test_endpoint.py`` holds the endpoint's to it on lossy links.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

Values = Callable[[], Sequence[float]]
"""The margin now, per channel (called only when it is taken)."""


def _lower(lowest: list[float], values: Sequence[float]) -> list[float]:
    return [min(low, value) for low, value in zip(lowest, values, strict=True)]


class LowestAfterChanges:
    """The lowest of a margin that can only rise between :meth:`changed` calls, over every
    :meth:`observe` (``inf`` before the first)."""

    def __init__(self, channels: int) -> None:
        self.lowest = [math.inf] * channels
        self.due = True
        """Whether the next observation may be lower than every one before (a change since)."""

    def changed(self) -> None:
        """The margin may have fallen (a frame was sent, or the encoder is new)."""
        self.due = True

    def observe(self, values: Values) -> None:
        """A tick ended: take the margin if it may be a new lowest."""
        if self.due:
            self.lowest = _lower(self.lowest, values())
            self.due = False


class LowestBeforeChanges:
    """The lowest of a margin that can only fall between :meth:`changing` calls, over every
    :meth:`observed` tick (``inf`` before the first)."""

    def __init__(self, channels: int) -> None:
        self._lowest = [math.inf] * channels
        self._pending = False
        """Whether a tick was observed since the margin was last taken."""

    def observed(self) -> None:
        """A tick ended whose margin counts (it played)."""
        self._pending = True

    def changing(self, values: Values) -> None:
        """The margin is about to rise (a claim arrives, the ledger is replaced): the margin
        now is the last observed tick's, the lowest since the last change."""
        if self._pending:
            self._lowest = _lower(self._lowest, values())
            self._pending = False

    def lowest(self, values: Values) -> list[float]:
        """The lowest over every observed tick so far (``values``: the margin now)."""
        self.changing(values)
        return list(self._lowest)
