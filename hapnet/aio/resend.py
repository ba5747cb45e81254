"""``hapnet replay --send``: send a log's frames again, in a session of their own.

Old bytes cannot be sent again: every DATA datagram is sealed under the keys of the session it
was sent in, which a fresh peer never has (and must refuse, or a replay attack would work). So the
resender runs the handshake as the logged role (:class:`~hapnet.session.Session`, the daemons'
own session layer), then re-seals each logged frame (first sample, values, ``E_in`` and modes,
exactly as logged) under the new session with its original spacing. An operator's log starts the
handshake to the target; a teleoperator's log waits on ``listen`` for a HELLO from the target (the
operator's address, as a teleoperator's ``--peer``).

Its handshakes say they re-send a log (the role ``operator (a re-sent log)``): a daemon refuses
that by name unless started with ``--accept-resent``, since the new session would replace its live
one and its device would play the logged motion. The resender fails (:class:`ResendError`, exit 1)
when no session forms, and when the target stopped acknowledging its frames (every DATA carries
the newest sequence number its sender received): a session replaced by the real peer's new
handshake, or frames lost.
"""

from __future__ import annotations

import os
import select
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hapnet.core.codecs import Frame, get_codec
from hapnet.errors import HapnetError
from hapnet.record.reader import LogData
from hapnet.session import Session
from hapnet.wire import VERSION, LinkParams

Address = tuple[str, int]
_POLL_S = 0.01
ACK_WAIT_S = 0.5
"""After the last frame, how long the resender waits for the target to acknowledge it (the
target acknowledges in its own DATA, one per ``k`` ticks)."""


class ResendError(HapnetError):
    """The resender could not establish a session with the target in time."""


@dataclass(frozen=True, slots=True)
class LoggedFrame:
    """One frame as ``/hapnet/tx`` logged it, and when it was sent (ns on the log's clock)."""

    time_ns: int
    frame: Frame


def logged_frames(log: LogData) -> list[LoggedFrame]:
    """The frames of ``/hapnet/tx`` as they were sent (ResendError for a log before wire v2)."""
    dof = int(log.config["dof"])
    tx = log.tx.values
    if any(m is None for m in tx.get("modes", [])):
        raise ResendError(f"{log.path} predates wire v2 (its frames have no modes): not resendable")
    frames = []
    closing = tx.get("closing", [False] * len(log.tx.time_ns))
    for time_ns, first, values, energy, modes, bye in zip(
        log.tx.time_ns,
        tx.get("first_sample", []),
        tx.get("values", []),
        tx.get("energy_in_j", []),
        tx.get("modes", []),
        closing,
        strict=True,
    ):
        if bye:  # the sender's goodbye: the resender says its own
            continue
        frame = Frame(
            int(first),
            np.asarray(values, dtype=np.float64).reshape(-1, dof),
            np.asarray(energy, dtype=np.float64),
            np.asarray(modes, dtype=np.uint8),
        )
        frames.append(LoggedFrame(int(time_ns), frame))
    return frames


def log_link_params(log: LogData) -> LinkParams:
    """The link parameters the logged side ran with (what the target must agree to)."""
    c = log.config
    spec = get_codec(str(c["codec"]))
    b = float(c.get("b", 40.0))
    return LinkParams(VERSION, spec.wire_id, int(c["k"]), int(c["dof"]), b, float(c["fs_hz"]))


def resend(
    frames: Sequence[LoggedFrame],
    role: str,
    params: LinkParams,
    key: bytes,
    target: Address,
    listen: Address = ("0.0.0.0", 0),
    speed: float = 1.0,
    handshake_timeout_s: float = 5.0,
) -> dict[str, float | int]:
    """Handshake with ``target`` as ``role``, then send every frame at its logged time relative
    to the first (divided by ``speed``); returns counts and send lateness (µs)."""
    family = socket.getaddrinfo(target[0], target[1], type=socket.SOCK_DGRAM)[0][0]
    if family == socket.AF_INET6 and listen == ("0.0.0.0", 0):
        listen = ("::", 0)
    with socket.socket(family, socket.SOCK_DGRAM) as sock:
        sock.bind(listen)
        sock.setblocking(False)
        peer = target  # the initiator's destination; the responder's only accepted source
        wall_offset_ns = time.time_ns() - time.monotonic_ns()
        session = Session(
            role, params, key, os.urandom, peer=peer, wall_offset_ns=wall_offset_ns, resent=True
        )
        resender = _Resender(sock, session)
        handshake_ms = resender.establish(handshake_timeout_s)
        lateness_us = resender.send_frames(frames, speed)
        acked = resender.await_acks(len(lateness_us), ACK_WAIT_S)
    if acked < len(lateness_us):
        raise ResendError(
            f"the target acknowledged {acked} of the {len(lateness_us)} frames sent: its session "
            "was replaced (the real peer's new handshake) or frames were lost"
        )
    lateness_us.sort()
    return {
        "sent": len(lateness_us),
        "acknowledged": acked,
        "session_id": session.session_id or 0,
        "send_errors": resender.send_errors,
        "handshake_ms": handshake_ms,
        "lateness_us_p50": lateness_us[len(lateness_us) // 2] if lateness_us else 0.0,
        "lateness_us_max": lateness_us[-1] if lateness_us else 0.0,
    }


@dataclass
class _Resender:
    """One socket and the session layer on it."""

    sock: socket.socket
    session: Session
    send_errors: int = 0
    acked: int = 0
    """How many of this session's frames the target said it received (its newest ``ack_seq``)."""

    def _sendto(self, data: bytes, addr: Address) -> None:
        try:
            self.sock.sendto(data, addr)
        except OSError:  # counted; a refused HELLO (target not up yet) is retried by its timer
            self.send_errors += 1

    def flush(self) -> None:
        """Send what the session layer produced (handshake messages)."""
        for data, addr in self.session.outbox:
            self._sendto(data, addr)
        self.session.outbox.clear()

    def drain(self) -> None:
        """Hand every datagram waiting on the socket to the session layer."""
        while True:
            try:
                data, addr = self.sock.recvfrom(65_535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable surfacing on the socket
                continue
            got = self.session.receive(data, (str(addr[0]), int(addr[1])), time.monotonic_ns())
            if got.datagram is not None:
                self.acked = max(self.acked, got.datagram.ack_seq)
            self.flush()

    def establish(self, timeout_s: float) -> float:
        """Run the handshake until this side can send; returns how long it took (ms)."""
        session = self.session
        start = time.monotonic_ns()
        deadline = start + round(timeout_s * 1e9)
        while session.current is None or session.current.peer is None:
            now = time.monotonic_ns()
            if session.refusal is not None:
                raise ResendError(f"the target refused the handshake: {session.refusal}")
            if now > deadline:
                what = "answer" if session.role_name == "operator" else "HELLO"
                raise ResendError(
                    f"no handshake {what} from the target within {timeout_s:g} s (a daemon "
                    "takes a re-sent log only if started with --accept-resent)"
                )
            session.poll(now)
            self.flush()
            select.select([self.sock], [], [], _POLL_S)
            self.drain()
        return (time.monotonic_ns() - start) / 1e6

    def await_acks(self, sent: int, timeout_s: float) -> int:
        """Drain until the target has acknowledged ``sent`` frames or ``timeout_s`` passed;
        returns how many it acknowledged."""
        deadline = time.monotonic_ns() + round(timeout_s * 1e9)
        while self.acked < sent and (wait := deadline - time.monotonic_ns()) > 0:
            select.select([self.sock], [], [], min(wait / 1e9, _POLL_S))
            self.drain()
        return self.acked

    def send_frames(self, frames: Sequence[LoggedFrame], speed: float) -> list[float]:
        """Seal and send each frame at its logged spacing; returns each send's lateness (µs)."""
        lateness_us: list[float] = []
        start = time.monotonic_ns()
        base = frames[0].time_ns if frames else 0
        codec, k = self.session.params.codec, self.session.params.k
        for logged in frames:
            deadline = start + round((logged.time_ns - base) / speed)
            while (wait := deadline - time.monotonic_ns()) > 0:
                select.select([self.sock], [], [], wait / 1e9)
                self.drain()
            now = time.monotonic_ns()
            lateness_us.append((now - deadline) / 1e3)
            sealed = self.session.seal(codec, k, logged.frame, now, 0, 0)
            if sealed is None:  # the session went away (cannot happen without a new handshake)
                raise ResendError("the session ended while sending")
            _, data, addr = sealed
            self._sendto(data, addr)
        return lateness_us
