"""Recording the ports the simulator builds (for their fault and clip counters)."""

from __future__ import annotations

from typing import Any

import pytest

import hapnet.sim.sides as sides


def spy_ports(monkeypatch: pytest.MonkeyPatch, *classes: Any) -> list[Any]:
    """Each of ``classes`` (the simulator's port classes, by their names in hapnet.sim.sides,
    which builds them) replaced by a subclass that records its instances, in the order built."""
    ports: list[Any] = []
    for cls in classes:

        class Spied(cls):  # type: ignore[misc, valid-type]
            def __init__(self, *args: Any, **kwargs: Any) -> None:
                super().__init__(*args, **kwargs)
                ports.append(self)

        monkeypatch.setattr(sides, cls.__name__, Spied)
    return ports
