"""What a hapnet log holds, and the pure recorder that fills it (schemas: ``record.schema``).

Topics (``log_time`` = ``publish_time`` = the tick's or the datagram's time, ns since the Unix
epoch: the shell adds one wall-clock offset to its monotonic clock at start, so ticks stay evenly
spaced and two hosts' logs line up as well as their clocks do):

``/hapnet/config``  once at start: the effective configuration (never the key, nor any session
                    key: sessions appear as ``SessionEstablished`` events).
``/hapnet/tx``      every datagram sent: the frame, its cumulative ``E_in`` and its exact bytes.
``/hapnet/rx``      every datagram received and accepted, with its receive status, and the first
                    ``FULL_REJECTIONS_PER_S`` rejected of each status each second, bytes and all.
``/hapnet/rx_counted`` the other rejections (a flood's bulk, and HELLOs refused unread): counts
                    by status, once a tick when there were any. Every count stays exact.
``/hapnet/handshake`` every handshake message sent (HELLO, COOKIE_HELLO, RESPONSE, and the first
                    ``FULL_REJECTIONS_PER_S`` COOKIE replies each second: the rest are the
                    received HELLOs' ``cookie`` count); never any key. The live view leaves out
                    the bytes of every handshake message, here and in ``/hapnet/rx``.
``/hapnet/energy``  every tick: ``E_in`` of the encoder and its mirror of the peer decoder's output;
                    the local decoder's credit and debit (eq. 8-9, 15). ``dec_credit_j −
                    dec_out_j ≥ 0`` at every tick is the ledger's guarantee.
``/hapnet/signals`` every tick: the device's port (position, velocity, force), the wave given to
                    the encoder (``wave_out``) and the decoder's output (``wave_in``).
``/hapnet/stats``   once a second: counters, buffer depth, playout offset, and the last second's
                    RTT, bit rates and tick lateness.
``/hapnet/events``  every event of the endpoint, with a readable reason (``DatagramRejected``:
                    as ``/hapnet/rx``, the first of each status each second).
``/hapnet/log``     how many records were dropped so far, written whenever some had to be.

The :class:`Recorder` turns the endpoint's state after each receive and tick into messages; it is
pure (explicit times, no I/O), so the shell only hands its output to the sink.
"""

from __future__ import annotations

import base64
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hapnet.core import events
from hapnet.core.energy import FloatArray
from hapnet.endpoint import Endpoint, Receipt, TickResult, WavePort
from hapnet.record.records import Record
from hapnet.status import RECEIVE_STATUSES
from hapnet.wire import UDP_IP_HEADER_BYTES, Datagram, LinkFlags, MessageType

Message = dict[str, Any]


def config_message(config: Mapping[str, object]) -> Message:
    """A flat config with ``None`` as ``""`` (it never holds the key: only the key file's path)."""
    return {name: "" if value is None else value for name, value in config.items()}


def describe(event: events.Event) -> str:
    """A readable reason for an event (the log's ``reason`` field)."""
    match event:
        case events.DatagramRejected(status=status, detail=detail):
            return f"{status}: {detail}"
        case events.DeviceFaulted(kind=kind, detail=detail):
            return f"device fault ({kind}): {detail}; the side is in its safe state"
        case events.FrameLate(first_sample=sample):
            return f"frame at sample {sample} arrived after its playout tick"
        case events.ClockSlipped(step=step, offset_ticks=offset):
            what = "repeated a sample (peer clock slow)" if step > 0 else "skipped a sample"
            return f"clock drift: {what}; playout offset now {offset} ticks"
        case events.TickOverrun(late_ns=late, caught_up=caught_up, skipped=skipped):
            return (
                f"the loop woke {late / 1e6:.2f} ms late: {caught_up} tick(s) caught up, "
                f"{skipped} skipped"
            )
        case events.WatchdogTripped(silent_ns=silent):
            return f"no valid datagram for {silent / 1e6:.1f} ms: safe state"
        case events.WatchdogCleared():
            return "valid datagrams again: left the safe state"
        case events.PeerRestarted(old_session=old, new_session=new):
            return f"new handshake: session {old:#010x} -> {new:#010x}; the encoder restarts"
        case events.SessionEstablished(session_id=session, peer=peer):
            return f"session {session:#010x} established with {peer or 'the peer'}"
        case events.SessionReceiving(session_id=session):
            return f"first DATA of session {session:#010x}: receive state reset"
        case events.HandshakeRefused(reason=reason):
            return f"handshake refused: {reason}"
        case events.PassivityEnforced(channels=channels):
            return f"ledger scaled the output down on {channels} channel(s)"
        case events.PlayoutStarted(offset_ticks=offset):
            return f"playout started with offset {offset} ticks"
        case events.LinkChanged(state=state, reason=reason):
            return f"link {state}: {reason}"
        case events.PeerRoamed(old=old, new=new):
            return f"the peer moved from {old or '?'} to {new}: sending there"
    return type(event).__name__


def _floats(values: list[float] | FloatArray) -> list[float]:
    """A record's numbers: a tick's floats as they are (copied), an array flattened."""
    if type(values) is list:
        return list(values)
    result: list[float] = np.ravel(values).tolist()
    return result


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def _percentile(values: list[int], q: float, scale: float) -> float:
    """numpy's default (linear) percentile, in plain Python: ``np.percentile``'s first call in a
    process took 10 ms, a stall every daemon would suffer at its first stats message."""
    if not values:
        return -1.0
    ordered = sorted(values)
    position = q / 100 * (len(ordered) - 1)
    low = int(position)
    high = min(low + 1, len(ordered) - 1)
    value = ordered[low] + (ordered[high] - ordered[low]) * (position - low)
    return value / scale


FULL_REJECTIONS_PER_S = 10
"""Rejected datagrams of one status logged in full (their ``/hapnet/rx`` record, bytes and all,
and their ``DatagramRejected`` event) per second; the rest are counted in ``/hapnet/rx_counted``.
A flood is recorded, not copied: at 20,000 datagrams a second a copy of each made the writer drop
94-160k records per 5 s, once including ``SessionEstablished``."""


@dataclass(slots=True)
class Recorder:
    """Turns an endpoint's state into log records; pure: the shell passes every time in.

    ``clock_offset_ns`` maps the shell's monotonic clock to the Unix epoch for ``log_time``.
    """

    endpoint: Endpoint
    clock_offset_ns: int = 0
    _lateness_ns: list[int] = field(default_factory=list)
    _rtt_ns: list[int] = field(default_factory=list)
    _tx_bytes: int = 0
    _rx_bytes: int = 0
    _second: int = -1
    _full: Counter[str] = field(default_factory=Counter)
    """Records (``rx:STATUS``) and events (``event:STATUS``) of rejections logged this second."""
    _counted: Counter[str] = field(default_factory=Counter)
    _counted_bytes: int = 0

    def config(self, config: Mapping[str, object], now_ns: int) -> Record:
        """The ``/hapnet/config`` record (call once, first)."""
        message = config_message(config)
        return ("/hapnet/config", now_ns + self.clock_offset_ns, message)

    def received(self, data: bytes, receipt: Receipt, now_ns: int) -> Record | None:
        """The ``/hapnet/rx`` record of the datagram the endpoint just handled, or None if it is
        a rejection past this second's ``FULL_REJECTIONS_PER_S`` of its status (counted)."""
        if not receipt.status.accepted and not self._in_full(f"rx:{receipt.status}", now_ns):
            self.count(receipt.status, len(data))
            return None
        datagram = receipt.datagram
        if receipt.rtt_ns >= 0:
            self._rtt_ns.append(receipt.rtt_ns)
        message: Message = {
            "session": -1 if datagram is None else datagram.session,
            "seq": -1 if datagram is None else datagram.seq,
            "first_sample": -1 if datagram is None else datagram.frame.first_sample,
            "status": str(receipt.status),
            "playout_tick": receipt.playout_tick,
            "rtt_ns": receipt.rtt_ns,
            "energy_in_j": [] if datagram is None else list(datagram.frame.energy_floats()),
            "size_bytes": len(data),
            "datagram": _b64(data),
        }
        return ("/hapnet/rx", now_ns + self.clock_offset_ns, message)

    def count(self, status: str, size_bytes: int) -> None:
        """A rejected datagram counted, not copied (past its status's records this second, or
        refused unread by the shell)."""
        self._counted[status] += 1
        self._counted_bytes += size_bytes

    def counted(self, now_ns: int) -> Record | None:
        """The ``/hapnet/rx_counted`` record of the rejections counted since the last call, or
        None if there were none (the shell asks once a tick)."""
        if not self._counted:
            return None
        message = {"statuses": dict(self._counted), "size_bytes": self._counted_bytes}
        self._counted, self._counted_bytes = Counter(), 0
        return ("/hapnet/rx_counted", now_ns + self.clock_offset_ns, message)

    def _in_full(self, key: str, now_ns: int) -> bool:
        """Whether one more rejection record or event of ``key`` is logged in full this second
        (of the shell's clock: a budget, not a timeline)."""
        second = now_ns // 1_000_000_000
        if second != self._second:
            self._second = second
            self._full.clear()
        if self._full[key] >= FULL_REJECTIONS_PER_S:
            return False
        self._full[key] += 1
        return True

    def handshakes(self, now_ns: int) -> list[Record]:
        """The ``/hapnet/handshake`` records of the handshake messages sent since the last call
        (COOKIE replies past this second's ``FULL_REJECTIONS_PER_S`` are not copied: each
        answered a HELLO counted ``cookie``)."""
        at = now_ns + self.clock_offset_ns
        return [
            (
                "/hapnet/handshake",
                at,
                {
                    "kind": MessageType(data[1]).name,
                    "to": f"{addr[0]}:{addr[1]}",
                    "size_bytes": len(data),
                    "datagram": _b64(data),
                },
            )
            for data, addr in self.endpoint.take_handshakes_sent()
            if data[1] != MessageType.COOKIE or self._in_full("tx:cookie", now_ns)
        ]

    def event(self, event: events.Event, now_ns: int) -> Record | None:
        """The ``/hapnet/events`` record of one event (None: a ``DatagramRejected`` past this
        second's ``FULL_REJECTIONS_PER_S`` of its status; ``/hapnet/rx_counted`` counts it)."""
        if isinstance(event, events.DatagramRejected) and not self._in_full(
            f"event:{event.status}", now_ns
        ):
            return None
        message = {
            "tick": event.tick,
            "kind": type(event).__name__,
            "reason": describe(event),
            "ticks_run": self.endpoint.ticks,
        }
        return ("/hapnet/events", now_ns + self.clock_offset_ns, message)

    def sent(self, sent: Sequence[tuple[Datagram, bytes]], now_ns: int) -> list[Record]:
        """The ``/hapnet/tx`` records of DATA datagrams sent (a tick's, or the goodbye)."""
        at = now_ns + self.clock_offset_ns
        codec = self.endpoint.spec.name
        return [
            (
                "/hapnet/tx",
                at,
                {
                    "session": datagram.session,
                    "seq": datagram.seq,
                    "first_sample": datagram.frame.first_sample,
                    "codec": codec,
                    "k": datagram.k,
                    "values": list(datagram.frame.flat_values()),
                    "energy_in_j": list(datagram.frame.energy_floats()),
                    "modes": list(datagram.frame.mode_bytes()),
                    "size_bytes": len(data),
                    "wire_bytes": len(data) + UDP_IP_HEADER_BYTES,
                    "datagram": _b64(data),
                    "closing": bool(datagram.flags & LinkFlags.CLOSING),
                },
            )
            for datagram, data in sent
        ]

    def ticked(
        self, now_ns: int, lateness_ns: int, device: WavePort, result: TickResult
    ) -> list[Record]:
        """The records of the tick the endpoint just ran (its tick counter already advanced)."""
        ep = self.endpoint
        tick = ep.ticks - 1
        at = now_ns + self.clock_offset_ns
        offset = ep.playout_offset_ticks
        records = self.sent(result.sent, now_ns)
        records.append(
            (
                "/hapnet/energy",
                at,
                {
                    "tick": tick,
                    "enc_in_j": _floats(ep.tx_energy_in_j),
                    "enc_out_j": _floats(ep.tx_energy_out_j),
                    "dec_out_j": _floats(ep.rx_energy_out_j),
                    "dec_credit_j": _floats(ep.rx_credit_j),
                    "playing": result.playing,
                    "playout_started": offset is not None,
                    "playout_offset_ticks": 0 if offset is None else offset,
                },
            )
        )
        records.append(
            (
                "/hapnet/signals",
                at,
                {
                    "tick": tick,
                    "position_m": _floats(device.position_m),
                    "velocity_m_per_s": _floats(device.velocity_m_per_s),
                    "force_n": _floats(device.force_n),
                    "wave_out": _floats(result.wave_out),
                    "wave_in": _floats(result.wave_in),
                    "safe": ep.safe,
                    "tick_lateness_ns": lateness_ns,
                },
            )
        )
        balance = getattr(device, "balance_j", None)
        if balance is not None:  # the model-mediated link's sides (hapnet.devices.mm)
            operator = ep.config.role == "operator"
            records.append(
                (
                    "/hapnet/mm",
                    at,
                    {
                        "tick": tick,
                        "tank_j": _floats(device.tank_j) if operator else [],  # type: ignore[attr-defined]
                        "balance_j": _floats(balance),
                        "model": _floats(device.model),  # type: ignore[attr-defined]
                        "rendered_stiffness_n_per_m": (
                            _floats(device.rendered_stiffness_n_per_m)  # type: ignore[attr-defined]
                            if operator
                            else []
                        ),
                    },
                )
            )
        self._lateness_ns.append(lateness_ns)
        ticks_per_second = max(1, round(ep.config.fs_hz))
        if ep.ticks % ticks_per_second == 0:
            records.append(("/hapnet/stats", at, self._stats(tick)))
        return records

    def _stats(self, tick: int) -> Message:
        ep = self.endpoint
        window_s = len(self._lateness_ns) * ep.ts_s
        tx_bps = (ep.tx.bytes_wire - self._tx_bytes) * 8 / window_s if window_s else 0.0
        rx_bps = (ep.rx.bytes_wire - self._rx_bytes) * 8 / window_s if window_s else 0.0
        offset = ep.playout_offset_ticks
        message: Message = {
            "tick": tick,
            "link": str(ep.link_state),
            "peer_safe": ep.link.peer_safe,
            "safe": ep.safe,
            "roams": ep.session.roams,
            "sent": ep.tx.datagrams,
            "received": ep.rx.datagrams,
            "statuses": {status: ep.statuses[status] for status in RECEIVE_STATUSES},
            "lost": ep.lost,
            "reordered": ep.reordered,
            "buffer_frames": ep.rx_frames_buffered,
            "playout_started": offset is not None,
            "playout_offset_ticks": 0 if offset is None else offset,
            "slips": ep.slips,
            "enforced_ticks": ep.enforced_samples,
            "watchdog_trips": ep.watchdog_trips,
            "socket_errors": sum(ep.socket_errors.values()),
            "rtt_ms_p50": _percentile(self._rtt_ns, 50, 1e6),
            "rtt_ms_max": max(self._rtt_ns) / 1e6 if self._rtt_ns else -1.0,
            "tx_bitrate_bps": tx_bps,
            "rx_bitrate_bps": rx_bps,
            "tick_lateness_us_p50": _percentile(self._lateness_ns, 50, 1e3),
            "tick_lateness_us_p99": _percentile(self._lateness_ns, 99, 1e3),
            "tick_lateness_us_max": max(self._lateness_ns) / 1e3 if self._lateness_ns else -1.0,
        }
        self._lateness_ns.clear()
        self._rtt_ns.clear()
        self._tx_bytes, self._rx_bytes = ep.tx.bytes_wire, ep.rx.bytes_wire
        return message
