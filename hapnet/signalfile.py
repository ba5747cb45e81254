"""Read and write recorded signals: CSV (one column per DoF, optional header) or ``.npy``.

This is shell-side code (it touches files); the parsing itself is a pure function of the text so
that errors carry the exact line number. Writes are atomic: the data goes to a temporary file in
the target directory, which replaces the target only once it is complete, so a failed run never
leaves a partial OUT file behind.
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hapnet.core.energy import FloatArray
from hapnet.errors import SignalFileError

FORMATS = (".csv", ".npy")


@dataclass(frozen=True, slots=True)
class Signal:
    """Samples ``(n, dof)`` and the CSV header row, if the file had one."""

    samples: FloatArray
    header: list[str] | None = None


def _format_of(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise SignalFileError(str(path), f"unknown format {suffix!r}; use .csv or .npy")
    return suffix


def parse_csv(text: str, name: str = "<csv>") -> Signal:
    """Parse CSV text; the first row is a header if any of its cells is not a number."""
    rows: list[list[float]] = []
    header: list[str] | None = None
    width: int | None = None
    for line_number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        cells = [cell.strip() for cell in line.split(",")]
        values = _numbers(cells)
        if values is None:
            if width is None and header is None:
                header = cells
                width = len(cells)
                continue
            bad = next(c for c in cells if _number(c) is None)
            raise SignalFileError(name, f"{bad!r} is not a number", line_number)
        if width is not None and len(values) != width:
            raise SignalFileError(
                name, f"{len(values)} columns where the file has {width}", line_number
            )
        width = len(values)
        for value in values:
            if not math.isfinite(value):
                raise SignalFileError(name, f"{value} is not finite", line_number)
        rows.append(values)
    if not rows:
        raise SignalFileError(name, "no samples")
    return Signal(np.array(rows, dtype=np.float64), header)


def _number(cell: str) -> float | None:
    try:
        return float(cell)
    except ValueError:
        return None


def _numbers(cells: list[str]) -> list[float] | None:
    values = [_number(c) for c in cells]
    if any(v is None for v in values):
        return None
    return [v for v in values if v is not None]


def read_signal(path: str | Path) -> Signal:
    """Read a signal file; raise :class:`SignalFileError` with the line number if malformed."""
    p = Path(path)
    kind = _format_of(p)
    try:
        if kind == ".csv":
            return parse_csv(p.read_text(encoding="utf-8"), str(p))
        array = np.load(p, allow_pickle=False)
    except SignalFileError:
        raise
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise SignalFileError(str(p), f"cannot read: {exc}") from exc
    if array.dtype.kind not in "fiu" or array.ndim not in (1, 2) or array.size == 0:
        raise SignalFileError(
            str(p),
            f"expected a non-empty numeric (samples × DoF) array, got {array.dtype}"
            f" with shape {array.shape}",
        )
    samples = array.astype(np.float64).reshape(array.shape[0], -1)
    if not np.all(np.isfinite(samples)):
        row = int(np.argwhere(~np.isfinite(samples))[0][0])
        raise SignalFileError(str(p), f"sample row {row} is not finite")
    return Signal(samples)


def write_signal(path: str | Path, signal: Signal) -> None:
    """Write a signal atomically in the format named by the suffix."""
    p = Path(path)
    kind = _format_of(p)
    buffer = io.BytesIO()
    if kind == ".csv":
        lines = [",".join(signal.header)] if signal.header else []
        lines += [",".join(repr(float(v)) for v in row) for row in signal.samples]
        buffer.write(("\n".join(lines) + "\n").encode("utf-8"))
    else:
        np.save(buffer, signal.samples, allow_pickle=False)
    directory = p.parent if str(p.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(buffer.getvalue())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
