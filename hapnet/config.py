"""Daemon configuration: TOML files plus command-line overrides, validated field by field.

A config file is a flat TOML table with the keys of :class:`DaemonConfig`; an unknown key, a wrong
type or a value out of range is a :class:`~hapnet.errors.ConfigError` naming the field and the
allowed range. ``deploy/operator.toml`` and ``deploy/teleoperator.toml`` are examples.
"""

from __future__ import annotations

import contextlib
import dataclasses
import ipaddress
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hapnet.aio.realtime import DEFAULT_PRIORITY, MODES, RealtimeRequest
from hapnet.core.codecs import get_codec
from hapnet.core.receive import WAVE_FILTER_HZ
from hapnet.core.wave import WAVE_IMPEDANCE_N_S_PER_M
from hapnet.devices.port import PortLimits
from hapnet.endpoint import EndpointConfig
from hapnet.errors import ConfigError, ConfigFileError
from hapnet.plant.environment import ENVIRONMENTS
from hapnet.plant.operator import SCENARIOS

SPIN_MAX_FRACTION = 0.6
"""The most of each period ``spin_us`` may take. The kernel lets real-time threads run 95 % of
each second (``sched_rt_runtime_us``); measured here, a 950 µs spin at 1 kHz was throttled into
50 ms stalls (150 ticks skipped in 4 s) and 800 µs still stalled 6.9 ms, where 600 µs did not."""


def parse_address(field: str, text: str) -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 as ``[::1]:PORT``) to a tuple."""
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConfigError(field, text, "HOST:PORT with a port from 0 to 65535")
    return host, int(port)


def is_loopback_host(host: str) -> bool:
    """``localhost`` or a loopback address (127.0.0.0/8, ::1); a name is not resolved here."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    """Everything ``hapnet operator`` / ``hapnet teleoperator`` take."""

    role: str = "operator"
    listen: str = "127.0.0.1:0"
    """Local address to bind."""
    peer: str | None = None
    """The other side's address; if absent, learnt from the first authenticated datagram."""
    codec: str = "eds"
    k: int = 10
    margin_ms: float = 5.0
    """Playout margin over the lowest observed transit, absorbing jitter (``--margin-ms``; it was
    ``delay_ms``, a name the network's delay has everywhere else)."""
    b: float = WAVE_IMPEDANCE_N_S_PER_M
    """Wave impedance in N·s/m."""
    dof: int = 1
    fs_hz: float = 1000.0
    env: str = "medium"
    """Teleoperator: the simulated environment."""
    scenario: str = "probe"
    """Operator: what the simulated hand does."""
    seed: int = 0
    key_file: str | None = None
    seconds: float | None = None
    """How long to run; None: until SIGINT/SIGTERM."""
    watchdog_ms: float = 250.0
    log: str | None = None
    """MCAP log file; never overwritten (``-1``, ``-2``… is added to the name instead)."""
    realtime: str = "auto"
    """The tick thread's scheduling: ``auto`` (ask for SCHED_FIFO and locked memory, say what
    was granted), ``on`` (refuse to run without them) or ``off``."""
    rt_priority: int = DEFAULT_PRIORITY
    """SCHED_FIFO priority of the tick thread (1-99)."""
    cpu: int | None = None
    """Pin the tick thread to this CPU (one isolated from others: deploy/README.md)."""
    spin_us: int = 0
    """The last part of each wait before a deadline spent spinning instead of sleeping: it
    removes the wake-up latency (measured in docs/timing.md) for that share of a core."""
    device: str = "sim"
    """The device: ``sim`` (the simulated plant), ``sim-measured`` (the same behind the device
    protocol), a name from the ``hapnet.devices`` entry points, or ``MODULE:FACTORY``
    (docs/devices.md)."""
    max_force_n: float = 40.0
    """A measured device's force limit: operator commands are clipped to it."""
    wave_filter_hz: float = WAVE_FILTER_HZ
    """Cut-off of the passive low-pass on the received wave (0: none; docs/findings.md)."""
    foxglove: str | None = None
    """``HOST:PORT``: serve the log's channels live over Foxglove's WebSocket protocol
    (``hapnet[live]``); None: no live view. A loopback address unless ``foxglove_public``."""
    foxglove_public: bool = False
    """Let ``foxglove`` bind an address other hosts reach (``--foxglove-public``): the live view
    has no authentication, and anyone who connects sees the hand's position and force."""
    max_velocity_m_per_s: float = 2.0
    """A measured device's velocity limit: teleoperator commands are clipped to it, a faster
    measured hand faults."""
    accept_resent: bool = False
    """Let ``hapnet replay --send`` open a session (``--accept-resent``): it replaces the live one,
    and the device plays the logged motion. Refused by name otherwise."""
    exit_on_dead_link_s: float | None = None
    """Exit 1 once the link has been down or one-way this long (``--exit-on-dead-link``), so a
    supervisor (``Restart=on-failure``) restarts the daemon; None: never."""

    def __post_init__(self) -> None:
        parse_address("listen", self.listen)
        if self.peer is not None:
            parse_address("peer", self.peer)
        if self.env not in ENVIRONMENTS:
            raise ConfigError("env", self.env, "one of " + ", ".join(ENVIRONMENTS))
        if self.scenario not in SCENARIOS:
            raise ConfigError("scenario", self.scenario, "one of " + ", ".join(SCENARIOS))
        if self.seconds is not None and not 0 < self.seconds <= 86_400 * 365:
            raise ConfigError("seconds", self.seconds, "more than 0 s (omit to run until stopped)")
        if self.exit_on_dead_link_s is not None and not 0 < self.exit_on_dead_link_s <= 86_400:
            raise ConfigError("exit_on_dead_link_s", self.exit_on_dead_link_s, "0 to 86400 s")
        if self.realtime not in MODES:
            raise ConfigError("realtime", self.realtime, "one of " + ", ".join(MODES))
        if not 1 <= self.rt_priority <= 99:
            raise ConfigError("rt_priority", self.rt_priority, "1 to 99")
        cpus = os.cpu_count() or 1
        if self.cpu is not None and not 0 <= self.cpu < cpus:
            raise ConfigError("cpu", self.cpu, f"0 to {cpus - 1} (this machine's CPUs)")
        spin_max_us = int(SPIN_MAX_FRACTION * 1e6 / self.fs_hz) if self.fs_hz > 0 else 0
        if not 0 <= self.spin_us <= spin_max_us:
            raise ConfigError(
                "spin_us",
                self.spin_us,
                f"0 to {spin_max_us} µs (60 % of the period: a SCHED_FIFO thread busy for more "
                "than 95 % of a second is throttled by the kernel for the rest of it)",
            )
        if self.foxglove is not None:
            host, _ = parse_address("foxglove", self.foxglove)
            if not (self.foxglove_public or is_loopback_host(host)):
                raise ConfigError(
                    "foxglove",
                    self.foxglove,
                    "a loopback address (127.0.0.1:PORT, [::1]:PORT, localhost:PORT); to serve "
                    "other hosts add --foxglove-public (foxglove_public = true): the live view "
                    "has no authentication, and anyone who connects sees the hand's position "
                    "and force",
                )
        if not self.device.strip():
            raise ConfigError("device", self.device, "sim, sim-measured, a name or MODULE:FACTORY")
        self.port_limits()
        self.endpoint()

    def port_limits(self) -> PortLimits:
        """What the adapter of a measured device enforces."""
        return PortLimits(
            max_force_n=self.max_force_n, max_velocity_m_per_s=self.max_velocity_m_per_s
        )

    def log_values(self, log: str | Path) -> dict[str, Any]:
        """The configuration as the log's ``/hapnet/config`` holds it (no nulls: the log's
        schemas have none; ``-1`` for "none")."""
        values = dataclasses.asdict(self)
        values["seconds"] = -1.0 if self.seconds is None else float(self.seconds)
        values["log"] = str(log)
        values["cpu"] = -1 if self.cpu is None else self.cpu
        values["foxglove"] = self.foxglove or ""
        values["exit_on_dead_link_s"] = (
            -1.0 if self.exit_on_dead_link_s is None else float(self.exit_on_dead_link_s)
        )
        return values

    def realtime_request(self) -> RealtimeRequest:
        """What the tick thread asks of the scheduler."""
        return RealtimeRequest(self.realtime, self.rt_priority, self.cpu)

    def endpoint(self) -> EndpointConfig:
        """The pure endpoint's configuration (validates codec, k, dof, b, fs, margins)."""
        return EndpointConfig(
            role=self.role,
            codec=self.codec,
            k=self.k,
            dof=self.dof,
            b_n_s_per_m=self.b,
            fs_hz=self.fs_hz,
            margin_ms=self.margin_ms,
            watchdog_ms=self.watchdog_ms,
            wave_filter_hz=self.wave_filter_hz,
            accept_resent=self.accept_resent,
        )


_TYPES: dict[str, tuple[type, ...]] = {
    f.name: (
        (int, float)
        if f.type in ("float", "float | None")
        else (int,)
        if f.type in ("int", "int | None")
        else (bool,)
        if f.type == "bool"
        else (str,)
    )
    for f in dataclasses.fields(DaemonConfig)
}
_KINDS = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def _of_type(value: object, types: tuple[type, ...]) -> bool:
    """TOML's ``true`` is no number, and a number is no ``true``."""
    if types == (bool,):
        return type(value) is bool
    return type(value) is not bool and isinstance(value, types)


RENAMED = {"delay_ms": "margin_ms"}
"""Keys that were renamed: a file with the old one is refused with the new name, not read as an
unknown key or, worse, taken for the network's delay."""


CONFIG_MAX_BYTES = 1 << 20
"""A config file is a few hundred bytes; anything over 1 MiB is a mistake (a log, a device
file), refused before it is read."""


def _read_config(path: Path) -> str:
    """The file's text, at most :data:`CONFIG_MAX_BYTES` (OSError, UnicodeDecodeError, or
    ConfigFileError for a larger one)."""
    with path.open("rb") as file:
        data = file.read(CONFIG_MAX_BYTES + 1)
    if len(data) > CONFIG_MAX_BYTES:
        raise ConfigFileError(str(path), f"larger than {CONFIG_MAX_BYTES >> 20} MiB: not a config")
    return data.decode("utf-8")


def load_config(path: str | Path | None, role: str, overrides: dict[str, Any]) -> DaemonConfig:
    """Defaults ← the TOML file ← the command line (``None`` overrides are ignored)."""
    values: dict[str, Any] = {"role": role}
    if path is not None:
        try:
            table = tomllib.loads(_read_config(Path(path)))
        except OSError as exc:
            raise ConfigFileError(str(path), f"cannot read it ({exc.strerror or exc})") from exc
        except UnicodeDecodeError as exc:
            raise ConfigFileError(str(path), f"not UTF-8 text ({exc.reason})") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigFileError(str(path), f"not valid TOML ({exc})") from exc
        for name, value in table.items():
            if name in RENAMED:
                raise ConfigError(name, value, RENAMED[name], "is a renamed key")
            if name not in _TYPES or name == "role":
                known = ", ".join(n for n in _TYPES if n != "role")
                raise ConfigError(name, value, known, "is not a known key")
            if not _of_type(value, _TYPES[name]):
                kind = _KINDS[_TYPES[name][-1]]
                raise ConfigError(name, value, kind, f"is not {kind}")
            values[name] = value
    values.update({k: v for k, v in overrides.items() if v is not None})
    if "k" not in values and isinstance(values.get("codec"), str):
        # The codec's own default (raw takes only k = 1); an unknown codec is refused below.
        with contextlib.suppress(ConfigError):
            values["k"] = get_codec(values["codec"]).default_k
    return DaemonConfig(**values)
