"""Reading a hapnet MCAP log back into columns, as far as it goes.

The file is read as a stream (``mcap``'s :class:`~mcap.stream_reader.StreamReader`, with CRCs
checked), so a file a SIGKILL left without its summary is read up to its last complete chunk; the
result then says ``complete = False`` and why it stopped. Datagram bytes are not kept: they are
most of a log's size, and sealed under session keys no later session has (``hapnet replay --send``
re-seals the logged frames instead).
"""

from __future__ import annotations

import json
import struct
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message
from mcap.stream_reader import StreamReader

from hapnet.errors import HapnetError

Progress = Callable[[int], None]
"""Called with the number of bytes read since the last call."""

CONFIG_KEYS = ("role", "codec", "k", "dof", "fs_hz")
"""What replay needs from ``/hapnet/config`` (every daemon logs them)."""
_TX_FIELDS = ("session", "seq", "first_sample", "size_bytes", "wire_bytes")
_RX_FIELDS = ("session", "seq", "first_sample", "size_bytes", "playout_tick", "rtt_ns")
_ENERGY_ARRAYS = ("enc_in_j", "enc_out_j", "dec_out_j", "dec_credit_j")
_SIGNAL_ARRAYS = ("position_m", "velocity_m_per_s", "force_n", "wave_out", "wave_in")


class LogError(HapnetError):
    """A file that is not a hapnet MCAP log at all (a damaged tail is only a warning)."""


@dataclass
class Columns:
    """One topic's messages as parallel lists, turned into arrays by :meth:`array`."""

    time_ns: list[int] = field(default_factory=list)
    values: dict[str, list[Any]] = field(default_factory=dict)

    def add(self, time_ns: int, message: dict[str, Any], names: tuple[str, ...]) -> None:
        """Append one message's fields ``names``."""
        self.time_ns.append(time_ns)
        for name in names:
            self.values.setdefault(name, []).append(message[name])

    def __len__(self) -> int:
        return len(self.time_ns)

    def array(self, name: str, dtype: npt.DTypeLike = np.float64) -> npt.NDArray[Any]:
        """A field as an array (2-D for per-DoF fields)."""
        return np.asarray(self.values.get(name, []), dtype=dtype)

    def times(self) -> npt.NDArray[np.int64]:
        """Log times, ns since the epoch."""
        return np.asarray(self.time_ns, dtype=np.int64)


@dataclass
class LogData:
    """Everything one log holds, by topic."""

    path: str
    size_bytes: int
    config: dict[str, Any] = field(default_factory=dict)
    tx: Columns = field(default_factory=Columns)
    rx: Columns = field(default_factory=Columns)
    energy: Columns = field(default_factory=Columns)
    signals: Columns = field(default_factory=Columns)
    stats: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    rx_counted: Counter[str] = field(default_factory=Counter)
    """Rejected datagrams counted, not copied, by status (``/hapnet/rx_counted``, summed)."""
    writer: list[dict[str, Any]] = field(default_factory=list)
    messages: int = 0
    complete: bool = False
    warning: str = ""

    @property
    def role(self) -> str:
        """``operator`` or ``teleoperator`` (from ``/hapnet/config``)."""
        return str(self.config.get("role", "?"))

    def ticks_run(self, *ticked: Columns) -> int:
        """The run's tick count: one past the last tick any of ``ticked`` logged, or the events'
        ``ticks_run`` where larger. Ticks the overload policy skipped log no per-tick message but
        count, as they do live; a skip at the very end shows only in the events (logs before
        that field: the per-tick messages alone)."""
        last = [int(c.array("tick", np.int64)[-1]) + 1 for c in ticked if len(c)]
        return max([0, *last, *(int(e.get("ticks_run", 0)) for e in self.events)])


class _Counting:
    """A read-only stream wrapper that reports progress in bytes."""

    def __init__(self, stream: IO[bytes], progress: Progress | None) -> None:
        self._stream = stream
        self._progress = progress

    def read(self, size: int = -1) -> bytes:
        data = self._stream.read(size)
        if self._progress is not None and data:
            self._progress(len(data))
        return data


def _dispatch(log: LogData, topic: str, time_ns: int, message: dict[str, Any]) -> None:
    if topic == "/hapnet/energy":
        log.energy.add(
            time_ns,
            message,
            ("tick", *_ENERGY_ARRAYS, "playing", "playout_started", "playout_offset_ticks"),
        )
    elif topic == "/hapnet/signals":
        log.signals.add(time_ns, message, ("tick", *_SIGNAL_ARRAYS, "safe", "tick_lateness_ns"))
    elif topic == "/hapnet/tx":
        log.tx.add(time_ns, message, (*_TX_FIELDS, "values", "energy_in_j"))
        # Logs before wire v2 have no modes; replay --send needs them and says so.
        log.tx.values.setdefault("modes", []).append(message.get("modes"))
        # Logs before wire v3 have no goodbye (no "closing").
        log.tx.values.setdefault("closing", []).append(bool(message.get("closing", False)))
    elif topic == "/hapnet/rx":
        log.rx.add(time_ns, message, (*_RX_FIELDS, "status", "energy_in_j"))
    elif topic == "/hapnet/rx_counted":
        log.rx_counted.update({str(k): int(v) for k, v in message.get("statuses", {}).items()})
    elif topic == "/hapnet/stats":
        log.stats.append({"time_ns": time_ns, **message})
    elif topic == "/hapnet/events":
        log.events.append({"time_ns": time_ns, **message})
    elif topic == "/hapnet/log":
        log.writer.append({"time_ns": time_ns, **message})
    elif topic == "/hapnet/config":
        log.config = message


def read_log(path: str | Path, progress: Progress | None = None) -> LogData:
    """Read a log; a damaged or truncated tail ends the read with ``log.warning`` set."""
    path = Path(path)
    try:
        stream = path.open("rb")
    except OSError as exc:
        raise LogError(f"cannot open {path}: {exc.strerror}") from exc
    log = LogData(str(path), path.stat().st_size)
    channels: dict[int, str] = {}
    with stream:
        reader = StreamReader(_Counting(stream, progress), validate_crcs=True)  # type: ignore[arg-type]
        try:
            for record in reader.records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels.get(record.channel_id, "")
                    _dispatch(log, topic, record.log_time, json.loads(record.data))
                    log.messages += 1
                elif isinstance(record, Footer):
                    log.complete = True
        except (McapError, ValueError, KeyError, struct.error, EOFError) as exc:
            if log.messages == 0 and not channels:
                # The exception's type only: its text may quote the file's first bytes (of a
                # key file passed by mistake, say), and no message repeats a file's bytes.
                raise LogError(f"{path} is not a readable MCAP log ({type(exc).__name__})") from exc
            log.warning = (
                f"{path}: the file ends early (truncated, e.g. by SIGKILL): read {log.messages} "
                f"messages up to its last complete chunk ({type(exc).__name__})"
            )
    if not log.config:
        raise LogError(f"{path} has no /hapnet/config message: not a hapnet log")
    missing = [key for key in CONFIG_KEYS if key not in log.config]
    if missing:
        raise LogError(f"{path}: /hapnet/config lacks {', '.join(missing)}")
    return log
