"""What one peer session's datagrams say about the path, counted as they arrive (pure).

A side receives each session's DATA with sequence numbers +1 per datagram and the peer's send
time. From those alone, with no clock sync:

* **loss and reordering**: the sequence range seen against the datagrams received
  (:attr:`SessionReceipts.lost`), and a datagram older than the newest (reordered: accepted, and
  counted);
* **why a frame was late** (:meth:`SessionReceipts.delays`): how much later than the session's
  fastest it was *sent* (the peer's loop; its ``send_ns`` against its own sample timeline, the
  peer's clock only) and how much longer it *travelled* (arrival against ``send_ns``, less the
  lowest such), each against its own minimum, so neither needs the two clocks to agree;
* **the session's lowest transit** on the pair of clocks (``now − send_ns``), which a new session
  of the same peer anchors its playout from (``Endpoint`` resumes without a warm-up).

The endpoint keeps one per session and the run's totals itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(slots=True)
class SessionReceipts:
    """The receive accounting of one peer session."""

    tick_ns: int
    """The peer's sample period (its sample ``n`` is nominally sent at ``n·tick_ns``)."""
    received: int = field(init=False, default=0)
    min_transit_ns: int | None = field(init=False, default=None)
    """The lowest ``now − send_ns`` (the clocks' offset plus the fastest transit)."""
    _seq_low: int | None = field(init=False, default=None)
    _seq_high: int = field(init=False, default=-1)
    _min_lead_ns: int | None = field(init=False, default=None)

    def take(self, seq: int) -> tuple[bool, bool]:
        """Count an authentic datagram of sequence ``seq``: whether it is the newest so far
        (its flags are then the peer's current word), and whether it arrived after a later one
        (reordered: accepted, and counted by the caller over the run)."""
        newest, reordered = seq > self._seq_high, seq < self._seq_high
        self._seq_high = max(self._seq_high, seq)
        if self._seq_low is None or seq < self._seq_low:
            self._seq_low = seq
        self.received += 1
        return newest, reordered

    @property
    def lost(self) -> int:
        """Sequence numbers in the range seen that never arrived."""
        if self._seq_low is None:
            return 0
        return max(0, self._seq_high - self._seq_low + 1 - self.received)

    def delays(self, send_ns: int, first_sample: int, now_ns: int) -> tuple[int, int]:
        """``(sent late, travelled long)`` of a datagram, in ns, each against the session's
        lowest so far (this datagram included)."""
        lead = send_ns - first_sample * self.tick_ns
        transit = now_ns - send_ns
        low_lead, low_transit = self._min_lead_ns, self.min_transit_ns
        self._min_lead_ns = lead if low_lead is None else min(low_lead, lead)
        self.min_transit_ns = transit if low_transit is None else min(low_transit, transit)
        return lead - self._min_lead_ns, transit - self.min_transit_ns
