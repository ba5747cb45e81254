"""Replay window on the sequence number (the IPsec/DTLS sliding-window scheme, RFC 4303 §3.4.3).

The window is a bitmap of ``size`` bits, so every check and every advance costs O(size / 64)
word operations at most, whatever the jump: a jump of ``size`` or more clears the bitmap instead of
shifting it (the old scheme shifted by the jump itself, and a jump of 2^40 exhausted memory).
Forward jumps beyond :data:`MAX_SEQ_JUMP` are refused: an honest sender advances by one per
datagram and starts a new session (sequence 0) after any long silence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

MAX_SEQ_JUMP = 1 << 20
"""The largest forward jump accepted: 17 minutes of datagrams at raw's 1 kHz, far more than any
loss burst a live session survives (the initiator re-handshakes after a watchdog's silence)."""


@dataclass(slots=True)
class ReplayWindow:
    """Accepts each sequence number at most once, and none older than ``size`` below the newest."""

    size: int = 1024
    highest: int = -1
    _seen: int = 0
    """Bit ``i`` set: ``highest − i`` has been accepted."""
    _mask: int = field(init=False, repr=False, default=0)
    """``size`` ones: the bitmap's width, computed once."""

    def __post_init__(self) -> None:
        self._mask = (1 << self.size) - 1

    def verdict(self, seq: int) -> str:
        """``ok``, ``replayed`` (seen), ``stale`` (older than the window) or ``seq_jump``."""
        if seq > self.highest:
            return "ok" if seq - self.highest <= MAX_SEQ_JUMP else "seq_jump"
        age = self.highest - seq
        if age >= self.size:
            return "stale"
        return "replayed" if (self._seen >> age) & 1 else "ok"

    def check(self, seq: int) -> bool:
        """Whether ``seq`` would be accepted (does not record it)."""
        return self.verdict(seq) == "ok"

    def accept(self, seq: int) -> bool:
        """Record ``seq`` if acceptable; returns whether it was."""
        if seq == self.highest + 1:  # the next one, nearly always: acceptable by construction
            self._seen = ((self._seen << 1) | 1) & self._mask
            self.highest = seq
            return True
        if not self.check(seq):
            return False
        if seq > self.highest:
            shift = seq - self.highest
            if shift >= self.size:
                self._seen = 1
            else:
                self._seen = ((self._seen << shift) | 1) & self._mask
            self.highest = seq
        else:
            self._seen |= 1 << (self.highest - seq)
        return True
