"""Pre-shared keys: generate, load (refusing files others can read), and the loopback demo key."""

from __future__ import annotations

import errno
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


REFUSED = "is refused"
KEY_FILE_MAX_BYTES = 4096
"""A key file is 65 bytes; anything larger is not one (read no further than this)."""


def load_key_file(path: str | Path) -> bytes:
    """Read a key; refuse one that group or others can read or write, a symlink, and anything
    that is not a small regular file (``/dev/zero``, a FIFO), before reading a byte of it.

    Opened with ``O_NOFOLLOW | O_NONBLOCK`` (a FIFO opens without waiting for a writer) and
    checked with ``fstat`` on that descriptor, so what is checked is what is read. No message
    ever repeats the file's bytes.
    """
    p = Path(path)
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(p, flags | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ConfigError(
                "key_file", str(p), "a regular file, not a symbolic link", REFUSED
            ) from exc
        raise ConfigError("key_file", str(p), f"a readable key file ({exc.strerror})") from exc
    with os.fdopen(fd, "rb") as handle:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(
                "key_file", str(p), "a regular file (this is a device, FIFO or directory)", REFUSED
            )
        mode = info.st_mode
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise ConfigError(
                "key_file",
                str(p),
                f"a file only its owner can access (mode is {stat.S_IMODE(mode):o}; run chmod 600)",
                REFUSED,
            )
        if info.st_size > KEY_FILE_MAX_BYTES:
            raise ConfigError(
                "key_file", str(p), f"a key file of 65 bytes ({info.st_size} is no key)", REFUSED
            )
        data = handle.read(KEY_FILE_MAX_BYTES + 1)
    try:
        return parse_key(data)
    except ValueError as exc:
        raise ConfigError("key_file", str(p), str(exc)) from exc
