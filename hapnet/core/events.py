"""Events the endpoint reports: frozen, slotted dataclasses named as past-tense facts."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Event:
    """Base of every event; ``tick`` is the local tick at which it happened."""

    tick: int


@dataclass(frozen=True, slots=True)
class DatagramRejected(Event):
    """A datagram was dropped. ``status`` is one of PROTOCOL.md's receive statuses."""

    status: str
    detail: str


@dataclass(frozen=True, slots=True)
class FrameLate(Event):
    """A frame arrived after its first sample's playout tick."""

    first_sample: int


@dataclass(frozen=True, slots=True)
class PlayoutStarted(Event):
    """The jitter buffer fixed its playout offset (sender sample + offset = local tick)."""

    offset_ticks: int


@dataclass(frozen=True, slots=True)
class ClockSlipped(Event):
    """Clock drift exceeded one sample: the offset moved by ``step`` (+1 repeat, −1 skip)."""

    step: int
    offset_ticks: int


@dataclass(frozen=True, slots=True)
class TickOverrun(Event):
    """The loop woke ``late_ns`` after a deadline with more than one tick due (overload policy,
    :mod:`hapnet.core.pacing`): ``caught_up`` ticks ran late back to back, ``skipped`` were
    skipped (their samples advanced without running the device)."""

    late_ns: int
    caught_up: int
    skipped: int


@dataclass(frozen=True, slots=True)
class WatchdogTripped(Event):
    """No valid datagram for the watchdog time: the device went to its safe state."""

    silent_ns: int


@dataclass(frozen=True, slots=True)
class WatchdogCleared(Event):
    """Valid datagrams are back: the device left its safe state."""


@dataclass(frozen=True, slots=True)
class PeerRestarted(Event):
    """A handshake replaced the session (a peer restarted, or the link came back after
    silence); receive state and encoder were reset."""

    old_session: int
    new_session: int


@dataclass(frozen=True, slots=True)
class PassivityEnforced(Event):
    """The ledger scaled output samples down this tick (loss, lateness or a hold)."""

    channels: int


@dataclass(frozen=True, slots=True)
class SessionEstablished(Event):
    """A handshake completed: DATA now goes under ``session_id``'s keys to ``peer`` (the encoder
    was reset for it)."""

    session_id: int
    peer: str
    """``HOST:PORT``; empty if not known yet."""


@dataclass(frozen=True, slots=True)
class SessionReceiving(Event):
    """The first DATA of session ``session_id`` arrived: the receive state was reset for it."""

    session_id: int


@dataclass(frozen=True, slots=True)
class HandshakeRefused(Event):
    """An authenticated peer's handshake was refused; ``reason`` names what differs."""

    reason: str


@dataclass(frozen=True, slots=True)
class DeviceFaulted(Event):
    """A measured device faulted (an exception, a value not finite or out of range, a late
    ``measure()``): its side is in the safe state (:mod:`hapnet.devices.port`)."""

    kind: str
    detail: str


@dataclass(frozen=True, slots=True)
class PeerRoamed(Event):
    """The newest authentic DATA of the session came from another address: this side sends
    there from now on (PROTOCOL.md §Peer address)."""

    session_id: int
    old: str
    new: str
    """``HOST:PORT``."""


@dataclass(frozen=True, slots=True)
class LinkChanged(Event):
    """What this side knows of the link changed (:mod:`hapnet.core.linkstate`): ``state`` is
    ``both_ways``, ``one_way_in``, ``one_way_out`` or ``down``; ``peer_safe`` whether the peer
    said its device is in its safe state; ``reason`` in words."""

    state: str
    peer_safe: bool
    reason: str
