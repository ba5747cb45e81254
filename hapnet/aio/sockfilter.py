"""A kernel-side block list for a UDP socket: a classic BPF socket filter (``SO_ATTACH_FILTER``)
that drops datagrams from a few source addresses before they queue.

The kernel runs the filter on each datagram with its UDP header at offset 0 and the IP header
reachable at ``SKF_NET_OFF``; a dropped datagram counts in the socket's ``SO_RXQ_OVFL`` drops, so
nothing is dropped uncounted. IPv4 only: an IPv6 socket keeps no block list (its flood is handled
by the session's budgets alone).
"""

from __future__ import annotations

import contextlib
import ctypes
import socket
import struct
from collections.abc import Sequence

Address = tuple[str, int]
_SO_ATTACH_FILTER = getattr(socket, "SO_ATTACH_FILTER", 26)
_SO_DETACH_FILTER = getattr(socket, "SO_DETACH_FILTER", 27)
_SKF_NET_OFF = -0x100000
_LDH_ABS, _LD_ABS, _JEQ_K, _RET_K, _TAX, _TXA = 0x28, 0x20, 0x15, 0x06, 0x07, 0x87
_ACCEPT = 0xFFFFFFFF


def _instruction(code: int, jt: int, jf: int, k: int) -> bytes:
    return struct.pack("HBBI", code, jt, jf, k & 0xFFFFFFFF)


def program(sources: Sequence[Address]) -> bytes:
    """The filter: drop a datagram whose source IPv4 address and port are one of ``sources``,
    accept every other one. Per source 4 instructions: load the source address, compare, load
    the port (kept in X), compare."""
    n = len(sources)
    code = [_instruction(_LDH_ABS, 0, 0, 0), _instruction(_TAX, 0, 0, 0)]  # X = source port
    for i, (host, port) in enumerate(sources):
        ip = struct.unpack(">I", socket.inet_aton(host))[0]
        code += [
            _instruction(_LD_ABS, 0, 0, _SKF_NET_OFF + 12),  # A = source address
            _instruction(_JEQ_K, 0, 2, ip),
            _instruction(_TXA, 0, 0, 0),
            _instruction(_JEQ_K, 4 * (n - i) - 3, 0, port),  # to the drop at the end
        ]
    code += [_instruction(_RET_K, 0, 0, _ACCEPT), _instruction(_RET_K, 0, 0, 0)]
    return b"".join(code)


def block(sock: socket.socket, sources: Sequence[Address]) -> bool:
    """Drop ``sources``' datagrams on ``sock`` in the kernel from now on (none: remove the
    filter); False where this socket cannot have one (IPv6, or a host name among them)."""
    if sock.family != socket.AF_INET:
        return False
    if not sources:
        with contextlib.suppress(OSError):  # ENOENT: none was attached
            sock.setsockopt(socket.SOL_SOCKET, _SO_DETACH_FILTER, 0)
        return True
    try:
        code = program(sources)
    except OSError:  # inet_aton: not an IPv4 literal
        return False
    buffer = ctypes.create_string_buffer(code, len(code))
    fprog = _SockFprog(len(code) // 8, ctypes.addressof(buffer))
    sock.setsockopt(socket.SOL_SOCKET, _SO_ATTACH_FILTER, bytes(fprog))  # the kernel copies it
    return True


class _SockFprog(ctypes.Structure):
    """``struct sock_fprog``: the filter's length in instructions and where it is."""

    _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_void_p)]
