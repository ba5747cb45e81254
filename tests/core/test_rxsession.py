"""One peer session's receive accounting (hapnet.core.rxsession), against its definitions."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from hapnet.core.rxsession import SessionReceipts


@given(st.lists(st.integers(0, 500), min_size=1, max_size=200, unique=True))
def test_loss_is_the_sequence_range_less_what_arrived_in_any_order(seqs: list[int]) -> None:
    receipts = SessionReceipts(1_000_000)
    newest_seen, reordered = -1, 0
    for seq in seqs:
        newest, late = receipts.take(seq)
        assert newest == (seq > newest_seen) and late == (seq < newest_seen)
        reordered += late
        newest_seen = max(newest_seen, seq)
    assert receipts.lost == max(seqs) - min(seqs) + 1 - len(seqs)
    assert reordered == sum(1 for i, s in enumerate(seqs) if s < max(seqs[: i + 1]))


def test_no_datagram_is_no_loss() -> None:
    assert SessionReceipts(1_000_000).lost == 0


@given(
    st.lists(
        st.tuples(st.integers(0, 10**6), st.integers(0, 10**7), st.integers(0, 10**7)),
        min_size=1,
        max_size=50,
    )
)
def test_delays_are_against_the_sessions_own_minima(
    frames: list[tuple[int, int, int]],
) -> None:
    tick_ns = 1_000_000
    receipts = SessionReceipts(tick_ns)
    leads: list[int] = []
    transits: list[int] = []
    for sample, send_offset_ns, travel_ns in frames:
        send_ns = sample * tick_ns + send_offset_ns
        sent_late, travelled = receipts.delays(send_ns, sample, send_ns + travel_ns)
        leads.append(send_offset_ns)
        transits.append(travel_ns)
        assert sent_late == send_offset_ns - min(leads) >= 0
        assert travelled == travel_ns - min(transits) >= 0
    assert receipts.min_transit_ns == min(transits)
