"""The daemon's side of logging: records go, without blocking, to a writer process.

The control loop calls :meth:`McapSink.put` with one tick's records. It packs them (msgpack) onto
a bounded buffer and writes what the pipe takes without blocking; the writer process
(:mod:`hapnet.record.writer`) does JSON, chunking and compression outside the daemon's GIL. If the
writer or the disk cannot keep up and the buffer is full, the batch is dropped and counted; the
count reaches the file on ``/hapnet/log`` as soon as there is room, and the exit summary. The last
eighth of the buffer is the events' own (``KEPT_TOPICS``): once the rest is full, a batch's other
records are dropped and its events, rejection counts and drop reports still go, so the log keeps
its story (a session established, a device fault) and exact counts while signals are lost.

What a SIGKILL can lose:
- the daemon alone: nothing that it handed over (the writer sees the pipe close, writes the rest
  and the summary: the file is complete), only records still in its own buffer (normally none);
- the daemon and the writer (``kill -9`` of the process group, systemd's final kill): the open
  chunk, at most ``FLUSH_INTERVAL_S`` (1 s) of records, plus what sat in the pipe. The file then
  has no summary; ``hapnet replay`` reads it up to its last complete chunk and warns.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import subprocess
import sys
import time
from collections import deque
from pathlib import Path

from hapnet.record.framing import pack_frame
from hapnet.record.records import Record
from hapnet.summary import LogSummary

_PIPE_BYTES = 1 << 20
KEPT_TOPICS = frozenset({"/hapnet/events", "/hapnet/rx_counted", "/hapnet/log", "/hapnet/config"})
"""Records with room of their own in the buffer: what the log's story and counts need."""
RESERVED_FRACTION = 8
"""1/8 of the buffer (2 MiB of 16) is for ``KEPT_TOPICS`` only: ~10,000 events at ~200 bytes,
minutes of a writer that stopped, since a flood logs at most 10 rejections a status a second."""
_F_SETPIPE_SZ = getattr(fcntl, "F_SETPIPE_SZ", 1031)
SETTLE_NS = 1_000_000_000
"""How long after its pipe broke the writer may take to exit and say why (a full disk), before
the sink reports the broken pipe itself: the writer closes its input as it exits, and under
load the exit can lag the close by more than one tick."""


def unique_paths(paths: list[Path]) -> list[Path]:
    """``paths``, or all with the same suffix ``-1``, ``-2``… so that none exists: never overwrite.

    One suffix for all keeps the two sides of one loopback run paired by name.
    """
    n = 0
    while True:
        candidates = [p if n == 0 else p.with_name(f"{p.stem}-{n}{p.suffix}") for p in paths]
        if not any(c.exists() for c in candidates):
            return candidates
        n += 1


LOG_MODE = 0o600
"""A log holds the motion and force of a person's hand: its owner's only (as the key file)."""


class McapSink:
    """A non-blocking, bounded pipe of record batches into a writer (normally a process)."""

    def __init__(self, fd: int, buffer_limit_bytes: int = 16 << 20) -> None:
        self._fd = fd
        os.set_blocking(fd, False)
        self._buffer = bytearray()
        self._frames: deque[list[int]] = deque()
        """``[bytes not yet written, records]`` of each frame in the buffer."""
        self._limit = buffer_limit_bytes
        self._room = buffer_limit_bytes - buffer_limit_bytes // RESERVED_FRACTION
        """What records outside ``KEPT_TOPICS`` may fill; the rest is theirs."""
        self.accepted = 0
        """Records handed to the writer."""
        self.dropped = 0
        """Records dropped because the buffer was full (or the writer had failed)."""
        self._reported = 0
        self.failure = ""
        """Why the writer stopped taking records, if it did."""
        self._process: subprocess.Popen[bytes] | None = None
        self._written = -1
        self._errors = 0
        self._closed = False
        self._broken = ""
        """The error that broke the pipe, while the writer's own reason is awaited."""
        self._broken_at_ns = 0

    @classmethod
    def open(cls, path: Path | None, config: Record, foxglove: str | None = None) -> McapSink:
        """Start a writer process: on a new file at ``path`` (it must not exist: never
        overwrite), and/or serving the records live on ``foxglove`` (``HOST:PORT``)."""
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL
        file_fd = -1 if path is None else os.open(path, flags, LOG_MODE)
        command = [
            sys.executable,
            "-m",
            "hapnet.record.writer",
            "-" if file_fd < 0 else str(file_fd),
        ]
        try:
            process = subprocess.Popen(
                [*command, *([foxglove] if foxglove else [])],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                pass_fds=() if file_fd < 0 else (file_fd,),
            )
        finally:
            if file_fd >= 0:
                os.close(file_fd)
        assert process.stdin is not None and process.stdout is not None
        # Wait until the writer has imported what it needs (and bound the live view): its
        # start-up must not compete with the first ticks for the CPU.
        first = process.stdout.readline().decode(errors="replace").strip()
        if first != "ready":
            process.kill()
            if path is not None:
                path.unlink(missing_ok=True)  # empty: nothing was written to it
            reason = first.removeprefix("error: ") or f"exit code {process.wait()}"
            raise OSError(f"the log writer did not start: {reason}")
        fd = process.stdin.fileno()
        with contextlib.suppress(OSError):  # a larger pipe rides out longer disk stalls
            fcntl.fcntl(fd, _F_SETPIPE_SZ, _PIPE_BYTES)
        sink = cls(fd)
        sink._process = process
        sink._append(pack_frame([config]), 1)
        sink._pump()
        return sink

    def _append(self, frame: bytes, records: int) -> None:
        self._buffer += frame
        self._frames.append([len(frame), records])

    def put(self, batch: list[Record]) -> bool:
        """Hand over one batch without blocking; False (and counted) if it had to be dropped."""
        if not batch:
            return True
        if self._broken and not self.failure:
            self._settle()
        if self.dropped != self._reported and not self.failure and not self._broken:
            self._report_drops(batch[-1][1])
        try:
            frame = pack_frame(batch)
        except (OverflowError, TypeError, ValueError):  # a value msgpack cannot hold: never raise
            self.dropped += len(batch)
            return False
        if self.failure or self._broken:
            self.dropped += len(batch)
            return False
        if len(self._buffer) + len(frame) > self._room:
            self._pump()  # room may have come back
        if len(self._buffer) + len(frame) <= self._room:
            self._append(frame, len(batch))
            self.accepted += len(batch)
            self._pump()
            return True
        self._keep_only_events(batch)
        self._pump()
        return False

    def _keep_only_events(self, batch: list[Record]) -> None:
        """The buffer's open room is full: ``batch``'s ``KEPT_TOPICS`` records go into the
        reserved room, if they fit; everything else is dropped and counted."""
        kept = [record for record in batch if record[0] in KEPT_TOPICS]
        frame = pack_frame(kept) if kept else b""
        if kept and len(self._buffer) + len(frame) <= self._limit:
            self._append(frame, len(kept))
            self.accepted += len(kept)
            self.dropped += len(batch) - len(kept)
        else:
            self.dropped += len(batch)

    def _report_drops(self, log_time_ns: int) -> None:
        message = {"dropped": self.dropped, "reason": "the log writer could not keep up"}
        frame = pack_frame([("/hapnet/log", log_time_ns, message)])
        if len(self._buffer) + len(frame) <= self._limit:
            self._append(frame, 0)
            self._reported = self.dropped

    def _pump(self) -> None:
        """Write what the pipe takes now."""
        while self._buffer and not self.failure:
            try:
                n = os.write(self._fd, self._buffer[: 1 << 16])
            except BlockingIOError:
                return
            except OSError as exc:  # BrokenPipeError: the writer died or is exiting
                self._broken = type(exc).__name__
                self._broken_at_ns = time.monotonic_ns()
                self.dropped += sum(records for _, records in self._frames)
                self._buffer.clear()
                self._frames.clear()
                self._settle()
                return
            del self._buffer[:n]
            while n and self._frames:
                taken = min(n, self._frames[0][0])
                self._frames[0][0] -= taken
                n -= taken
                if self._frames[0][0] == 0:
                    self._frames.popleft()

    def _settle(self, wait: bool = False) -> None:
        """The pipe broke: name why, as the writer said once it has exited (it closes its input
        first, so its reason can lag the broken pipe), or the broken pipe itself when it has
        exited without one or has not within :data:`SETTLE_NS`. Never blocks unless ``wait``
        (closing)."""
        process = self._process
        if wait and process is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(timeout=SETTLE_NS / 1e9)
        # Whether it had exited, asked before its reason: asked after, a writer that exits
        # between the two reads as exited with no reason, and the broken pipe is reported in
        # place of what it said (a flaky test found it).
        exited = process is None or process.poll() is not None
        reason = self._writer_reason()
        late = time.monotonic_ns() - self._broken_at_ns >= SETTLE_NS
        if reason or exited or late or wait:
            self.failure = reason or f"the log writer stopped ({self._broken})"

    def _writer_reason(self) -> str:
        """Why the writer stopped, as it said in its last line (``No space left on device``),
        once it has exited; "" if it did not say (killed)."""
        process = self._process
        if process is None or process.poll() is None or process.stdout is None:
            return ""
        try:
            last = process.stdout.read().decode(errors="replace").strip().splitlines()[-1]
            counts = json.loads(last)
            self._written, self._errors = int(counts["written"]), int(counts["errors"])
        except (OSError, ValueError, IndexError, KeyError, TypeError):
            return f"the log writer exited with code {process.returncode}"
        reason = counts.get("failure")
        return f"the log stopped: {reason}" if reason else ""

    def close(self, log_time_ns: int = 0) -> None:
        """Hand over the rest (blocking), end the input, and wait for the writer (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self.dropped != self._reported and not self.failure:
            self._report_drops(log_time_ns)
        os.set_blocking(self._fd, True)
        self._pump()
        if self._broken and not self.failure:
            self._settle(wait=True)
        if self._process is None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            return
        assert self._process.stdin is not None and self._process.stdout is not None
        with contextlib.suppress(OSError):
            self._process.stdin.close()  # end of input: the writer finishes the file
        if self.failure:  # its last line was read when it stopped
            self._process.wait()
            return
        output = self._process.stdout.read()
        code = self._process.wait()
        try:
            counts = json.loads(output.decode().strip().splitlines()[-1])
            self._written, self._errors = int(counts["written"]), int(counts["errors"])
        except (ValueError, IndexError, KeyError):
            self.failure = f"the log writer exited with code {code}"
            return
        if counts.get("failure"):
            self.failure = f"the log stopped: {counts['failure']}"

    def summary(self) -> LogSummary:
        """For the daemon's exit summary: messages written and dropped, and any failure."""
        return LogSummary(self._written, self.dropped + self._errors, self.failure)
