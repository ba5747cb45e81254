"""The record type every part of logging passes around (pure: no I/O, no imports of its own)."""

from __future__ import annotations

from typing import Any

Record = tuple[str, int, dict[str, Any]]
"""``(topic, log_time_ns, message)``: one MCAP message before encoding."""
