"""MCAP recording of everything a member does: the I/O edge that makes replay possible.

One file chain per member per run: ``DIR/<run-id>/<member>.<seq>.mcap`` (seq 0000,
0001, ... in order: a rotation or a restart of the member in the same run continues
the chain). Messages are JSON with a JSON Schema per channel, in zstd chunks, so
Foxglove and any MCAP reader open them. Channels:

- ``/config``   the configuration at start (once per file);
- ``/input``    every input to the state machine, in order: start, tick, receive (the message
                and the sender's routing id), link-lost (the endpoint), set-id, leave; one record
                per batch (the messages received since the last tick, then the tick);
- ``/tick``     every tick's update with its inputs (x before and after, M, mu, k, h, the
                neighbour values used);
- ``/sent``     every message sent (to whom: all recipients of one message in one record, type,
                body), tagged with the input that caused it;
- ``/events``   membership events, leader changes, ID changes;
- ``/control``  control requests and their replies;
- ``/rejects``  rejected inputs with the reason and the raw frames.

Log time is the local time of receipt or computation; publish time is the sender's
stamp where there is one (v1 messages carry none, so it equals log time); every
channel has its own sequence numbers. The writer is flushed every ``flush_ms`` and rotated by
size or by chunk count; between flushes, each round's records are appended uncompressed to the
file's journal (``<file>.tail``, MCAP records as a chunk holds them, each round closed by a
JOURNAL_ROUND_END record), emptied at every flush and
removed when the file is finished, so that a member killed with -9 loses at most its last round
rather than the chunk in progress (the reader takes the journal of a cut file). Rotation:
each flush closes a chunk, and the file (record/mcap_file.py, which writes the message records the
journal is given, as the mcap library's Writer would) keeps one index entry per chunk in memory
until the file is finished, so rotating every ``rotate_chunks`` chunks (5 minutes at
the default flush) is what keeps a long-running member's memory flat. Not thread-safe: the daemon
is single-threaded and owns its Recorder.
"""

from __future__ import annotations

import base64
import json
import os
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.opcode import Opcode

from .mcap_file import McapFile
from .records import CHANNELS, SCHEMAS, encode_record

PROFILE = "leader-elect/1"
#: Every flush closes a zstd chunk, which starts compressing from nothing: at a 10 ms tick with four
#: neighbours a member-hour took 30.6 MB with 200 ms chunks and 30.4 MB with 500 ms ones once
#: protocol v2's ESTIMATE carried its confirmation news (benchmarks/recording.py), and 1 s chunks take
#: about a tenth off that; at rest, far more (docs/RECORDING.md, "Crash safety and long runs"). What a
#: kill -9 would lose of the chunk in progress, the journal keeps.
DEFAULT_FLUSH_MS = 1000
#: A chunk is closed at this size even between flushes (a burst of records).
CHUNK_BYTES = 256 * 1024
DEFAULT_ROTATE_BYTES = 64 * 1024 * 1024
#: A file's span: the file keeps an index entry per chunk until the file is finished, so 5 minutes of
#: chunks at the default flush keep that index well under a megabyte.
DEFAULT_ROTATE_S = 300.0
DEFAULT_ROTATE_CHUNKS = round(DEFAULT_ROTATE_S * 1000 / DEFAULT_FLUSH_MS)
#: Per member: 8 GiB holds a day or so of a member with 16 neighbours (281 MB an hour, measured by
#: benchmarks/recording.py) and about three days at 4 neighbours (98 MB an hour); 48 h of age.
DEFAULT_MAX_BYTES = 8 * 1024**3
DEFAULT_MAX_AGE_S = 48 * 3600.0

MAX_RAW_BYTES = 4096  # per rejected frame: enough to see what it was, bounded against floods


def recording_name(member: str, header: dict[str, Any]) -> str:
    """The file-name stem of one election's chain: the member's name, with ``.ELECTION`` for a named election
    (the default election's chain is named as a member of one election always was)."""
    election = header.get("election")
    return member if election is None else f"{member}.{election}"


def b64(data: bytes, limit: int | None = None) -> str:
    return base64.b64encode(bytes(data[:limit] if limit else data)).decode("ascii")


def chain_files(directory: Path, member: str) -> list[Path]:
    """This member's chain in ``directory``, oldest first (another member's files never match)."""
    return sorted(directory.glob(f"{member}.[0-9][0-9][0-9][0-9].mcap"))


def journal_path(path: Path) -> Path:
    """The journal of a recording file: its records since the last flush (docstring above)."""
    return path.with_name(path.name + JOURNAL_SUFFIX)


#: Every MCAP record's head: opcode, body length (the reader walks chunks and journals with it).
RECORD_HEAD = struct.Struct("<BQ")
#: A Message record's head as MCAP lays it out: opcode, length, channel id, sequence, log time, publish time
#: (the journal's records; the reader reads them back with it).
MESSAGE_RECORD = struct.Struct("<BQHIQQ")
JOURNAL_SUFFIX = ".tail"
#: The record that ends each round in the journal: MCAP's private opcode 0x80, empty. A write cut short (a
#: full disk's short write, a kill between pages) leaves a round without it, and the reader drops that round
#: whole: a round read without its /sent or /tick would not replay as it ran.
JOURNAL_ROUND_END = RECORD_HEAD.pack(0x80, 0)


def chain_path(directory: Path, member: str, seq: int) -> Path:
    return directory / f"{member}.{seq:04d}.mcap"


def next_seq(directory: Path, member: str) -> int:
    existing = chain_files(directory, member)
    return int(existing[-1].name.rsplit(".", 2)[-2]) + 1 if existing else 0


class Recorder:
    """Writes one member's channels; call ``write`` for every record, ``tick`` often."""

    def __init__(self, directory: Path, member: str, run_id: str, header: dict[str, Any],
                 flush_ms: float = DEFAULT_FLUSH_MS, rotate_bytes: int = DEFAULT_ROTATE_BYTES,
                 rotate_chunks: int = DEFAULT_ROTATE_CHUNKS, retention: Retention | None = None,
                 clock_ns: Callable[[], int] | None = None, journal: bool | None = None) -> None:
        """``clock_ns``: where log times come from when not given per write (default: the wall clock at
        start plus monotonic time since); a simulation passes its virtual clock. ``journal``: keep the
        journal (default: with the real clock; a simulation is not killed, and a write a round would slow it)."""
        self.journal = clock_ns is None if journal is None else journal
        self._journal_fd: int | None = None
        self._pending = bytearray()  # journal records not yet written
        self.directory = directory
        self._clock_ns = clock_ns
        self.retention = retention or Retention()
        self.member = member
        self.run_id = run_id
        self.header = header
        self.flush_ns = round(flush_ms * 1e6)
        self.rotate_bytes = rotate_bytes
        self.rotate_chunks = rotate_chunks
        self.sequences = dict.fromkeys(CHANNELS, 0)
        self.bytes_written = 0
        # Log times are the wall clock read once at start plus monotonic time since: a clock jump
        # (NTP step, an operator's date -s) cannot reorder or bunch up a member's records.
        self._wall_anchor_ns = time.time_ns()
        self._monotonic_anchor_ns = time.monotonic_ns()
        directory.mkdir(parents=True, exist_ok=True)
        self._open(next_seq(directory, member))
        self.removed = self.retention.prune(directory, member, self.path)

    def _open(self, seq: int) -> None:
        self.seq = seq
        self._chunks = 0
        #: Records accepted since they last reached the OS (a flush, or the journal's write of their round): what
        #: a write error loses with them; the journal's whole rounds are read back from a cut file.
        self.unflushed = 0
        self.path = chain_path(self.directory, self.member, seq)
        self._stream = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        # Chunk indexes only: a message index costs 16 bytes a message, uncompressed (40% of a file
        # before), and readers find messages without it (the chunk index gives every chunk's times).
        self._file = McapFile(self._stream, PROFILE, "leader_elect", CHUNK_BYTES)
        self._channels = {}
        head = bytearray()
        for number, (topic, schema) in enumerate(SCHEMAS.items(), start=1):
            head += self._file.register(number, schema["title"], json.dumps(schema).encode(), number, topic)
            self._channels[topic] = number
        if self.journal:  # it opens with the schemas and channels: it is read even before the first chunk
            self._journal_fd = os.open(journal_path(self.path), os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND,
                                       0o644)
            self._journal_head = bytes(head)
            self._pending[:] = self._journal_head
        self._last_flush = self._cadence_ns()
        self.write("/config", {**self.header, "member": self.member, "run_id": self.run_id, "file_seq": seq})

    def write(self, topic: str, record: dict[str, Any], log_ns: int | None = None,
              publish_ns: int | None = None) -> None:
        self.write_raw(topic, encode_record(record), log_ns, publish_ns)

    def write_raw(self, topic: str, data: bytes, log_ns: int | None = None, publish_ns: int | None = None,
                  count: int = 1) -> None:
        """Write an already encoded JSON record (the caller vouches that it is valid JSON); ``count``:
        the records it holds, which a write error loses with it."""
        now = self.now_ns() if log_ns is None else log_ns
        sequence = self.sequences[topic] = self.sequences[topic] + 1
        publish = now if publish_ns is None else publish_ns
        channel = self._channels[topic]
        record = MESSAGE_RECORD.pack(Opcode.MESSAGE, 22 + len(data), channel, sequence, now, publish) + data
        self._file.add(record, channel, now)
        if self._journal_fd is not None:
            self._pending += record
        self.bytes_written += len(data)
        self.unflushed += count

    def now_ns(self) -> int:
        if self._clock_ns is not None:
            return self._clock_ns()
        return self._wall_anchor_ns + (time.monotonic_ns() - self._monotonic_anchor_ns)

    def _cadence_ns(self) -> int:
        """The flush cadence's clock, in whole nanoseconds (in float seconds 0.35 - 0.2 < 0.15, and a
        simulated clock's flushes slipped a round): monotonic, or the given clock (a simulation's chunks span
        the virtual time a real member's would)."""
        return time.monotonic_ns() if self._clock_ns is None else self._clock_ns()

    def maybe_flush(self) -> None:
        """Flush every flush_ms (bounding what a kill -9 loses); rotate when the file is big."""
        if self._cadence_ns() - self._last_flush < self.flush_ns:
            self._write_journal()
            return
        self._file.flush()  # to the OS now: a full disk shows here, not at some later write
        if self._journal_fd is not None:  # all it held is in the chunk now: it starts again from its head
            os.ftruncate(self._journal_fd, 0)
            self._pending[:] = self._journal_head
        self.unflushed = 0
        self._chunks += 1
        self._last_flush = self._cadence_ns()
        if self._stream.tell() >= self.rotate_bytes or self._chunks >= self.rotate_chunks:
            self._finish()
            self._open(self.seq + 1)
            self.removed += self.retention.prune(self.directory, self.member, self.path)

    def _write_journal(self) -> None:
        """This round's records to the journal, in one write and closed by JOURNAL_ROUND_END."""
        if self._journal_fd is not None and self._pending:
            self._pending += JOURNAL_ROUND_END
            view = memoryview(self._pending)
            while view:
                view = view[os.write(self._journal_fd, view):]
            view.release()
            self._pending.clear()
            self.unflushed = 0  # the round is whole in the journal

    def _finish(self) -> None:
        self._file.finish()
        self._stream.close()
        self._close_journal(remove=True)

    def _close_journal(self, remove: bool) -> None:
        """Closed; removed once the file is finished (all it held is in the file), kept beside a cut file."""
        if self._journal_fd is not None:
            os.close(self._journal_fd)
            self._journal_fd = None
            if remove:
                journal_path(self.path).unlink(missing_ok=True)

    def close(self) -> None:
        self._finish()

    def abandon(self) -> None:
        """Give the file up after a write error (a full disk): close what can be closed, write nothing
        more. What reached the disk is read up to its last complete chunk (``logs recover``)."""
        try:
            self._stream.close()
        except OSError:
            pass
        try:
            self._close_journal(remove=False)
        except OSError:
            pass


@dataclass(frozen=True)
class Retention:
    """How much of its own chain a member keeps: the oldest finished files go first, by total size
    (``max_bytes``) and by age (``max_age_s``); the file being written is never removed, and
    another member's files are never looked at. None: no limit."""

    max_bytes: int | None = DEFAULT_MAX_BYTES
    max_age_s: float | None = DEFAULT_MAX_AGE_S

    def prune(self, directory: Path, member: str, current: Path, now: float | None = None) -> int:
        """Remove what is over the limits; the number of files removed."""
        now = time.time() if now is None else now
        finished = []
        for path in chain_files(directory, member):
            if path == current:
                continue
            try:
                stat = path.stat()
            except FileNotFoundError:
                continue
            finished.append((path, stat.st_size, stat.st_mtime))
        try:
            total = current.stat().st_size + sum(size for _, size, _ in finished)
        except FileNotFoundError:
            total = sum(size for _, size, _ in finished)
        removed = 0
        for path, size, mtime in finished:  # oldest first
            too_old = self.max_age_s is not None and now - mtime > self.max_age_s
            too_big = self.max_bytes is not None and total > self.max_bytes
            if not (too_old or too_big):
                break
            try:
                path.unlink()
            except FileNotFoundError:
                pass
            journal_path(path).unlink(missing_ok=True)  # a cut file's
            total -= size
            removed += 1
        return removed
