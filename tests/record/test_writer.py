"""The writer process's framing and MCAP output, the sink's bounded pipe, and truncated reads."""

from __future__ import annotations

import base64
import io
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from hapnet.record.framing import pack_frame, unpack_frames
from hapnet.record.reader import LogError, read_log
from hapnet.record.records import Record
from hapnet.record.recover import RecoverError, recover
from hapnet.record.sink import McapSink, unique_paths
from hapnet.record.writer import LogWriter
from hapnet.wire import MessageType

CONFIG: Record = (
    "/hapnet/config",
    1,
    {"role": "operator", "codec": "eds", "k": 10, "fs_hz": 1000.0, "dof": 1},
)

records_st = st.lists(
    st.tuples(
        st.sampled_from(["/hapnet/events", "/hapnet/log"]),
        st.integers(0, 2**63 - 1),
        st.dictionaries(
            st.text(max_size=8), st.integers(-(2**63), 2**63 - 1) | st.text(max_size=20), max_size=4
        ),
    ),
    max_size=6,
)


@settings(max_examples=60, deadline=None)
@given(batches=st.lists(records_st, max_size=8), cuts=st.lists(st.integers(0, 10_000)))
def test_frames_round_trip_however_the_pipe_splits_them(
    batches: list[list[Record]], cuts: list[int]
) -> None:
    stream = b"".join(pack_frame(b) for b in batches)
    buffer = bytearray()
    out: list[list[Record]] = []
    points = sorted({c % (len(stream) + 1) for c in cuts} | {len(stream)})
    start = 0
    for point in points:
        buffer += stream[start:point]
        start = point
        out += unpack_frames(buffer)
    assert [[tuple(r) for r in batch] for batch in out] == [
        [tuple(r) for r in batch] for batch in batches
    ]
    assert not buffer


def _events(n: int, start: int = 0) -> list[Record]:
    return [
        ("/hapnet/events", 10 + i, {"tick": i, "kind": "K", "reason": "r"}) for i in range(start, n)
    ]


def _write(path: Path, chunks: int, per_chunk: int = 50) -> None:
    with path.open("wb") as stream:
        writer = LogWriter(stream, CONFIG)
        for c in range(chunks):
            writer.write(_events((c + 1) * per_chunk, c * per_chunk))
            writer.flush()
        writer.finish()


def test_a_finished_log_is_chunked_compressed_indexed_and_valid(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    _write(path, 4)
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        # Each event also as a foxglove.Log (the Log panel), the config also as metadata.
        assert summary.statistics.message_count == 1 + 200 + 200
        assert summary.statistics.metadata_count == 1
        assert len(summary.chunk_indexes) == 4
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        assert all(c.message_index_length > 0 for c in summary.chunk_indexes)
        topics = {ch.topic for ch in summary.channels.values()}
        assert "/hapnet/energy" in topics and "/hapnet/config" in topics
        messages = list(reader.iter_messages(topics=["/hapnet/events"]))
        logs = list(reader.iter_messages(topics=["/hapnet/events/log"]))
        metadata = list(reader.iter_metadata())
    assert len(messages) == 200 and len(logs) == 200
    assert json.loads(messages[-1][2].data) == {"tick": 199, "kind": "K", "reason": "r"}
    assert logs[-1][0] is not None and logs[-1][0].name == "foxglove.Log"
    log = json.loads(logs[-1][2].data)
    assert log["message"] == "tick 199: K: r" and log["level"] == 2
    assert log["timestamp"] == {"sec": 0, "nsec": 209}
    assert (
        metadata[0].name == "hapnet.config" and metadata[0].metadata["codec"] == CONFIG[2]["codec"]
    )


def test_a_truncated_log_reads_up_to_its_last_complete_chunk(tmp_path: Path) -> None:
    full = tmp_path / "full.mcap"
    _write(full, 5)
    data = full.read_bytes()
    complete = read_log(full)
    assert complete.complete and not complete.warning and len(complete.events) == 250
    seen = set()
    for cut in range(len(data) // 3, len(data) - 1, max(1, len(data) // 40)):
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        log = read_log(part)
        assert not log.complete and "ends early" in log.warning
        assert log.events == complete.events[: len(log.events)], "a prefix, nothing invented"
        assert len(log.events) % 50 == 0, "whole chunks only"
        seen.add(len(log.events))
    assert len(seen) > 2


def test_not_a_log_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(b"not an mcap file at all")
    with pytest.raises(LogError, match="not a readable MCAP log"):
        read_log(path)
    other = tmp_path / "other.mcap"
    with other.open("wb") as stream:
        LogWriter(stream, ("/hapnet/config", 1, {"role": "operator"})).finish()
    with pytest.raises(LogError, match="lacks codec, k, dof, fs_hz"):
        read_log(other)


def test_unknown_topics_and_unserialisable_values_are_counted_not_fatal() -> None:
    writer = LogWriter(io.BytesIO(), CONFIG)
    writer.write([("/nope", 1, {}), ("/hapnet/events", 2, {"x": float("nan")}), *_events(2)])
    # The two good events and their foxglove.Log twins, and the config; a refused event has none.
    assert (writer.written, writer.errors) == (5, 2)


def _read_to_end(fd: int) -> bytes:
    """Everything written to a pipe until its write end closes (blocking)."""
    os.set_blocking(fd, True)
    chunks = []
    while chunk := os.read(fd, 1 << 16):
        chunks.append(chunk)
    return b"".join(chunks)


def _drain(fd: int) -> list[list[Record]]:
    buffer = bytearray()
    os.set_blocking(fd, False)
    while True:
        try:
            chunk = os.read(fd, 1 << 16)
        except BlockingIOError:
            break
        if not chunk:
            break
        buffer += chunk
    return unpack_frames(buffer)


def test_sink_never_blocks_and_counts_what_it_drops() -> None:
    read_fd, write_fd = os.pipe()
    sink = McapSink(write_fd, buffer_limit_bytes=20_000)
    batch = _events(20)
    offered = 2000  # far more than the pipe and the buffer hold while nobody reads
    results = [sink.put(batch) for _ in range(offered)]
    assert not all(results) and any(results)
    assert sink.accepted + sink.dropped == offered * len(batch)
    frames = _drain(read_fd)
    sink.put(batch)  # room again: the drop count goes out first
    sink.close()
    frames += _drain(read_fd)
    os.close(read_fd)
    data = [f for f in frames if f[0][0] != "/hapnet/log"]
    reports = [f[0][2] for f in frames if f[0][0] == "/hapnet/log"]
    assert sum(len(f) for f in data) == sink.accepted
    assert reports and reports[-1]["dropped"] == sink.dropped


def test_a_full_sink_drops_signals_and_keeps_events_in_their_reserved_room() -> None:
    read_fd, write_fd = os.pipe()
    sink = McapSink(write_fd, buffer_limit_bytes=400_000)  # 50,000 bytes for events
    signals: list[Record] = [("/hapnet/signals", 10 + i, {"x": [0.1] * 8}) for i in range(30)]
    offered = 400  # far more than the pipe and the buffer's open room hold while nobody reads
    for n in range(offered):
        sink.put([*signals, *_events(n + 1, start=n)])  # one event a batch, behind 30 signals
    assert sink.dropped > 0, "the open room filled: signals were dropped"
    read: list[bytes] = []
    reader = threading.Thread(target=lambda: read.append(_read_to_end(read_fd)))
    reader.start()  # the reader comes back: close hands over the rest
    sink.close()
    reader.join()
    os.close(read_fd)
    records = [r for f in unpack_frames(bytearray(read[0])) for r in f]
    events = [r for r in records if r[0] == "/hapnet/events"]
    assert [r[2]["tick"] for r in events] == list(range(offered)), "every event, in order"
    written = [r for r in records if r[0] != "/hapnet/log"]
    assert len(written) == sink.accepted
    assert sink.accepted + sink.dropped == offered * (len(signals) + 1)
    assert sink.dropped % len(signals) == 0, "only whole batches' signals were dropped"


def test_sink_after_the_writer_died_drops_and_says_why() -> None:
    read_fd, write_fd = os.pipe()
    sink = McapSink(write_fd)
    os.close(read_fd)
    sink.put(_events(5))  # accepted into the buffer, then lost when the pipe is found broken
    assert "stopped" in sink.failure and sink.dropped == 5
    assert not sink.put(_events(5))
    assert sink.dropped == 10
    sink.close()


# A writer that stops reading (its input closed, as at a full disk), takes a while to exit and
# then says why, as hapnet.record.writer does: the sink must report the writer's reason.
_SLOW_TO_EXIT = """
import json, os, sys, time
os.close(0)
time.sleep(0.3)
print(json.dumps({"written": 0, "errors": 0, "failure": "No space left on device"}), flush=True)
"""


def test_a_writer_slow_to_exit_after_its_pipe_broke_is_reported_by_its_reason() -> None:
    process = subprocess.Popen(
        [sys.executable, "-c", _SLOW_TO_EXIT], stdin=subprocess.PIPE, stdout=subprocess.PIPE
    )
    assert process.stdin is not None
    sink = McapSink(process.stdin.fileno())
    sink._process = process
    while process.poll() is None and not sink.failure:
        sink.put(_events(50))  # until the write finds the pipe closed, then while it exits
    sink.close()
    assert sink.failure == "the log stopped: No space left on device"
    assert sink.accepted + sink.dropped > 0 and sink.dropped > 0


class _ExitsWhileAsked:
    """A writer process that exits between two ``poll()`` calls, having said why."""

    def __init__(self, polls: list[int | None]) -> None:
        self._polls, self.returncode = polls, 0
        self.stdout = io.BytesIO(b'{"written": 0, "errors": 0, "failure": "No space left"}\n')

    def poll(self) -> int | None:
        return self._polls.pop(0) if len(self._polls) > 1 else self._polls[0]


def test_a_writer_that_exits_while_the_sink_asks_is_reported_by_its_reason() -> None:
    """The race the test above hit once in four runs: the sink asked for the writer's reason
    while it still ran, then found it exited, and reported the broken pipe in its place."""
    read_fd, write_fd = os.pipe()
    sink = McapSink(write_fd)
    sink._process = _ExitsWhileAsked([None, 0])  # type: ignore[assignment]
    sink._broken, sink._broken_at_ns = "BrokenPipeError", time.monotonic_ns()
    sink._settle()
    assert sink.failure == "the log stopped: No space left"
    os.close(read_fd)
    os.close(write_fd)


def test_a_record_msgpack_cannot_hold_is_dropped_not_raised() -> None:
    read_fd, write_fd = os.pipe()
    sink = McapSink(write_fd)
    assert not sink.put([("/hapnet/events", 1, {"tick": 2**70})])
    assert sink.dropped == 1
    assert sink.put(_events(3))
    sink.close()
    os.close(read_fd)


def test_unique_paths_never_overwrite_and_keep_pairs_together(tmp_path: Path) -> None:
    a, b = tmp_path / "operator.mcap", tmp_path / "teleoperator.mcap"
    assert unique_paths([a, b]) == [a, b]
    b.write_bytes(b"")
    assert [p.name for p in unique_paths([a, b])] == ["operator-1.mcap", "teleoperator-1.mcap"]


def test_a_log_with_no_ticks_still_reports(tmp_path: Path) -> None:
    from hapnet.record.report import run_report

    path = tmp_path / "empty.mcap"
    _write(path, 0)
    report = run_report([read_log(path)])
    side = report.sides["operator"]
    assert side.ticks == 0 and side.tx.sent == 0 and report.passive


def test_a_live_view_that_fails_costs_the_file_nothing() -> None:
    class BrokenLive:
        def open_channels(self, schemas: object) -> None:
            pass

        def add(self, topic: str, log_time_ns: int, data: bytes) -> None:
            raise RuntimeError("viewer went away")

        def stop(self) -> None:
            pass

    writer = LogWriter(io.BytesIO(), CONFIG, live=BrokenLive())  # type: ignore[arg-type]
    writer.write(_events(3))
    # The config, three events and their foxglove.Log twins: all in the file, none published.
    assert (writer.written, writer.errors, writer.live_errors) == (7, 0, 7)


def test_recover_rewrites_a_cut_log_as_one_make_reader_reads(tmp_path: Path) -> None:
    full = tmp_path / "full.mcap"
    _write(full, 5)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])  # SIGKILL mid-run: no summary, no footer
    with cut.open("rb") as f, pytest.raises(Exception):  # noqa: B017
        list(make_reader(f, validate_crcs=True).iter_messages())
    found = recover(cut, tmp_path / "fixed.mcap")
    assert not found.complete and found.cut
    with (tmp_path / "fixed.mcap").open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        events = [json.loads(m[2].data) for m in reader.iter_messages(topics=["/hapnet/events"])]
        summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    streamed = [{k: v for k, v in e.items() if k != "time_ns"} for e in read_log(cut).events]
    assert events == streamed, "every message before the cut, nothing invented"
    assert len(events) >= 100
    assert oct((tmp_path / "fixed.mcap").stat().st_mode & 0o777) == "0o600"
    with pytest.raises(RecoverError, match="cannot create"):
        recover(cut, tmp_path / "fixed.mcap")  # never overwrites
    whole = recover(full, tmp_path / "again.mcap")
    assert whole.complete and whole.messages == 1 + 250 + 250


def test_recover_refuses_what_is_not_a_log_without_echoing_it(tmp_path: Path) -> None:
    key = tmp_path / "link.key"
    key.write_text("00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n")
    with pytest.raises(RecoverError, match="not an MCAP log") as info:
        recover(key, tmp_path / "out.mcap")
    assert "0011" not in str(info.value)
    with pytest.raises(LogError) as read:
        read_log(key)
    assert "(48, 48" not in str(read.value) and "0011" not in str(read.value)


def test_a_full_disk_ends_the_writer_with_its_reason_and_no_traceback() -> None:
    # /dev/full: every write fails with ENOSPC, as a full disk does.
    fd = os.open("/dev/full", os.O_WRONLY)
    try:
        done = subprocess.run(
            [sys.executable, "-m", "hapnet.record.writer", str(fd)],
            input=pack_frame([CONFIG]) + pack_frame(_events(500)),
            capture_output=True,
            pass_fds=(fd,),
            timeout=60,
        )
    finally:
        os.close(fd)
    lines = done.stdout.decode().splitlines()
    assert lines[0] == "ready" and done.returncode == 3
    assert json.loads(lines[-1])["failure"] == "No space left on device"
    assert b"Traceback" not in done.stderr, done.stderr


class _Viewer:
    """Stands in for the live view: what it would publish."""

    def __init__(self) -> None:
        self.published: list[tuple[str, dict[str, Any]]] = []

    def open_channels(self, schemas: dict[str, dict[str, Any]]) -> None:
        pass

    def add(self, topic: str, log_time_ns: int, data: bytes) -> None:
        self.published.append((topic, json.loads(data)))

    def stop(self) -> None:
        pass


def test_the_live_view_never_serves_handshake_bytes_and_the_file_keeps_them(
    tmp_path: Path,
) -> None:
    def datagram(kind: int) -> str:
        return base64.b64encode(bytes([3, kind]) + bytes(60)).decode()

    sent = {"kind": "HELLO", "to": "a:1", "size_bytes": 62, "datagram": datagram(1)}
    records: list[Record] = [("/hapnet/handshake", 5, sent)]
    for kind in MessageType:
        received = {
            "session": -1, "seq": -1, "first_sample": -1, "status": "x", "playout_tick": -1,
            "rtt_ns": -1, "energy_in_j": [], "size_bytes": 62, "datagram": datagram(kind),
        }  # fmt: skip
        records.append(("/hapnet/rx", 6 + kind, received))
    viewer = _Viewer()
    path = tmp_path / "log.mcap"
    with path.open("wb") as stream:
        writer = LogWriter(stream, CONFIG, live=viewer)  # type: ignore[arg-type]
        writer.write(records)
        writer.finish()
    live_handshake = [m for t, m in viewer.published if t == "/hapnet/handshake"]
    assert live_handshake and all("datagram" not in m for m in live_handshake)
    kept = [m for t, m in viewer.published if t == "/hapnet/rx" and "datagram" in m]
    assert [base64.b64decode(m["datagram"])[1] for m in kept] == [MessageType.DATA]
    with path.open("rb") as back:
        in_file = [json.loads(m.data) for _, _, m in make_reader(back).iter_messages()]
    assert sum(1 for m in in_file if "datagram" in m) == 1 + len(MessageType)


def test_the_writers_handshake_types_are_the_wires() -> None:
    from hapnet.record.writer import _HANDSHAKE_TYPE_BYTES

    assert {int(t) for t in MessageType if t != MessageType.DATA} == _HANDSHAKE_TYPE_BYTES
