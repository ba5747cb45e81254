"""Every status a received datagram can get (PROTOCOL.md §Receive statuses), as one enum.

The session layer gives a datagram its status (or hands it on as DATA), the endpoint adds the
jitter buffer's verdict (``ok``, ``late``, ``duplicate``, ``too_early``), and the shell, the
summaries, ``/hapnet/rx`` and ``hapnet replay`` all use these same values: a ``StrEnum``, so it is
its own name on the wire, in JSON and in the log.
"""

from __future__ import annotations

from enum import StrEnum


class ReceiveStatus(StrEnum):
    """What one received datagram did."""

    OK = "ok"
    """DATA stored for playout."""
    LATE = "late"
    """DATA whose first sample's tick has passed (the samples still ahead play)."""
    DUPLICATE = "duplicate"
    """DATA the jitter buffer already holds."""
    TOO_EARLY = "too_early"
    """DATA too far ahead of playout for the buffer."""
    HANDSHAKE = "handshake"
    """A handshake message that did its job."""
    MISMATCH = "mismatch"
    """Authenticated, but the peer's link parameters differ (named in the event)."""
    WRONG_ROLE = "wrong_role"
    """Authenticated, but from a peer of the same role."""
    REFLECTED = "reflected"
    """Our own HELLO or DATA came back."""
    STALE_HELLO = "stale_hello"
    """A HELLO not newer than the newest answered, while the session is alive."""
    RATE_LIMITED = "rate_limited"
    """A HELLO refused before any Noise work: its source's bucket, the tick's handshake budget or
    the pending table had no room (PROTOCOL.md §Responding to HELLOs)."""
    COOKIE = "cookie"
    """Responder: a HELLO answered with a cookie instead of Noise work (under load, or its
    source's bucket spent). Initiator: a cookie reply (its HELLOs now carry mac2)."""
    UNEXPECTED_HANDSHAKE = "unexpected_handshake"
    """A message type this role never receives, or an unknown hello id."""
    SUPERSEDED = "superseded"
    """An authentic answer no longer needed (another completed, or the session lives)."""
    UNKNOWN_SESSION = "unknown_session"
    """DATA of no session this side has (a peer that restarted us, or garbage)."""
    WRONG_SESSION = "wrong_session"
    """DATA of a session this side retired."""
    REPLAYED = "replayed"
    """A sequence number (or HELLO) already accepted."""
    STALE = "stale"
    """A sequence number older than the replay window."""
    SEQ_JUMP = "seq_jump"
    """A sequence number implausibly far ahead."""
    BAD_AUTH = "bad_auth"
    """The AEAD tag (or a HELLO's MAC) does not verify."""
    BAD_VERSION = "bad_version"
    """A wire version this build does not speak."""
    MALFORMED = "malformed"
    """Not a hapnet datagram, or one whose fields are out of range."""

    @property
    def accepted(self) -> bool:
        """Authentic, of the session, and did its job or was simply no longer needed: not a
        rejection (the rest are dropped before the jitter buffer, counted and logged)."""
        return self in _ACCEPTED


_ACCEPTED = frozenset(
    {
        ReceiveStatus.OK,
        ReceiveStatus.LATE,
        ReceiveStatus.DUPLICATE,
        ReceiveStatus.TOO_EARLY,
        ReceiveStatus.HANDSHAKE,
        ReceiveStatus.SUPERSEDED,
    }
)
PEER_DATA_STATUSES = frozenset(
    {ReceiveStatus.OK, ReceiveStatus.LATE, ReceiveStatus.DUPLICATE, ReceiveStatus.TOO_EARLY}
)
"""The peer's authentic DATA: bounded by the protocol (one per ``k`` ticks), so never counted
against a receive budget. Everything else is, handshakes answered included (each may cost a DH)."""
FLOOD_STATUSES = frozenset(
    {
        ReceiveStatus.MALFORMED,
        ReceiveStatus.BAD_VERSION,
        ReceiveStatus.BAD_AUTH,
        ReceiveStatus.REPLAYED,
        ReceiveStatus.RATE_LIMITED,
        ReceiveStatus.COOKIE,
        ReceiveStatus.STALE_HELLO,
    }
)
"""Rejections no honest peer causes hundreds of times a second from one address: what counts
towards dropping that address in the kernel (``hapnet.admission.FloodWatch``). Not the DATA of a
session this side no longer has (``unknown_session``: an operator whose teleoperator restarted
sends 1,000 a second at k = 1, and its HELLOs come from the same address)."""
RECEIVE_STATUSES: tuple[ReceiveStatus, ...] = tuple(ReceiveStatus)
ACCEPTED_STATUSES: tuple[ReceiveStatus, ...] = tuple(s for s in ReceiveStatus if s.accepted)
_S = ReceiveStatus
HANDSHAKE_STATUSES: tuple[ReceiveStatus, ...] = (
    _S.HANDSHAKE, _S.MISMATCH, _S.WRONG_ROLE, _S.REFLECTED, _S.STALE_HELLO, _S.RATE_LIMITED,
    _S.COOKIE, _S.UNEXPECTED_HANDSHAKE, _S.SUPERSEDED,
)  # fmt: skip
"""The statuses the session layer gives handshake messages."""
SESSION_STATUSES: tuple[ReceiveStatus, ...] = (
    _S.UNKNOWN_SESSION, _S.WRONG_SESSION, _S.REPLAYED, _S.STALE, _S.SEQ_JUMP, _S.BAD_AUTH,
    _S.BAD_VERSION, _S.MALFORMED,
)  # fmt: skip
"""The statuses the session layer gives DATA it refuses (and any datagram the wire refuses)."""
