"""One side of a hapnet link, as a pure state machine (the shape of aioquic's connection).

The shell drives it::

    endpoint.receive_datagram(data, now_ns, addr)   # each datagram from the socket
    wave_in = endpoint.tick(now_ns, device)         # once per tick, on the tick's deadline
    for data, addr in endpoint.datagrams_to_send(): sock.sendto(data, addr)
    while (event := endpoint.next_event()) is not None: log(event)
    endpoint.skip(ticks, now_ns)                    # ticks the overload policy skipped

Its only timer is the tick: the watchdog and the operator's HELLO schedule are checked inside
every tick, so the shell needs no other deadline (``get_timer`` had no caller and is gone).

Inside a tick: the session layer sends a HELLO if one is due (operator); the watchdog is checked;
the jitter buffer plays this tick's incoming wave through the decoder's ledger; the device (a
plant, or later real hardware) steps with it and returns the outgoing wave (scattering is inside
the device step, so the HSI's implicit solve sees this tick's wave: DESIGN.md §5, trap 1);
the encoder absorbs it, and any frame becomes exactly one DATA datagram sealed under the session's
key for this direction. So once a session runs, every path carries exactly one datagram per ``k``
ticks whatever the signal does; before it, frames are counted as unsent.

Receive path: :class:`~hapnet.session.Session` does the handshake, the session lookup, the replay
window and the AEAD; a datagram it refuses is counted by status and reported as an event, and
none reaches the decoder. A new session (a completed handshake, never a data datagram) resets the
encoder when this side starts sending under it, and the receive state (jitter buffer, decoder,
ledger) when its first DATA arrives, so each session's channel is passive on its own: energy
claims of one session are never credited to another. The round-trip time comes from the echoed
send time and the peer's hold time, so no clock sync is needed.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from hapnet import limits
from hapnet.core import events
from hapnet.core.codecs import Frame, HoldPolicy, ReceiveOutcome, get_codec
from hapnet.core.codecs.base import DecoderStats
from hapnet.core.energy import FloatArray
from hapnet.core.histogram import LogHistogram
from hapnet.core.jitter import WARMUP_NS, JitterBuffer
from hapnet.core.linkstate import Link, LinkMonitor
from hapnet.core.margins import LowestAfterChanges, LowestBeforeChanges
from hapnet.core.paths import TickDecoder, codec_path
from hapnet.core.receive import WAVE_FILTER_HZ, TickWaveFilter, Watchdog, filter_alpha
from hapnet.core.rxsession import SessionReceipts
from hapnet.core.tick import TickEncoder, TickPlay
from hapnet.core.wave import WAVE_IMPEDANCE_N_S_PER_M, check_impedance
from hapnet.endpoint_summary import summarize, summarize_link
from hapnet.errors import ConfigError
from hapnet.session import (
    Address,
    Established,
    Receiving,
    Refused,
    Roamed,
    Session,
    State,
)
from hapnet.status import ReceiveStatus
from hapnet.summary import (
    DaemonSummary,
    LinkSummary,
)
from hapnet.wire import UDP_IP_HEADER_BYTES, VERSION, Datagram, LinkFlags, LinkParams

ROLES = ("operator", "teleoperator")

_CLOSING = int(LinkFlags.CLOSING)
"""As a plain int: ``int & IntFlag`` goes through enum's operators, per datagram."""


RESUME_MAX_EXCESS_NS = 50_000_000
"""A new session's first frame may have travelled at most this much longer than the last
session's fastest to anchor without a warm-up (beyond it the transit is not known well enough)."""
RESUME_SLACK_NS = 1_000_000
"""And at most this much faster (a faster first frame means the path changed, or the clock)."""


def _show(addr: Address | None) -> str:
    """``HOST:PORT`` (empty if not known)."""
    return "" if addr is None else f"{addr[0]}:{addr[1]}"


_STORED_STATUS = {
    ReceiveOutcome.STORED: ReceiveStatus.OK,
    ReceiveOutcome.DUPLICATE: ReceiveStatus.DUPLICATE,
    ReceiveOutcome.TOO_EARLY: ReceiveStatus.TOO_EARLY,
}


class Receipt(NamedTuple):
    """What :meth:`Endpoint.receive_datagram` did with one datagram (for the shell and a
    recorder: the endpoint keeps no "last received" state)."""

    status: ReceiveStatus
    datagram: Datagram | None = None
    """The DATA datagram, decoded (None if it was refused or a handshake message)."""
    playout_tick: int = -1
    """The local tick its first still-playable sample plays at; -1 if none will."""
    rtt_ns: int = -1
    """The round trip measured from its echo; -1 if it carried none."""


class TickResult(NamedTuple):
    """What one :meth:`Endpoint.tick` did (a tuple: built every tick, and a frozen dataclass
    costs a microsecond more to build)."""

    wave_in: list[float] | FloatArray
    """The incoming wave played this tick (zero before playout): one float per DoF on a wave
    path, an mm path's ``(width, dof)`` array."""
    wave_out: list[float] | FloatArray
    """The wave the device gave the encoder (as the device gave it)."""
    sent: Sequence[tuple[Datagram, bytes]]
    """The DATA datagrams this tick (and any skip before it) produced, with their bytes."""
    playing: bool
    """Whether the incoming wave came from the decoder (playout has started)."""


class WavePort(Protocol):
    """A device behind an endpoint: steps once per tick with the incoming wave.

    The sample is a flat list of floats both ways (``wave_floats``; a port written for arrays
    is adapted, :mod:`hapnet.devices.waves`): one per DoF on a wave path, an mm path's
    ``width`` rows of ``dof`` in turn. Its port state after the last step (per DoF, a list or an
    array) is what the log records as its signals.
    """

    position_m: Any
    velocity_m_per_s: Any
    force_n: Any

    def step(self, wave_in: Any) -> Any:
        """Advance one tick coupled to the link; return the outgoing wave."""
        ...

    def safe_step(self) -> Any:
        """Advance one tick in the safe state; return the outgoing wave (zero)."""
        ...


@dataclass(frozen=True, slots=True)
class EndpointConfig:
    """What one side needs; both sides must agree on codec, k, dof, b and fs (the handshake
    checks, and refuses a peer that differs by name)."""

    role: str = "operator"
    """``operator`` (sends the command wave, starts the handshake) or ``teleoperator``."""
    codec: str = "eds"
    k: int = 10
    dof: int = 1
    b_n_s_per_m: float = WAVE_IMPEDANCE_N_S_PER_M
    fs_hz: float = 1000.0
    margin_ms: float = 5.0
    """Playout delay added on top of the lowest observed transit, to absorb jitter."""
    watchdog_ms: float = 250.0
    """Silence after which the device goes to its safe state (and the operator re-handshakes)."""
    warmup_ms: float = WARMUP_NS / 1e6
    """The window whose lowest transit anchors the playout offset (:mod:`hapnet.core.jitter`)."""
    wave_filter_hz: float = WAVE_FILTER_HZ
    """Cut-off of the passive low-pass on the received wave (:class:`WaveFilter`); 0: none."""
    replay_window: int = 1024
    policy: HoldPolicy = HoldPolicy.HOLD
    accept_resent: bool = False
    """Take a session from ``hapnet replay --send`` (``--accept-resent``); refused otherwise."""

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ConfigError("role", self.role, "operator or teleoperator")
        limits.DOF.check("dof", self.dof)
        codec_path(get_codec(self.codec), "command", self.k, self.dof, 1e-3)  # validates k
        check_impedance(self.b_n_s_per_m)
        limits.FS_HZ.check("fs_hz", self.fs_hz)
        limits.TIME_MS.check("margin_ms", self.margin_ms)
        limits.WATCHDOG_MS.check("watchdog_ms", self.watchdog_ms)
        limits.TIME_MS.check("warmup_ms", self.warmup_ms)
        filter_alpha(self.wave_filter_hz, 1.0 / self.fs_hz)  # validates the cut-off
        limits.REPLAY_WINDOW.check("replay_window", self.replay_window)

    @property
    def tick_ns(self) -> int:
        """The tick period."""
        return round(1e9 / self.fs_hz)

    def link_params(self) -> LinkParams:
        """What the handshake carries and compares."""
        spec = get_codec(self.codec)
        return LinkParams(
            VERSION, spec.wire_id, self.k, self.dof, float(self.b_n_s_per_m), float(self.fs_hz)
        )


@dataclass(slots=True)
class PathCounters:
    """Counters of one direction as seen from this side."""

    datagrams: int = 0
    bytes_wire: int = 0
    samples: int = 0


class Endpoint:
    """One side: encoder for the outgoing path, jitter buffer and decoder for the incoming one,
    and the session layer that keys both."""

    def __init__(
        self,
        config: EndpointConfig,
        key: bytes,
        entropy: Callable[[int], bytes],
        peer: Address | None = None,
        wall_offset_ns: int = 0,
    ) -> None:
        self.config = config
        self.spec = get_codec(config.codec)
        self._frame_k = self.spec.frame_k(config.k)
        operator = config.role == "operator"
        ts_s = 1.0 / config.fs_hz
        self.tx_codec = codec_path(self.spec, self.tx_path, config.k, config.dof, ts_s)
        """The path this side sends (the operator's ``command``)."""
        self.rx_codec = codec_path(
            self.spec, self.rx_path, config.k, config.dof, ts_s, config.policy
        )
        """The path it receives."""
        self.session = Session(
            config.role,
            config.link_params(),
            key,
            entropy,
            peer=peer if operator else None,
            allowed_hosts=None if operator or peer is None else frozenset({peer[0]}),
            wall_offset_ns=wall_offset_ns,
            silence_ns=round(config.watchdog_ms * 1e6),
            replay_window=config.replay_window,
            accept_resent=config.accept_resent,
        )
        self.ts_s = 1.0 / config.fs_hz
        self.ticks = 0
        self.t0_ns: int | None = None
        self.watchdog = Watchdog(round(config.watchdog_ms * 1e6))
        """This side's safe state: safe until an authentic datagram arrives, and after silence."""
        self.link = LinkMonitor(round(config.watchdog_ms * 1e6))
        """Whether data flows both ways (:mod:`hapnet.core.linkstate`): the peer's flags."""
        self.expected_trips = 0
        """Watchdog trips after the peer said it was stopping (not a fault)."""
        self.late_network = 0
        """Late frames that travelled longer than the margin holds (the network's jitter)."""
        self.late_peer_loop = 0
        """Late frames the peer sent late (its loop fell behind), not the network's."""
        self.late_transit_max_ns = 0
        """The most a network-late frame travelled beyond the lowest transit: the margin that
        would have held every one of them."""
        self.device_safe = False
        """The device reported a fault of its own at the last tick (``faulted``)."""
        self.tx = PathCounters()
        self.rx = PathCounters()
        self.statuses: Counter[str] = Counter()
        self.rtt = LogHistogram()
        """Every round trip measured (constant memory: quantiles within 2.3 %)."""
        self.slips = 0
        self.reordered = 0
        self.enforced_samples = 0
        self.sessions = 0
        """Sessions established so far (1 in a run without restarts)."""
        self.first_session_tick = -1
        """The tick at which the first session was established (-1: none yet)."""
        self.unsent = 0
        """Frames produced while there was no session to seal them under (not sent)."""
        self.overruns = 0
        """Wake-ups that found more than one tick due (:mod:`hapnet.core.pacing`)."""
        self.caught_up_ticks = 0
        """Ticks run late, back to back, to catch up."""
        self.skipped_ticks = 0
        """Ticks skipped: the device did not step; a zero wave (no energy) was sent for them."""
        self.resumed_sessions = 0
        """New sessions whose playout anchored from the last session's transit (no warm-up)."""
        self.stall_frames_dropped = 0
        """Frames of skipped ticks not sent after a stall longer than the watchdog (``skip``)."""
        self.socket_errors: Counter[str] = Counter()
        """Send and receive errors the shell met, by errno name (the shell reports them)."""
        self._tx_margin = LowestAfterChanges(config.dof)
        self._rx_margin = LowestBeforeChanges(config.dof)
        self._outbox: list[tuple[bytes, Address]] = []
        self._handshakes_sent: list[tuple[bytes, Address]] = []
        self._events: deque[events.Event] = deque()
        self._peer_echo_ns = 0
        self._peer_echo_at_ns = 0
        self._now_ns = 0
        """The time of the last tick or datagram (for news that carries no time of its own)."""
        self._last_frame: Frame | None = None
        """The last frame sent (re-sent, marked ``CLOSING``, by :meth:`close`)."""
        self._resume_transit_ns: int | None = None
        """The last session's lowest transit, until a new session's first frame anchors on it."""
        self._closed = False
        self._sent: list[tuple[Datagram, bytes]] = []
        """DATA datagrams sealed since the last tick began (a skip's frames, then the tick's)."""
        self._last_out: FloatArray = np.zeros(self.tx_shape)
        """The last outgoing sample (mm's skipped ticks repeat it; see :meth:`skip`)."""
        self.receipts = SessionReceipts(config.tick_ns)
        """This peer session's receive accounting (loss, reordering, delays)."""
        self._new_session_state()

    @property
    def session_id(self) -> int:
        """The current session's id (0 before the first handshake completes)."""
        return self.session.session_id or 0

    def socket_error(self, name: str) -> None:
        """The shell met a socket error (``ECONNREFUSED``...): counted here, for stats and logs."""
        self.socket_errors[name] += 1

    def set_peer(self, peer: Address | None) -> None:
        """The configured peer, as the shell last resolved it: the operator's HELLOs go there;
        the teleoperator answers HELLOs from that host only (any port; PROTOCOL.md)."""
        if self.config.role == "operator":
            self.session.set_peer(peer)
        else:
            self.session.set_allowed_hosts(None if peer is None else frozenset({peer[0]}))

    def set_allowed_hosts(self, hosts: frozenset[str] | None) -> None:
        """The teleoperator: the hosts ``--peer`` names (all its addresses)."""
        self.session.set_allowed_hosts(hosts)

    @property
    def refusal(self) -> str | None:
        """Why a handshake was refused (a mismatch, named), if one was."""
        return self.session.refusal

    @property
    def refusal_fails_run(self) -> bool:
        """A refusal with no session after it: a misconfigured peer this side never got past.
        One followed by a session (a corrected operator) is reported but fails nothing."""
        return self.refusal is not None and not self.session.served_since_refusal

    @property
    def failure(self) -> str | None:
        """Why this side cannot go on, if it cannot: the operator whose handshake was refused.

        Its answer is authentic and bound to its own fresh HELLO, so nobody else can cause this.
        The teleoperator never fails here: a corrected operator may still come.
        """
        if self.session.state is State.REFUSED and self.refusal is not None:
            return f"handshake refused: {self.refusal}"
        return None

    # --- receive -----------------------------------------------------------------------------

    def _new_session_state(self) -> None:
        """Fresh send and receive state (at construction)."""
        self._new_send_state()
        self._new_receive_state()

    def _new_send_state(self) -> None:
        """A fresh encoder: the outgoing path of a new session starts at E_in = 0, so each
        session's channel is passive on its own (its peer's decoder starts afresh with it)."""
        self.encoder: TickEncoder = self.tx_codec.encoder()
        self._tx_margin.changed()

    def _new_receive_state(self) -> None:
        """Fresh jitter buffer, decoder and ledger: no claim of one session is credited to
        another (called when the first DATA of a new session arrives)."""
        c = self.config
        self.decoder: TickDecoder = self.rx_codec.decoder()
        self.jitter: JitterBuffer[TickPlay] = JitterBuffer(
            self.decoder, c.tick_ns, round(c.margin_ms * 1e6), warmup_ns=round(c.warmup_ms * 1e6)
        )
        cutoff = c.wave_filter_hz if self.rx_codec.wave_filter else 0.0
        self.wave_filter = TickWaveFilter(cutoff, self.ts_s, c.dof)
        # What plays before playout: a zero sample, flat floats (an mm sample's rows in turn).
        self._silence: list[float] = np.zeros(self.rx_shape).ravel().tolist()
        if self.t0_ns is not None:
            self.jitter.start_clock(self.t0_ns)
        # The last session's lowest transit on the peer's clock (now − send_ns): a new session
        # of the same peer clock anchors its playout from it, without a warm-up.
        self._resume_transit_ns = self.receipts.min_transit_ns
        self.receipts = SessionReceipts(c.tick_ns)
        self._peer_echo_ns = 0

    @property
    def tx_shape(self) -> tuple[int, ...]:
        """One sent sample: ``(dof,)`` waves, or ``(width, dof)`` on an mm path."""
        return self.tx_codec.sample_shape

    @property
    def tx_path(self) -> str:
        """``command`` (the operator's) or ``reflection`` (the teleoperator's)."""
        return "command" if self.config.role == "operator" else "reflection"

    @property
    def rx_path(self) -> str:
        """The path this side receives."""
        return "reflection" if self.config.role == "operator" else "command"

    @property
    def rx_shape(self) -> tuple[int, ...]:
        """One received sample: ``(dof,)`` waves, or ``(width, dof)`` on an mm path."""
        return self.rx_codec.sample_shape

    def refuse_unread(self, status: ReceiveStatus) -> None:
        """The shell refused a datagram without reading it (a HELLO over budget,
        :meth:`Session.hello_over_budget`): counted under ``status`` like any rejection, with no
        event (a flood's bulk would be a flood of events; the log aggregates it)."""
        self.statuses[status] += 1

    def _reject(self, status: ReceiveStatus, detail: str) -> Receipt:
        self.statuses[status] += 1
        self._events.append(events.DatagramRejected(self.ticks, status, detail))
        return Receipt(status)

    def receive_datagram(self, data: bytes, now_ns: int, addr: Address | None = None) -> Receipt:
        """Handle one datagram from ``addr``: its receive status (PROTOCOL.md) and what it
        carried."""
        self._now_ns = now_ns
        received = self.session.receive(data, addr, now_ns)
        self._take_session_output()
        status = received.status
        if status is ReceiveStatus.HANDSHAKE or status is ReceiveStatus.SUPERSEDED:
            self.statuses[status] += 1  # authentic, and not a rejection
            if status is ReceiveStatus.HANDSHAKE and self.config.role == "operator":
                self.watchdog.feed(now_ns)  # the peer's authentic answer: it is alive
            # (The teleoperator's liveness is DATA only: answering HELLOs proves nothing.)
            return Receipt(status)
        datagram = received.datagram
        if datagram is None:
            return self._reject(status, received.detail)
        c = self.config
        shape = (datagram.codec, datagram.k, datagram.frame.dof)
        if shape != (self.spec.wire_id, c.k, c.dof):  # the handshake agreed: a peer's bug
            detail = f"frame of codec {datagram.codec} k {datagram.k}"
            return self._reject(ReceiveStatus.MALFORMED, detail)
        misfit = self.rx_codec.refusal(datagram.frame)
        if misfit is not None:
            return self._reject(ReceiveStatus.MALFORMED, misfit)
        return self._accept(datagram, len(data), now_ns)

    def _take_session_output(self) -> None:
        """Handshake messages to send, and what the session layer reports."""
        if self.session.outbox:
            self._outbox.extend(self.session.outbox)
            self._handshakes_sent.extend(self.session.outbox)
            self.session.outbox.clear()
        if self.session.news:
            self._take_news()

    def take_handshakes_sent(self) -> Sequence[tuple[bytes, Address]]:
        """Handshake messages produced since the last call (for the log's ``/hapnet/handshake``)."""
        if not self._handshakes_sent:  # nearly every tick: no new list on the 1 kHz path
            return ()
        out, self._handshakes_sent = self._handshakes_sent, []
        return out

    def _take_news(self) -> None:
        while self.session.news:
            news = self.session.news.popleft()
            if isinstance(news, Established):
                self.sessions += 1
                if self.first_session_tick < 0:
                    self.first_session_tick = self.ticks
                if news.replaced is not None:
                    self._events.append(
                        events.PeerRestarted(self.ticks, news.replaced, news.session_id)
                    )
                self._new_send_state()
                self.link.new_session(self._now_ns)
                peer = _show(news.peer)
                self._events.append(events.SessionEstablished(self.ticks, news.session_id, peer))
            elif isinstance(news, Receiving):
                self._rx_margin.changing(self._rx_available_j)  # the old ledger, at its last play
                self._new_receive_state()
                self._events.append(events.SessionReceiving(self.ticks, news.session_id))
            elif isinstance(news, Roamed):
                self._events.append(
                    events.PeerRoamed(self.ticks, news.session_id, _show(news.old), _show(news.new))
                )
            elif isinstance(news, Refused):
                self._events.append(events.HandshakeRefused(self.ticks, news.reason))

    def _accept(self, datagram: Datagram, size: int, now_ns: int) -> Receipt:
        receipts = self.receipts
        delays = receipts.delays(datagram.send_ns, datagram.frame.first_sample, now_ns)
        newest, reordered = receipts.take(datagram.seq)
        self.link.heard(now_ns, datagram.flags if newest else None)
        self.reordered += reordered
        self.rx.datagrams += 1
        self.rx.bytes_wire += size + UDP_IP_HEADER_BYTES
        self.watchdog.feed(now_ns)
        self._peer_echo_ns, self._peer_echo_at_ns = datagram.send_ns, now_ns
        rtt = now_ns - datagram.echo_ns - datagram.hold_ns if datagram.echo_ns else -1
        if rtt >= 0:
            self.rtt.add(rtt)
        self._start_clock(now_ns)
        if datagram.flags & _CLOSING:
            # The peer's goodbye: its last frame once more, already had (or lost: its samples
            # are past). Authentic and counted; nothing in it plays.
            self.statuses[ReceiveStatus.OK] += 1
            return Receipt(ReceiveStatus.OK, datagram, -1, rtt)
        before = self.jitter.offset_ticks
        if before is None and self._resume_transit_ns is not None:
            self._resume(now_ns - datagram.send_ns - self._resume_transit_ns)
        self._rx_margin.changing(self._rx_available_j)  # the claim may raise the credit
        outcome = self.jitter.receive(datagram.frame, now_ns, self.ticks)
        if before is None and self.jitter.offset_ticks is not None:
            self._events.append(events.PlayoutStarted(self.ticks, self.jitter.offset_ticks))
        playout_tick = self._playout_tick(datagram.frame, outcome)
        if outcome is ReceiveOutcome.LATE:
            status = ReceiveStatus.LATE
            self._events.append(events.FrameLate(self.ticks, datagram.frame.first_sample))
            self._blame_late(*delays)
        else:
            status = _STORED_STATUS[outcome]
        self.statuses[status] += 1
        return Receipt(status, datagram, playout_tick, rtt)

    def _resume(self, excess_ns: int) -> None:
        """A new session's first frame travelled ``excess_ns`` longer than the last session's
        fastest, on the same clock pair: anchor the playout at once (no 200 ms warm-up), when
        that is plausible. A peer on another host (another monotonic clock) shows an excess of
        seconds or a negative one, and gets the warm-up as any first session does."""
        self._resume_transit_ns = None
        if -RESUME_SLACK_NS <= excess_ns <= RESUME_MAX_EXCESS_NS:
            self.jitter.resume(excess_ns)
            self.resumed_sessions += 1

    def _blame_late(self, sent_late_ns: int, travelled_ns: int) -> None:
        """A late frame is the network's when it travelled longer than the margin holds, else
        the peer's loop's (it was sent late): counted apart, so a headline names the cause."""
        if travelled_ns >= sent_late_ns:
            self.late_network += 1
            self.late_transit_max_ns = max(self.late_transit_max_ns, travelled_ns)
        else:
            self.late_peer_loop += 1

    def _playout_tick(self, frame: Frame, outcome: ReceiveOutcome) -> int:
        """The local tick at which the frame's first sample that will play, plays (or -1).

        A late frame still plays the samples whose ticks have not passed (the decoder keeps it).
        """
        offset = self.jitter.offset_ticks
        next_sample = self.decoder.next_sample
        if offset is None or outcome not in (ReceiveOutcome.STORED, ReceiveOutcome.LATE):
            return -1
        if frame.first_sample + self._frame_k <= next_sample:
            return -1
        return max(frame.first_sample, next_sample) + offset

    # --- tick --------------------------------------------------------------------------------

    def poll(self, now_ns: int) -> None:
        """Send a HELLO if one is due (the operator; every tick does this first). A driver that
        completes the handshake before its first tick (:mod:`hapnet.sim.faithful`) calls it."""
        self._start_clock(now_ns)
        self._now_ns = now_ns
        self.session.poll(now_ns)
        self._take_session_output()

    def tick(self, now_ns: int, device: WavePort) -> TickResult:
        """Run one tick at ``now_ns``: what it played, produced and sent."""
        self.poll(now_ns)
        self._watchdog(now_ns)
        self._check_link(now_ns)
        before = self.jitter.offset_ticks
        result = self.jitter.play(self.ticks)
        wave_in = self.wave_filter(self._silence if result is None else result.values)
        if before is None and self.jitter.offset_ticks is not None:
            self._events.append(events.PlayoutStarted(self.ticks, self.jitter.offset_ticks))
        for step in self.jitter.take_slips():
            self.slips += 1
            self._events.append(
                events.ClockSlipped(self.ticks, step, self.jitter.offset_ticks or 0)
            )
        if result is not None:
            if result.enforced:
                self.enforced_samples += 1
                self._events.append(events.PassivityEnforced(self.ticks, result.enforced))
            self._rx_margin.observed()
        wave_out = device.safe_step() if self.safe else device.step(wave_in)
        self.device_safe = bool(getattr(device, "faulted", False))
        self._last_out = wave_out
        frame = self.encoder.step(wave_out)
        if frame is not None:
            self._send(frame, now_ns)
        if frame is not None or not self.encoder.margin_rises_between_frames:
            self._tx_margin.changed()
        self._tx_margin.observe(self._tx_margin_now_j)
        self.ticks += 1
        sent: Sequence[tuple[Datagram, bytes]] = ()  # most ticks send nothing: no new list
        if self._sent:  # a skip's frames first, then this tick's
            sent, self._sent = self._sent, []
        return TickResult(wave_in, wave_out, sent, result is not None)

    def skip(self, ticks: int, now_ns: int) -> None:
        """Skip ``ticks`` ticks the loop had no time for (the overload policy,
        :mod:`hapnet.core.pacing`), keeping the sample timeline on both paths.

        Outgoing: what the path sends for a skipped tick is encoded for the skipped samples
        (:meth:`~hapnet.core.paths.CodecPath.skipped`), so the peer's frames stay on their
        sample times and its jitter buffer sees no drift. On a wave path that is a zero wave,
        not the last wave held: the device produced nothing for these samples, and a held wave
        would claim ``n·Ts·u²`` of input energy that no port supplied (the first version did);
        a zero wave carries none, so the channel stays passive against what the device really
        put in. The frames this completes are sent now. Incoming: the next tick plays its own
        sample; the decoder seeks past the skipped ones. The device does not step (its time
        pauses).
        """
        if ticks <= 0:
            return
        self._start_clock(now_ns)
        frames = self.encoder.run(self.tx_codec.skipped(self._last_out, ticks))
        if ticks * self.config.tick_ns > self.watchdog.limit_ns and frames:
            # A stall longer than the watchdog: the peer's playout of all but the newest is past
            # (and on a capped link a burst of them would take seconds to drain). The encoder
            # took every sample, so its timeline and ledger stay exact; only the newest is sent.
            self.stall_frames_dropped += len(frames) - 1
            frames = frames[-1:]
        for frame in frames:
            self._send(frame, now_ns)  # the next tick reports these with its own
        if frames:
            self._tx_margin.changed()
        self.ticks += ticks
        self.skipped_ticks += ticks

    def overrun(self, late_ns: int, caught_up: int, skipped: int) -> None:
        """The shell woke ``late_ns`` after a deadline with more than one tick due: counted, and
        a ``TickOverrun`` event."""
        self.overruns += 1
        self.caught_up_ticks += caught_up
        self._events.append(events.TickOverrun(self.ticks, late_ns, caught_up, skipped))

    def start_clock(self, t0_ns: int) -> None:
        """Anchor local tick 0 at ``t0_ns`` (the shell passes its first tick's deadline, so a
        late first tick does not shift every later one); no-op once anchored."""
        self._start_clock(t0_ns)

    # --- the margins (hapnet.core.margins: taken only at the ticks where they can fall) -------

    def _tx_margin_now_j(self) -> list[float]:
        encoder = self.encoder
        pairs = zip(encoder.energy_in_j, encoder.energy_out_j, strict=True)
        return [e_in - e_out for e_in, e_out in pairs]

    def _rx_available_j(self) -> list[float]:
        return self.decoder.ledger.available_j

    @property
    def tx_lowest_margin_j(self) -> list[float]:
        """The lowest ``E_in − E_out`` of the outgoing path after any tick (``inf`` before
        the first)."""
        return list(self._tx_margin.lowest)

    @property
    def tx_min_margin_j(self) -> list[float]:
        """:attr:`tx_lowest_margin_j` with tick 0's zero (``E_in = E_out = 0``) counted, as
        ``hapnet replay`` counts it: 0 for a passive encoder, below only if it was not."""
        return [min(0.0, low) for low in self._tx_margin.lowest]

    @property
    def rx_min_margin_j(self) -> list[float]:
        """The lowest energy the incoming ledger held after any tick that played (``inf``
        before playout)."""
        return self._rx_margin.lowest(self._rx_available_j)

    def _start_clock(self, now_ns: int) -> None:
        """Local tick 0 is nominally at the first event (a tick or a datagram)."""
        if self.t0_ns is None:
            self.t0_ns = now_ns
            self.jitter.start_clock(now_ns)

    def _watchdog(self, now_ns: int) -> None:
        change = self.watchdog.check(now_ns)
        if change == 0:
            self._events.append(events.WatchdogCleared(self.ticks))
        elif change is not None:
            if self.link.peer_closed:
                self.expected_trips += 1  # the peer said it was stopping
            self._events.append(events.WatchdogTripped(self.ticks, change))

    def _check_link(self, now_ns: int) -> None:
        change = self.link.check(now_ns)
        if change is not None:
            self._events.append(
                events.LinkChanged(self.ticks, str(change.state), change.peer_safe, change.reason)
            )

    # --- state, for readers (a recorder, the simulator): read through these, not the parts ------

    @property
    def tx_energy_in_j(self) -> FloatArray:
        """``E_in`` of the outgoing path: the energy the device put into the encoder."""
        return np.array(self.encoder.energy_in_j)

    @property
    def tx_energy_out_j(self) -> FloatArray:
        """The encoder's mirror of the peer decoder's output energy."""
        return np.array(self.encoder.energy_out_j)

    @property
    def tx_samples(self) -> int:
        """Samples the current session's encoder has taken."""
        return self.encoder.samples_in

    @property
    def rx_energy_out_j(self) -> FloatArray:
        """``E_out`` of the incoming path: what the ledger let the decoder play (its debit)."""
        return np.array(self.decoder.ledger.debit_j)

    @property
    def rx_credit_j(self) -> FloatArray:
        """The peer's energy claims the ledger has accepted (never above its true ``E_in``)."""
        return np.array(self.decoder.ledger.credit_j)

    @property
    def rx_decoder_stats(self) -> DecoderStats:
        """The incoming path's decoder counters (held, enforced, late frames)."""
        return self.decoder.stats

    @property
    def rx_frames_buffered(self) -> int:
        """Frames the jitter buffer holds."""
        return self.decoder.frames_buffered

    @property
    def playout_offset_ticks(self) -> int | None:
        """The incoming path's playout offset; None before playout has started."""
        return self.jitter.offset_ticks

    @property
    def safe(self) -> bool:
        """Whether the device is in its safe state: the watchdog's (nothing heard), or held by
        the link (the peer hears nothing of this side, or its device is safe)."""
        return self.watchdog.safe or self.link.hold_safe

    @property
    def link_state(self) -> Link:
        """The link as this side knows it (:mod:`hapnet.core.linkstate`)."""
        return self.link.state

    @property
    def watchdog_trips(self) -> int:
        """Times the watchdog went from live to safe."""
        return self.watchdog.trips

    def _flags(self, now_ns: int) -> int:
        """What this side's DATA says of it (its own state only: :mod:`hapnet.core.linkstate`)."""
        own_safe = self.watchdog.safe or self.device_safe
        return self.link.own_flags(now_ns, own_safe)

    def _send(self, frame: Frame, now_ns: int, closing: bool = False) -> None:
        hold = now_ns - self._peer_echo_at_ns if self._peer_echo_ns else 0
        flags = self._flags(now_ns) | (LinkFlags.CLOSING if closing else 0)
        sealed = self.session.seal(
            self.spec.wire_id, self.config.k, frame, now_ns, self._peer_echo_ns, hold, flags
        )
        if sealed is None:
            self.unsent += 1
            return
        datagram, data, peer = sealed
        self._last_frame = frame
        self.tx.datagrams += 1
        self.tx.bytes_wire += len(data) + UDP_IP_HEADER_BYTES
        self._outbox.append((data, peer))
        self._sent.append((datagram, data))

    def close(self, now_ns: int) -> None:
        """This side stops: its last frame once more, marked ``CLOSING``, so the peer knows the
        silence that follows is a stop and not a fault (PROTOCOL.md §Link state). Once."""
        if self._closed:
            return
        self._closed = True
        if self._last_frame is not None:
            self._send(self._last_frame, now_ns, closing=True)

    def take_sent(self) -> Sequence[tuple[Datagram, bytes]]:
        """DATA datagrams sealed since the last tick and not yet reported (:meth:`close`'s
        goodbye), for the log."""
        sent, self._sent = self._sent, []
        return sent

    # --- outputs -----------------------------------------------------------------------------

    def datagrams_to_send(self) -> list[tuple[bytes, Address]]:
        """Datagrams produced since the last call, in order, each with its destination."""
        out, self._outbox = self._outbox, []
        return out

    def next_event(self) -> events.Event | None:
        """The oldest unread event, or None."""
        return self._events.popleft() if self._events else None

    @property
    def lost(self) -> int:
        """Datagrams the peer sent this session (by sequence range) that never arrived."""
        return self.receipts.lost

    def summary(self) -> DaemonSummary:
        """Counters for the daemon's exit summary (:func:`hapnet.endpoint_summary.summarize`;
        the shell adds tick lateness, the socket, real time and the log)."""
        return summarize(self)

    def link_summary(self) -> LinkSummary:
        """Whether data flowed both ways, and what the link did (:mod:`hapnet.core.linkstate`)."""
        return summarize_link(self)
