"""Replay window on the sequence number (the IPsec/DTLS sliding-window scheme, RFC 4303 §3.4.3)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class ReplayWindow:
    """Accepts each sequence number at most once, and none older than ``size`` below the newest."""

    size: int = 1024
    highest: int = -1
    _seen: int = 0
    """Bit ``i`` set: ``highest − i`` has been accepted."""

    def check(self, seq: int) -> bool:
        """Whether ``seq`` would be accepted (does not record it)."""
        if seq > self.highest:
            return True
        age = self.highest - seq
        return age < self.size and not (self._seen >> age) & 1

    def accept(self, seq: int) -> bool:
        """Record ``seq`` if acceptable; returns whether it was."""
        if not self.check(seq):
            return False
        if seq > self.highest:
            shift = seq - self.highest
            self._seen = ((self._seen << shift) | 1) & ((1 << self.size) - 1)
            self.highest = seq
        else:
            self._seen |= 1 << (self.highest - seq)
        return True
