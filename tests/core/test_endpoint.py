"""Pure endpoint pairs over the simulated link: passivity, fixed rate, constant delay, bad input."""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest
from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305
from hypothesis import example, given, settings
from hypothesis import strategies as st

from hapnet.core import events
from hapnet.core.codecs import Frame
from hapnet.endpoint import Endpoint, EndpointConfig
from hapnet.errors import ConfigError
from hapnet.results import to_json
from hapnet.sim.faithful import KEY, MS, OP_ADDR, TO_ADDR, Pair, entropy, make_pair, run_pair
from hapnet.sim.link import LinkConfig
from hapnet.wire import Datagram, peek, seal
from tests.wire.test_packet import GOLDEN_V1

MARGIN_MS = 5.0


def assert_passive(pair: Pair) -> None:
    assert np.all(np.array(pair.command_margin) >= 0), "command path"
    assert np.all(np.array(pair.reflection_margin) >= 0), "reflection path"


def send_ticks(sent_after_tick: list[int]) -> list[int]:
    """The ticks at which a side sent a datagram (at most one per tick)."""
    steps = np.diff([0, *sent_after_tick])
    assert set(steps.tolist()) <= {0, 1}, "never two datagrams in one tick"
    return [int(n) for n in np.flatnonzero(steps)]


def assert_fixed_rate(pair: Pair, k: int) -> None:
    """Once a session runs, exactly one datagram every k ticks, on both paths."""
    for ep, sent in ((pair.op, pair.op_sent_after_tick), (pair.to, pair.to_sent_after_tick)):
        ticks = send_ticks(sent)
        assert ticks, ep.config.role
        assert ep.sessions == 1, "no re-handshake on these links"
        assert set(np.diff(ticks).tolist()) <= {k}, ep.config.role


links = st.builds(
    LinkConfig,
    delay_ns=st.integers(0, 20 * MS),
    jitter_ns=st.integers(0, round(2 * MARGIN_MS * MS)),
    loss=st.sampled_from([0.0, 0.05, 0.15, 0.3]),
    duplicate=st.sampled_from([0.0, 0.1]),
    reorder=st.sampled_from([0.0, 0.1]),
    fifo=st.booleans(),
)


@pytest.mark.parametrize(("codec", "k"), [("raw", 1), ("ids", 10), ("eds", 10), ("eds", 4)])
@settings(max_examples=12)
@given(link=links, seed=st.integers(0, 1000))
def test_passive_and_fixed_rate_over_any_network(
    codec: str, k: int, link: LinkConfig, seed: int
) -> None:
    # 12 examples × 4 codecs of 2 s each: loss 0-30 %, jitter to twice the margin, duplicates
    # and reordering are each drawn often enough, and every tick of every run is checked.
    pair = run_pair(make_pair(codec, k, link, seed, env="rigid"), 2000)
    assert_passive(pair)
    assert_fixed_rate(pair, k)
    assert max(pair.hsi.force_n) < 100


@pytest.mark.parametrize("jitter_ms", [0.0, 2.0, 4.9])
@pytest.mark.parametrize(("codec", "k"), [("raw", 1), ("eds", 10)])
def test_constant_playout_offset_while_jitter_is_under_the_margin(
    codec: str, k: int, jitter_ms: float
) -> None:
    link = LinkConfig(delay_ns=10 * MS, jitter_ns=round(jitter_ms * MS))
    pair = make_pair(codec, k, link, margin_ms=MARGIN_MS)
    offsets = []
    for _ in range(20):
        run_pair(pair, 200, start_tick=len(pair.op_wave_in))
        offsets.append((pair.op.jitter.offset_ticks, pair.to.jitter.offset_ticks))
    anchored = [o for o in offsets if None not in o]
    assert len(anchored) >= 18 and len(set(anchored)) == 1, "the playout offset never moves"
    assert pair.op.statuses["late"] == pair.to.statuses["late"] == 0
    assert pair.op.slips == pair.to.slips == 0
    assert_passive(pair)


def test_reordering_is_counted_and_in_order_delivery_is_not() -> None:
    shuffled = run_pair(
        make_pair("raw", 1, LinkConfig(delay_ns=2 * MS, reorder=0.1, reorder_ns=3 * MS)), 2000
    )
    in_order = run_pair(make_pair("raw", 1, LinkConfig(delay_ns=2 * MS)), 2000)
    assert shuffled.op.reordered > 50 and shuffled.to.reordered > 50
    assert in_order.op.reordered == in_order.to.reordered == 0
    assert shuffled.op.summary().rx.reordered == shuffled.op.reordered
    assert_passive(shuffled)


def test_jitter_beyond_the_margin_makes_late_frames_that_the_ledger_covers() -> None:
    pair = run_pair(
        make_pair("eds", 10, LinkConfig(delay_ns=5 * MS, jitter_ns=20 * MS, fifo=False)), 4000
    )
    assert pair.op.statuses["late"] > 0
    assert_passive(pair)


def _clean_and_tampered(
    tamper_factory: Callable[[], Callable[[int, Pair], None]],
) -> tuple[Pair, Pair]:
    clean = run_pair(make_pair("eds", 10, seed=3), 1500)
    tampered = run_pair(make_pair("eds", 10, seed=3), 1500, tamper=tamper_factory())
    return clean, tampered


def test_garbage_of_every_kind_is_dropped_counted_and_changes_nothing() -> None:
    other_key = ChaCha20Poly1305(bytes(32))

    def factory() -> Callable[[int, Pair], None]:
        captured: list[bytes] = []

        def tamper(n: int, pair: Pair) -> None:
            if n >= 300 and not captured and pair.op_link._in_flight:
                captured.append(pair.op_link._in_flight[0][2])
            if n < 400 or n % 10:
                return
            now = n * MS
            good = captured[0]
            current = pair.to.session.current
            assert current is not None
            header = peek(good)
            fresh = pair.op.session.current.replay.highest + 1 + n  # type: ignore[union-attr]
            to_sent = pair.to_last.sent if pair.to_last is not None else ()
            op_sent = pair.op_last.sent if pair.op_last is not None else ()
            frame = to_sent[0][0].frame if to_sent else None
            template = Datagram(header.index, fresh, 2, 10, frame or _frame(), n, 0, 0)
            t = template.frame
            nan_frame = Frame(t.first_sample, np.array([[np.nan]]), t.energy_in_j, t.modes)
            sealed = seal(template, current.send)
            own = (
                op_sent[0][1]
                if op_sent
                else seal(
                    template._replace(seq=fresh + 1),
                    pair.op.session.current.send,  # type: ignore[union-attr]
                )
            )
            bad = [
                b"",
                b"\x00" * 5,
                b"garbage" * 10,
                sealed[:-1],  # truncated
                sealed[:-16] + bytes(16),  # zero tag
                seal(template, other_key),  # another key
                own,  # reflected: our own datagram, sealed for the other direction
                b"\x91" * 2000,  # oversized
                good,  # replayed
                sealed[:2] + b"\xde\xad\xbe\xef" + sealed[6:],  # no such session
                GOLDEN_V1,  # an old-version datagram
            ]
            with contextlib.suppress(ValueError):
                bad.append(seal(template._replace(frame=nan_frame), current.send))
            for data in bad:
                pair.op.receive_datagram(data, now, TO_ADDR)

        return tamper

    clean, tampered = _clean_and_tampered(factory)
    assert np.array_equal(np.array(clean.op_wave_in), np.array(tampered.op_wave_in))
    assert np.array_equal(np.array(clean.to_wave_in), np.array(tampered.to_wave_in))
    s = tampered.op.statuses
    rounds = len(range(400, 1500, 10))
    # Cheapest first: size and header (malformed, bad_version), session lookup, replay window,
    # then the AEAD (bad_auth), and only then the body (a sealed NaN is malformed).
    assert s["bad_auth"] == 4 * rounds
    assert s["malformed"] == 5 * rounds
    assert s["replayed"] == rounds
    assert s["unknown_session"] == rounds
    assert s["bad_version"] == rounds
    assert clean.op.statuses["ok"] == s["ok"]
    assert tampered.op.sessions == 1 and tampered.to.sessions == 1


def _frame() -> Frame:
    return Frame(0, np.zeros((1, 1)), np.zeros(1), np.zeros(1, dtype=np.uint8))


def test_restarted_peer_is_recognised_and_its_old_session_is_refused() -> None:
    pair = run_pair(make_pair("eds", 10), 1000)
    while pair.to_last is None or not pair.to_last.sent:
        run_pair(pair, 1, start_tick=len(pair.op_wave_in))
    captured = pair.to_last.sent[0][1]
    old = pair.to.datagrams_to_send() or []
    restart = len(pair.op_wave_in)
    pair.to = Endpoint(pair.to.config, KEY, entropy(99))
    run_pair(pair, 1500, start_tick=restart)
    kinds, established, receiving = [], [], []
    while (event := pair.op.next_event()) is not None:
        kinds.append(type(event).__name__)
        if isinstance(event, events.SessionEstablished):
            established.append(event.tick)
        if isinstance(event, events.SessionReceiving):
            receiving.append(event.tick)
    assert "PeerRestarted" in kinds
    assert pair.op.sessions == 2 and pair.to.sessions == 1
    assert captured is not None and not old
    credit = pair.op.rx_credit_j.copy()
    assert pair.op.receive_datagram(captured, 2600 * MS, TO_ADDR).status == "wrong_session"
    assert np.array_equal(pair.op.rx_credit_j, credit), "no stale credit"
    # Passivity is per session: each session's encoder and ledger start at zero, so the new
    # session's output is paid from the new session's credit. The pair's margin mixes the new
    # teleoperator's encoder with the operator's old-session decoder until the operator receives
    # the new session's first DATA (~watchdog time later), so it is checked within each session.
    assert len(established) == 2 and established[1] - restart < 400, "back within 0.4 s"
    assert len(receiving) == 2 and receiving[1] - restart < 400
    assert np.all(np.array(pair.command_margin) >= 0)
    assert np.all(np.array(pair.reflection_margin[:restart]) >= 0)
    assert np.all(np.array(pair.reflection_margin[receiving[1] + 1 :]) >= 0)


def test_watchdog_goes_safe_in_silence_and_resumes_without_a_burst() -> None:
    pair = run_pair(make_pair("eds", 10, env="rigid"), 3000, cut=lambda n: 1000 <= n < 1600)
    assert pair.op.watchdog_trips == 1 and pair.to.watchdog_trips == 1
    kinds = []
    while (event := pair.op.next_event()) is not None:
        kinds.append(type(event))
    assert events.WatchdogTripped in kinds and events.WatchdogCleared in kinds
    assert pair.op.safe is False
    wave = np.abs(np.array(pair.op_wave_in))
    before = wave[:1000].max()
    assert wave[1600:].max() <= max(before, np.abs(np.array(pair.to_wave_in)).max()) * 3
    assert_passive(pair)


def test_safe_state_displays_zero_force_and_commands_zero_velocity() -> None:
    pair = make_pair("eds", 10)
    forces, commands = [], []
    for n in range(300):  # no datagram ever arrives: both sides stay safe
        pair.op.tick(n * MS, pair.hsi)
        pair.to.tick(n * MS, pair.robot)
        forces.append(pair.hsi.force_n[0])
        commands.append(pair.robot.command_m_per_s[0])
    assert pair.op.safe and pair.to.safe
    assert forces == [0.0] * 300 and commands == [0.0] * 300


def test_clock_drift_is_corrected_by_single_sample_slips() -> None:
    pair = make_pair("eds", 10, LinkConfig(delay_ns=2 * MS))
    fast = MS - 200  # the teleoperator's clock runs 200 ppm fast
    op_n = to_n = 0
    while op_n < 30_000:
        # Global time; each host stamps events with its own clock (the teleoperator's runs fast,
        # so its local time is global × MS/fast and its ticks fall every `fast` global ns).
        op_t, to_t = op_n * MS, to_n * fast
        now = min(op_t, to_t)
        to_local = now * MS // fast
        for data in pair.to_link.deliver(now):
            pair.to.receive_datagram(data, to_local, OP_ADDR)
        for data in pair.op_link.deliver(now):
            pair.op.receive_datagram(data, now, TO_ADDR)
        if op_t <= to_t:
            pair.op.tick(op_t, pair.hsi)
            for data, _ in pair.op.datagrams_to_send():
                pair.to_link.send(op_t, data, len(data) + 28)
            op_n += 1
        else:
            pair.to.tick(to_n * MS, pair.robot)
            for data, _ in pair.to.datagrams_to_send():
                pair.op_link.send(to_t, data, len(data) + 28)
            to_n += 1

    # 30 s at 200 ppm is 6 ticks of drift. The reference is taken after an 8 s warm-up (1.6 ticks
    # in), and the smoothing, the 1.5-tick threshold and the confirming window keep the offset up
    # to ~3 ticks behind the drift: 2 slips each way by 30 s.
    def steps(endpoint: Endpoint) -> list[int]:
        out = []
        while (event := endpoint.next_event()) is not None:
            if isinstance(event, events.ClockSlipped):
                out.append(event.step)
        return out

    op_steps, to_steps = steps(pair.op), steps(pair.to)
    assert 2 <= len(op_steps) <= 5 and set(op_steps) == {-1}, "fast peer: skip samples"
    assert 2 <= len(to_steps) <= 5 and set(to_steps) == {+1}, "slow peer: repeat samples"
    assert np.all(pair.op.rx_credit_j - pair.op.rx_energy_out_j >= 0)
    assert np.all(pair.to.rx_credit_j - pair.to.rx_energy_out_j >= 0)


@pytest.mark.parametrize("distribution", ["uniform", "normal"])
def test_jitter_without_drift_never_slips(distribution: str) -> None:
    # 20 ms ± 5 ms, the namespace lab's profile: a window's lowest transit moves by more than a
    # tick between windows under normal jitter, which alone once caused slips.
    link = LinkConfig(delay_ns=15 * MS, jitter_ns=10 * MS, jitter_distribution=distribution)
    for seed in range(3 if distribution == "normal" else 1):
        pair = run_pair(make_pair("eds", 10, link, seed=seed, margin_ms=12.0), 16_000)
        assert pair.op.slips == pair.to.slips == 0, seed


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"k": 0}, "k"),
        ({"codec": "raw", "k": 5}, "k"),
        ({"dof": 0}, "dof"),
        ({"b_n_s_per_m": -1.0}, "b_n_s_per_m"),
        ({"margin_ms": -1.0}, "margin_ms"),
        ({"role": "pilot"}, "role"),
        ({"watchdog_ms": 0.0}, "watchdog_ms"),
    ],
)
def test_bad_endpoint_config_names_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{field} = "):
        EndpointConfig(**kwargs)  # type: ignore[arg-type]


def test_a_superseded_answer_is_neither_rejected_nor_an_event() -> None:
    pair = make_pair("eds", 10)
    op, to = pair.op, pair.to
    hellos = []
    for n in (0, 251):  # no answer yet: the operator sends a second HELLO after 250 ms
        op.tick(n * MS, pair.hsi)
        hellos += [data for data, _ in op.datagrams_to_send() if data[1] == 1]
    answers = []
    for hello in hellos:
        to.receive_datagram(hello, 252 * MS, OP_ADDR)
        answers += [data for data, _ in to.datagrams_to_send()]
    statuses = [op.receive_datagram(a, 253 * MS, TO_ADDR).status for a in answers]
    assert statuses == ["handshake", "superseded"]
    summary = to_json(op.summary())
    assert summary["reflection"]["rejected"] == 0
    kinds = []
    while (event := op.next_event()) is not None:
        kinds.append(type(event).__name__)
    assert "DatagramRejected" not in kinds and kinds.count("SessionEstablished") == 1


def _late_frames(transits_ns: np.ndarray, margin_ns: int) -> tuple[int, int | None]:
    """Frames every 10 ms with these transits through one jitter buffer: (late, offset)."""
    from hapnet.core.codecs import get_codec
    from hapnet.core.jitter import JitterBuffer

    spec = get_codec("eds")
    buffer = JitterBuffer(spec.make_decoder(10, (1,), 1e-3), MS, margin_ns)
    buffer.start_clock(0)
    frame = spec.make_encoder(10, (1,), 1e-3).push(np.zeros((10, 1)))[0].frame
    arrivals = sorted((n * 10 * MS + int(t), n) for n, t in enumerate(transits_ns))
    late, tick = 0, 0
    for at, n in arrivals:
        while tick * MS < at:
            buffer.play(tick)
            tick += 1
        moved = Frame(n * 10, frame.values, frame.energy_in_j, frame.modes)
        late += buffer.receive(moved, at, tick).name == "LATE"
    return late, buffer.offset_ticks


def _transits(jitter_ms: int, first: str) -> np.ndarray:
    """10 ms + U[0, jitter] ms, the first frame the slowest or the fastest of all."""
    rng = np.random.default_rng(3)
    transits = 10 * MS + rng.integers(0, jitter_ms * MS, 300)
    transits[:2] = (10 + jitter_ms) * MS, 10 * MS
    return transits if first == "slowest" else transits[[1, 0, *range(2, 300)]]


@pytest.mark.parametrize("first", ["slowest", "fastest"])
def test_jitter_within_the_margin_gives_no_late_frame_and_no_extra_delay(first: str) -> None:
    # The offset comes from the warm-up's lowest transit: 10 ms + the 5 ms margin whichever
    # frame comes first (the first-frame rule gave 20 ticks when the first was the slowest).
    assert _late_frames(_transits(5, first), 5 * MS) == (0, 15)


def test_jitter_beyond_the_margin_is_late_by_the_link_not_by_the_first_frame() -> None:
    # Jitter of twice the margin: the same offset and the same late frames (to the two swapped
    # ones) whichever came first. The first-frame rule gave 0 late with a slow first frame and
    # about half late with a fast one.
    slow, fast = (
        _late_frames(_transits(10, "slowest"), 5 * MS),
        _late_frames(_transits(10, "fastest"), 5 * MS),
    )
    assert slow[1] == fast[1] == 15
    assert abs(slow[0] - fast[0]) <= 1 and 100 < slow[0] < 200


def test_a_late_first_tick_does_not_shift_the_tick_clock() -> None:
    pair = make_pair("eds", 10)
    pair.op.start_clock(0)  # the shell passes its first deadline
    pair.op.tick(7 * MS, pair.hsi)  # the first tick ran 7 ms late (the case once seen at start)
    assert pair.op.t0_ns == 0 and pair.op.jitter._t0_ns == 0
    pair.op.start_clock(5 * MS)
    assert pair.op.t0_ns == 0, "anchored once"


def test_playout_started_is_reported_once_with_its_offset() -> None:
    pair = run_pair(make_pair("eds", 10), 1000)
    started = []
    while (event := pair.op.next_event()) is not None:
        if isinstance(event, events.PlayoutStarted):
            started.append(event)
    assert len(started) == 1 and started[0].offset_ticks == pair.op.jitter.offset_ticks


def test_only_the_refused_operator_fails() -> None:
    pair = make_pair("eds", 10)
    to = Endpoint(dataclasses.replace(pair.to.config, k=20), KEY, entropy(5))
    pair.op.tick(0, pair.hsi)
    for hello, _ in pair.op.datagrams_to_send():
        to.receive_datagram(hello, MS, OP_ADDR)
    for answer, _ in to.datagrams_to_send():
        pair.op.receive_datagram(answer, 2 * MS, TO_ADDR)
    assert pair.op.failure == "handshake refused: peer has k = 20; this side k = 10"
    assert to.failure is None and to.refusal == "peer has k = 10; this side k = 20"


def _stall_operator(pair: Pair, start: int, ticks: int, skip: bool) -> None:
    """The operator's loop stalls for ``ticks`` ticks from ``start`` (the teleoperator runs on);
    then it either skips them (the overload policy) or simply carries on one tick late each."""
    for n in range(start, start + ticks):
        now = n * MS
        for data in pair.to_link.deliver(now):
            pair.to.receive_datagram(data, now, OP_ADDR)
        pair.to.tick(now, pair.robot)
        for data, _ in pair.to.datagrams_to_send():
            pair.op_link.send(now, data, len(data) + 28)
    now = (start + ticks) * MS
    for data in pair.op_link.deliver(now):  # what waited in the socket during the stall
        pair.op.receive_datagram(data, now, TO_ADDR)
    if skip:
        pair.op.overrun(ticks * MS, 0, ticks)
        energy_before = pair.op.tx_energy_in_j.copy()
        pair.op.skip(ticks, now)
        # A zero wave: the skip claims no input energy the device did not supply.
        np.testing.assert_array_equal(pair.op.tx_energy_in_j, energy_before)
        assert pair.op.ticks == start + ticks
        for data, _ in pair.op.datagrams_to_send():
            pair.to_link.send(now, data, len(data) + 28)


@pytest.mark.parametrize("skip", [True, False])
def test_skipped_ticks_keep_the_sample_timeline(skip: bool) -> None:
    pair = run_pair(make_pair("eds", 10), 600)
    _stall_operator(pair, 600, 50, skip)
    if skip:
        run_pair(pair, 2000, start_tick=650)
    else:  # the operator is 50 ticks behind its own clock for good: run it with a lag
        for n in range(650, 2650):
            now = n * MS
            for data in pair.to_link.deliver(now):
                pair.to.receive_datagram(data, now, OP_ADDR)
            for data in pair.op_link.deliver(now):
                pair.op.receive_datagram(data, now, TO_ADDR)
            pair.op.tick(now, pair.hsi)
            pair.to.tick(now, pair.robot)
            for data, _ in pair.op.datagrams_to_send():
                pair.to_link.send(now, data, len(data) + 28)
            for data, _ in pair.to.datagrams_to_send():
                pair.op_link.send(now, data, len(data) + 28)
    late = pair.to.statuses["late"]
    if skip:
        # The frames the skip completed are late (sent 50 ms after their samples), nothing after.
        assert pair.op.ticks == pair.to.ticks == 2650
        assert pair.op.skipped_ticks == 50 and pair.op.overruns == 1
        assert late <= 50 // 10 + 1 and pair.to.slips == 0
        assert to_json(pair.op.summary())["overruns"] == {
            "count": 1, "caught_up_ticks": 0, "skipped_ticks": 50
        }  # fmt: skip
    else:
        # Without the skip the operator's samples run 50 ms behind the teleoperator's timeline:
        # every later frame is late (until the drift tracker slowly slipped, a tick per 4 s).
        assert pair.op.ticks == 2600 and late > 150
    assert min(min(m) for m in pair.command_margin) >= 0
    assert (pair.to.rx_credit_j - pair.to.rx_energy_out_j).min() >= 0


def test_a_new_session_of_a_known_peer_clock_plays_without_a_second_warm_up() -> None:
    # The teleoperator restarts (same host, same monotonic clock): the operator's receive state
    # for the new session anchors its playout from the last session's lowest transit, so force
    # display is back one frame after the new session's first DATA, not 200 ms later.
    pair = run_pair(make_pair("eds", 10), 1000)
    restart = len(pair.op_wave_in)
    pair.to = Endpoint(pair.to.config, KEY, entropy(99))
    run_pair(pair, 1500, start_tick=restart)
    started, receiving = [], []
    while (event := pair.op.next_event()) is not None:
        if isinstance(event, events.PlayoutStarted):
            started.append(event.tick)
        if isinstance(event, events.SessionReceiving):
            receiving.append(event.tick)
    assert pair.op.sessions == 2 and pair.op.resumed_sessions == 1
    assert len(started) == 2 and len(receiving) == 2
    assert started[1] - receiving[1] <= 1, (started, receiving)
    assert pair.to.resumed_sessions == 0, "a fresh process knows no clock: it warms up"
    assert np.all(np.array(pair.reflection_margin[receiving[1] + 1 :]) >= 0)


@pytest.mark.parametrize(
    ("excess_ms", "resumed"),
    [
        (0.0, True),
        (49.0, True),
        (-0.5, True),
        (51.0, False),
        (-2.0, False),
        (3.6e6, False),
    ],
)
def test_only_a_plausible_transit_resumes_the_anchor(excess_ms: float, resumed: bool) -> None:
    # A first frame seconds (another host's clock) or milliseconds faster (another path) than
    # the last session's fastest: not the same clock pair, so the warm-up measures it afresh.
    endpoint = make_pair("eds", 10).op
    endpoint._resume(round(excess_ms * 1e6))
    assert endpoint.resumed_sessions == int(resumed)


@settings(max_examples=12, deadline=None)
@given(st.lists(st.tuples(st.integers(300, 800), st.integers(0, 900)), min_size=1, max_size=3))
def test_every_new_session_follows_a_stall_the_operators_watchdog_saw(
    stalls: list[tuple[int, int]],
) -> None:
    # Both sides' loops stall together (one servo callback steps both, a busy machine), the
    # rule tests/devices' servo test relies on: past the 250 ms silence the operator may open a
    # new session, its watchdog saw each such silence, and the teleoperator keys only
    # sessions the operator opened; a shorter stall changes nothing.
    pair = make_pair("eds", 10)
    tick = 0
    for run_ticks, stall_ms in stalls:
        run_pair(pair, run_ticks, start_tick=tick)
        tick += run_ticks + stall_ms  # time jumps: neither side ran, datagrams waited
    run_pair(pair, 600, start_tick=tick)
    op, to = pair.op, pair.to
    assert 1 <= to.sessions <= op.sessions <= 1 + op.watchdog_trips, (stalls, op.sessions)
    if max(stall_ms for _, stall_ms in stalls) < 200:
        assert op.sessions == 1


def test_a_stall_past_the_silence_is_re_keyed_and_the_watchdog_counts_it() -> None:
    # The case the property above bounds, made to happen (a longer stall need not re-key: an
    # answer that arrives once the session is alive again is superseded).
    pair = run_pair(make_pair("eds", 10), 1000)
    run_pair(pair, 1600, start_tick=1000 + 600)
    assert pair.op.sessions == pair.to.sessions == 2 and pair.op.watchdog_trips == 1


@settings(max_examples=20, deadline=None)
@example(codec_k=("ids", 10), link=LinkConfig(), seed=0, skip_at=505, stall_ms=0)
@given(
    codec_k=st.sampled_from([("raw", 1), ("ids", 10), ("eds", 10), ("eds", 4), ("edsev", 10)]),
    link=links,
    seed=st.integers(0, 1000),
    skip_at=st.one_of(st.none(), st.integers(100, 900)),
    stall_ms=st.sampled_from([0, 400]),
)
def test_the_margins_are_the_lowest_over_every_tick(
    codec_k: tuple[str, int], link: LinkConfig, seed: int, skip_at: int | None, stall_ms: int
) -> None:
    """The endpoint takes its margins only where they can fall (at frames going out, before
    claims coming in); both must equal the minimum taken after every tick, to the bit, through
    loss, reordering, a skip's frames and a stall's new sessions. The outgoing one is compared
    after every tick; the incoming one at the end only (reading it takes it)."""
    codec, k = codec_k
    pair = make_pair(codec, k, link, seed)
    lowest = {"operator": ([math.inf], [math.inf]), "teleoperator": ([math.inf], [math.inf])}

    def observe(n: int, pair: Pair) -> None:
        for ep, last in ((pair.op, pair.op_last), (pair.to, pair.to_last)):
            tx, rx = lowest[ep.config.role]
            e_in, e_out = ep.encoder.energy_in_j, ep.encoder.energy_out_j
            tx[:] = [min(low, i - o) for low, i, o in zip(tx, e_in, e_out, strict=True)]
            assert ep.tx_lowest_margin_j == tx, (n, ep.config.role)  # every prefix (reads only)
            if last is not None and last.playing:
                available = ep.decoder.ledger.available_j
                rx[:] = [min(low, a) for low, a in zip(rx, available, strict=True)]

    def skip(n: int, pair: Pair) -> None:
        if n == skip_at:
            pair.op.skip(7, n * MS)  # an overloaded operator: 7 ticks' frames of zero wave

    run_pair(pair, 1000, tamper=skip, on_tick=observe)
    run_pair(pair, 800, start_tick=1000 + stall_ms, on_tick=observe)  # time jumps: a stall
    for ep in (pair.op, pair.to):
        tx, rx = lowest[ep.config.role]
        assert ep.tx_lowest_margin_j == tx and ep.rx_min_margin_j == rx, ep.config.role
        assert ep.tx_min_margin_j == [min(0.0, v) for v in tx]
    assert math.isfinite(pair.op.rx_min_margin_j[0]), "playout ran: the margin was taken"
