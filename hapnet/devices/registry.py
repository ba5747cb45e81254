"""Finding a device: a built-in name, an entry point of ``hapnet.devices``, or ``MODULE:FACTORY``.

``FACTORY(dof: int, period_s: float)`` returns the device (docs/devices.md). Built in:

* ``sim`` (the default): the simulated plants as wave ports, the HSI solved implicitly;
* ``sim-measured``: the same plants behind the device protocol, measured then actuated.

An installed package registers more with an entry point in the ``hapnet.devices`` group, e.g.
``forcedimension = "hapnet.devices.forcedimension:open_device"`` (``hapnet[forcedimension]``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from hapnet.errors import ConfigError

if TYPE_CHECKING:
    from importlib.metadata import EntryPoints


def entry_points(group: str) -> EntryPoints:
    """The installed entry points of ``group``; importlib.metadata (and the email package it
    brings) is imported only when a device is looked up by name, not at every daemon's start."""
    from importlib.metadata import entry_points as installed

    return installed(group=group)


GROUP = "hapnet.devices"
BUILTIN = ("sim", "sim-measured", "sim-impedance")

Factory = Callable[[int, float], Any]


def available() -> list[str]:
    """Every device name this installation knows (built-ins, then entry points)."""
    return [*BUILTIN, *sorted(ep.name for ep in entry_points(group=GROUP))]


def load_factory(spec: str) -> Factory:
    """The factory ``spec`` names: ``MODULE:FACTORY`` or an entry point's name. A module that
    does not import, a missing name or a factory that is not callable is a :class:`ConfigError`
    naming ``device`` and what was wrong."""
    if ":" in spec:
        module_name, _, attribute = spec.partition(":")
        try:
            module = importlib.import_module(module_name)
        except Exception as exc:  # any import-time error of a user's module is named, not raised
            raise ConfigError(
                "device", spec, f"an importable module ({type(exc).__name__}: {exc})"
            ) from exc
        factory = getattr(module, attribute, None)
    else:
        found = [ep for ep in entry_points(group=GROUP) if ep.name == spec]
        if not found:
            raise ConfigError(
                "device", spec, "one of " + ", ".join(available()) + ", or MODULE:FACTORY"
            )
        try:
            factory = found[0].load()
        except Exception as exc:
            raise ConfigError("device", spec, f"a loadable entry point ({exc})") from exc
    if not callable(factory):
        raise ConfigError("device", spec, "MODULE:FACTORY naming a callable FACTORY(dof, period_s)")
    return factory  # type: ignore[no-any-return]


MUJOCO = ("mujoco:", "mujoco-impedance:")
"""``mujoco:SCENE``: a MuJoCo scene as the teleoperator's robot (:mod:`hapnet.devices.mujoco`)."""


def open_device(spec: str, dof: int, period_s: float) -> Any:
    """Call the factory and check the device has ``measure`` and ``actuate``."""
    if spec.startswith(MUJOCO):
        from hapnet.devices.mujoco import open_scene  # the engine only when asked for

        return open_scene(spec, dof, period_s)
    factory = load_factory(spec)
    try:
        device = factory(dof, period_s)
    except Exception as exc:
        raise ConfigError(
            "device", spec, f"a factory that opens ({type(exc).__name__}: {exc})"
        ) from exc
    missing = [name for name in ("measure", "actuate") if not callable(getattr(device, name, None))]
    if missing:
        raise ConfigError(
            "device", spec, "a device with measure() and actuate(): no " + ", ".join(missing)
        )
    return device
