"""The pure recorder: every datagram once, energies that add up, schemas that hold (no I/O)."""

from __future__ import annotations

import types
from collections import Counter
from typing import Any

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapnet.core import events
from hapnet.core.energy import accumulate_energy
from hapnet.record.schema import SCHEMAS, config_schema
from hapnet.record.topics import FULL_REJECTIONS_PER_S, Recorder, config_message, describe
from hapnet.sim.faithful import MS, make_pair
from hapnet.sim.link import LinkConfig
from hapnet.status import ReceiveStatus
from hapnet.wire import MessageType
from tests.record.logged import CLOCK_OFFSET_NS, Side, column, decoded, run_logged


def _walk(node: Any) -> list[dict[str, Any]]:
    if isinstance(node, dict):
        return [node, *(n for value in node.values() for n in _walk(value))]
    if isinstance(node, list):
        return [n for value in node for n in _walk(value)]
    return []


@pytest.mark.parametrize("topic", list(SCHEMAS))
def test_schemas_are_foxglove_plottable(topic: str) -> None:
    schema = SCHEMAS[topic]
    jsonschema.Draft7Validator.check_schema(schema)
    assert schema["type"] == "object" and set(schema["required"]) == set(schema["properties"])
    for node in _walk(schema):
        assert not {"anyOf", "oneOf", "allOf"} & set(node), "no union types"
        if "type" in node:
            assert isinstance(node["type"], str) and node["type"] != "null", node


def test_config_message_has_no_nulls_and_its_schema_follows_the_values() -> None:
    message = config_message({"peer": None, "k": 10, "b": 40.0, "codec": "eds", "flag": True})
    assert message["peer"] == ""
    schema = config_schema(message)
    jsonschema.validate(message, schema)
    assert schema["properties"]["k"] == {"type": "integer"}
    assert schema["properties"]["flag"] == {"type": "boolean"}


VALIDATORS = {topic: jsonschema.Draft7Validator(schema) for topic, schema in SCHEMAS.items()}


def _validate(side: Side) -> None:
    for topic, _, message in side.records:
        if topic != "/hapnet/config":
            VALIDATORS[topic].validate(message)


def test_every_record_matches_its_schema_on_a_lossy_jittery_link() -> None:
    link = LinkConfig(delay_ns=3 * MS, jitter_ns=4 * MS, loss=0.05, duplicate=0.02, reorder=0.02)
    op, to = run_logged(make_pair("eds", 10, link, seed=3), 1500)
    for side in (op, to):
        _validate(side)
        statuses = Counter(m["status"] for m in side.topic("/hapnet/rx"))
        assert statuses["ok"] > 0
    assert sum(len(s.topic("/hapnet/events")) for s in (op, to)) > 0


def _logged_in_full_or_counted(side: Side) -> None:
    """Every datagram is in ``/hapnet/rx`` (in order) or counted in ``/hapnet/rx_counted``;
    rejections in full: at most ``FULL_REJECTIONS_PER_S`` of a status in any second."""
    rx = side.topic("/hapnet/rx")
    counted: Counter[str] = Counter()
    for m in side.topic("/hapnet/rx_counted"):
        counted.update(m["statuses"])
    assert Counter(m["status"] for m in rx) + counted == side.endpoint.statuses
    received = iter(side.received)
    assert all((decoded(m), m["status"]) in received for m in rx), "a subsequence, in order"
    full = Counter(
        ((t - CLOCK_OFFSET_NS) // 1_000_000_000, m["status"])  # the recorder's own clock
        for t, m in zip(side.times("/hapnet/rx"), rx, strict=True)
        if not ReceiveStatus(m["status"]).accepted
    )
    assert all(n <= FULL_REJECTIONS_PER_S for n in full.values())


def test_a_flood_is_logged_as_its_first_datagrams_in_full_and_counts() -> None:
    garbage = [b"\xff" + bytes([n % 256]) * 40 for n in range(500)]  # no hapnet version
    _, to = run_logged(
        make_pair("eds", 10, seed=2), 1200, inject=lambda n: garbage if n in (100, 1100) else []
    )
    _logged_in_full_or_counted(to)
    malformed = [m for m in to.topic("/hapnet/rx") if m["status"] == "malformed"]
    assert len(malformed) == 2 * FULL_REJECTIONS_PER_S  # two seconds, the first 10 of each
    assert to.endpoint.statuses["malformed"] == 1000
    assert sum(m["statuses"].get("malformed", 0) for m in to.topic("/hapnet/rx_counted")) == 980
    rejected_events = [m for m in to.topic("/hapnet/events") if m["kind"] == "DatagramRejected"]
    assert len(rejected_events) == 2 * FULL_REJECTIONS_PER_S


def test_every_datagram_appears_exactly_once_per_side() -> None:
    link = LinkConfig(delay_ns=2 * MS, loss=0.1, duplicate=0.05)
    op, to = run_logged(make_pair("ids", 5, link, seed=1), 2000)
    for side in (op, to):
        tx, handshakes = side.topic("/hapnet/tx"), side.topic("/hapnet/handshake")
        data_sent = [d for d in side.sent if d[1] == MessageType.DATA]
        assert [decoded(m) for m in tx] == data_sent
        assert [decoded(m) for m in handshakes] == [d for d in side.sent if d not in data_sent]
        kinds = {m["kind"] for m in handshakes}
        assert kinds == ({"HELLO"} if side is op else {"RESPONSE"}) and handshakes
        assert [m["seq"] for m in tx] == list(range(len(tx)))
        start = side.endpoint.first_session_tick
        assert len(tx) == side.endpoint.tx.datagrams == (2000 - start) // 5
        rx = side.topic("/hapnet/rx")
        _logged_in_full_or_counted(side)
        accepted = [(d, s) for d, s in side.received if ReceiveStatus(s).accepted]
        assert [(decoded(m), m["status"]) for m in rx if ReceiveStatus(m["status"]).accepted] == (
            accepted
        ), "every accepted datagram logged in full, in order"
    # the sent bytes of one side are what the other side logged as received (the link's losses
    # and duplicates aside): nothing altered on the way into the log
    assert {decoded(m) for m in to.topic("/hapnet/rx")} <= set(op.sent)


def test_log_times_are_the_tick_times_on_the_epoch() -> None:
    op, _ = run_logged(make_pair(), 1200)
    ticks = [m["tick"] for m in op.topic("/hapnet/energy")]
    assert ticks == list(range(1200))
    assert op.times("/hapnet/energy") == [CLOCK_OFFSET_NS + n * MS for n in range(1200)]
    assert [m["tick"] for m in op.topic("/hapnet/stats")] == [999]


@pytest.mark.parametrize("wave_filter_hz", [0.0, 100.0])
def test_energies_recomputed_from_the_signals_match_the_energy_topic(
    wave_filter_hz: float,
) -> None:
    """Without the wave filter the logged received wave is the decoder's output, whose energy is
    the ledger's debit; with it, the wave played is the filter's output, and the ledger's debit
    bounds its energy at every prefix (the filter is passive)."""
    pair = make_pair("eds", 10, LinkConfig(delay_ns=4 * MS), seed=2, wave_filter_hz=wave_filter_hz)
    op, to = run_logged(pair, 3000)
    for side in (op, to):
        signals, energy = side.topic("/hapnet/signals"), side.topic("/hapnet/energy")
        wave_out = column(signals, "wave_out")
        wave_in = column(signals, "wave_in")
        enc_in = accumulate_energy(np.zeros(1), wave_out, 1e-3)
        played = accumulate_energy(np.zeros(1), wave_in, 1e-3)
        debit = column(energy, "dec_out_j")
        np.testing.assert_allclose(enc_in, column(energy, "enc_in_j"), rtol=1e-12, atol=1e-15)
        if wave_filter_hz == 0.0:
            np.testing.assert_allclose(played, debit, rtol=1e-12, atol=1e-15)
        else:
            assert np.all(played <= debit * (1 + 1e-12) + 1e-15)
            assert np.any(played < debit * 0.999), "the filter took some energy out"
        assert enc_in[-1, 0] > 0.1 and played[-1, 0] > 0.1


def test_playout_tick_is_first_sample_plus_the_offset() -> None:
    op, _ = run_logged(make_pair("eds", 10, LinkConfig(delay_ns=3 * MS, jitter_ns=2 * MS)), 1500)
    offsets = [
        m["playout_offset_ticks"] for m in op.topic("/hapnet/energy") if m["playout_started"]
    ]
    played = [m for m in op.topic("/hapnet/rx") if m["status"] == "ok"]
    assert played
    for m in played:
        if m["playout_tick"] < 0:
            continue  # arrived before playout started
        offset = m["playout_tick"] - m["first_sample"]
        assert offset in set(offsets)


@settings(max_examples=25, deadline=None)
@given(
    loss=st.floats(0, 0.5),
    jitter_ms=st.integers(0, 20),
    garbage=st.lists(st.binary(max_size=120), max_size=30),
    seed=st.integers(0, 2**16),
)
def test_logged_ledger_is_never_negative(
    loss: float, jitter_ms: int, garbage: list[bytes], seed: int
) -> None:
    link = LinkConfig(delay_ns=2 * MS, jitter_ns=jitter_ms * MS, loss=loss, reorder=0.05)
    pair = make_pair("eds", 10, link, seed=seed)
    op, to = run_logged(pair, 800, inject=lambda n: garbage if n == 300 else [])
    for side in (op, to):
        for m in side.topic("/hapnet/energy"):
            assert all(c - d >= 0 for c, d in zip(m["dec_credit_j"], m["dec_out_j"], strict=True))
            assert all(i - o >= 0 for i, o in zip(m["enc_in_j"], m["enc_out_j"], strict=True))
    rejected = [m for m in to.topic("/hapnet/rx") if m["status"] in ("malformed", "bad_auth")]
    _logged_in_full_or_counted(to)
    for m in rejected:
        assert m["seq"] == -1 or m["status"] == "malformed"
        assert m["playout_tick"] == -1


@pytest.mark.parametrize(
    "event",
    [
        events.DatagramRejected(1, "bad_auth", "tag mismatch"),
        events.FrameLate(2, 30),
        events.ClockSlipped(3, 1, 7),
        events.ClockSlipped(3, -1, 5),
        events.WatchdogTripped(4, 251_000_000),
        events.WatchdogCleared(5),
        events.PeerRestarted(6, 1, 2),
        events.PassivityEnforced(7, 1),
        events.PlayoutStarted(8, 6),
    ],
)
def test_every_event_has_a_reason(event: events.Event) -> None:
    reason = describe(event)
    assert reason and reason != type(event).__name__


def test_the_encoder_input_has_a_zero_wave_at_each_skipped_tick() -> None:
    from hapnet.record.reader import LogData
    from hapnet.record.recode import encoder_input

    log = LogData("skips.mcap", 0)
    for tick, wave in ((0, 1.0), (1, 2.0), (5, 3.0), (6, -1.0)):  # ticks 2-4 were skipped
        log.signals.add(tick, {"tick": tick, "wave_out": [wave, -wave]}, ("tick", "wave_out"))
    x = encoder_input(log)
    expected = [[1, -1], [2, -2], [0, 0], [0, 0], [0, 0], [3, -3], [-1, 1]]
    np.testing.assert_array_equal(x, np.array(expected, dtype=float))


def test_ticks_skipped_at_the_very_end_still_count_in_the_report() -> None:
    """A skip is the last thing a run did: no energy record follows it, but its event says how
    many ticks the run had counted, so the report's count is the live one."""
    from hapnet.record.reader import LogData, _dispatch
    from hapnet.record.report import side_report
    from tests.record.logged import _drain

    pair = make_pair("eds", 10)
    op, _ = run_logged(pair, 200)
    op.endpoint.overrun(5 * MS, 0, 3)
    op.endpoint.skip(3, 200 * MS)
    _drain(op, 200 * MS)
    assert op.endpoint.ticks == 203
    log = LogData("end.mcap", 0)
    for topic, time_ns, message in op.records:
        if topic in SCHEMAS:
            jsonschema.validate(message, SCHEMAS[topic])
        _dispatch(log, topic, time_ns, message)
    c = pair.op.config
    log.config.update(fs_hz=c.fs_hz, dof=c.dof, codec=c.codec, k=c.k)
    assert int(log.energy.array("tick")[-1]) + 1 == 200
    assert side_report(log).ticks == 203


def test_cookie_replies_past_the_first_of_a_second_are_not_copied() -> None:
    """A flood answered with cookies is recorded by its HELLOs' ``cookie`` count, not copied
    reply by reply; every other handshake message sent is."""
    cookie = (bytes([3, MessageType.COOKIE]) + bytes(48), ("192.0.2.1", 5))
    hello = (bytes([3, MessageType.HELLO]) + bytes(100), ("192.0.2.2", 6))
    sent = [cookie] * 50 + [hello]
    stub = types.SimpleNamespace(take_handshakes_sent=lambda: sent)
    recorder = Recorder(stub, 0)  # type: ignore[arg-type]
    kinds = Counter(m["kind"] for _, _, m in recorder.handshakes(10**9))
    assert kinds == {"COOKIE": FULL_REJECTIONS_PER_S, "HELLO": 1}
    later = Counter(m["kind"] for _, _, m in recorder.handshakes(2 * 10**9))  # the next second
    assert later["COOKIE"] == FULL_REJECTIONS_PER_S
