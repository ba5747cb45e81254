"""One error tree for hapnet (DESIGN.md §9 rule 7).

Who is at fault decides the class:

* :class:`ConfigError` - a bad configuration value or parameter (``k < 1``, ``b <= 0``). The
  message names the field, the value given and the allowed range.
* :class:`InputError` - the local caller handed the core bad data (non-finite samples, the wrong
  number of degrees of freedom). Our misuse, not the peer's.
* :class:`SignalFileError` - a recorded-signal file (CSV or ``.npy``) that cannot be read; carries
  the line number where there is one.
* :class:`WireError` - bytes from the network that do not decode. The only exception the wire
  decoder ever raises; the shell drops, counts and logs it, never raises it into the control loop.

Every class also subclasses the matching builtin (``ValueError``) so generic handlers still work.
"""

from __future__ import annotations


class HapnetError(Exception):
    """Base of every error hapnet raises on purpose."""


class ConfigError(HapnetError, ValueError):
    """A configuration value or parameter is out of its allowed range (or, as ``problem`` says,
    of the wrong type, or a key that does not exist)."""

    def __init__(self, field: str, value: object, allowed: str, problem: str | None = None) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        if problem is None:  # a name from a list is unknown, not out of a range
            problem = "is not known" if allowed.startswith("one of ") else "is out of range"
        self.problem = problem
        super().__init__(f"{field} = {shown(value)} {problem}; allowed: {allowed}")


ECHO_CHARS = 80
"""The most of a bad value an error message repeats: a value pasted by mistake (a key, a
megabyte of something) is named, not echoed."""


def shown(value: object) -> str:
    """``repr(value)``, cut to :data:`ECHO_CHARS` characters (with ``…`` and the full length)."""
    text = repr(value)
    if len(text) <= ECHO_CHARS:
        return text
    return f"{text[: ECHO_CHARS - 1]}… ({len(text)} characters)"


class ConfigFileError(HapnetError, ValueError):
    """A configuration file that cannot be read or is not valid TOML (not a value's fault)."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(f"{path}: {message}")


class InputError(HapnetError, ValueError):
    """The local caller passed data the core cannot accept (our misuse)."""


class SignalFileError(HapnetError, ValueError):
    """A signal file is malformed; ``line`` is 1-based where the format has lines."""

    def __init__(self, path: str, message: str, line: int | None = None) -> None:
        self.path = path
        self.line = line
        where = f"{path}:{line}" if line is not None else path
        super().__init__(f"{where}: {message}")


class WireError(HapnetError, ValueError):
    """A datagram from the peer does not decode (bad peer data).

    ``reason`` is the receive status the shell logs: ``malformed`` or ``bad_auth``.
    """

    def __init__(self, message: str, reason: str = "malformed") -> None:
        self.reason = reason
        super().__init__(message)
