"""Pre-shared keys: generate, load (refusing files others can read), and the loopback demo key."""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from hapnet.errors import ConfigError
from hapnet.wire import KEY_BYTES, parse_key

LOOPBACK_KEY = b"hapnet loopback demo key, public"
"""The key `hapnet loopback` embeds. It is public: use it only on 127.0.0.1."""


def generate_key_file(path: str | Path) -> None:
    """Write a new random key as 64 hex digits, readable by its owner only (mode 0600)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as handle:
        handle.write(secrets.token_bytes(KEY_BYTES).hex() + "\n")


def load_key_file(path: str | Path) -> bytes:
    """Read a key; refuse one that group or others can read or write."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError("key_file", str(p), f"a readable key file ({exc.strerror})") from exc
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(
            "key_file",
            str(p),
            f"a file only its owner can access (mode is {stat.S_IMODE(mode):o}; run chmod 600)",
        )
    try:
        return parse_key(data)
    except ValueError as exc:
        raise ConfigError("key_file", str(p), str(exc)) from exc
