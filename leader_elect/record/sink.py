"""What a member daemon records, and in which shape: the one place the daemon's records are built.

Topics (docs/RECORDING.md): ``/input`` every input in the order it reached the member (what
replay feeds back), written as one record per batch: the peer messages received since the last
tick and the tick itself (one record instead of five per tick at four neighbours is most of what
keeps a member-hour small), ``/tick`` the law's inputs and result with the readout, ``/sent`` the
messages sent per input, ``/events``, ``/rejects`` refused frames, ``/control`` control
requests and replies. ``NullSink`` is the sink of a member run with ``--no-record``.

Recording never takes the election down. A write that fails (a full disk, a log directory
that is gone or not writable, also at start) pauses recording: the file is given up where
it was cut (``logs recover`` reads it), every record not written is counted
(``records_lost``, in ``status`` and the metrics), the member logs it once a minute, and a new
file of the chain is tried every RETRY_S; the first record of a resumed file, its
``/config``, says how many records were lost before it, so replay knows where the chain has
a hole.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from ..core.outputs import Step
from ..core.protocol import Message
from .records import (
    control_record,
    encoded_input,
    encoded_received,
    encoded_sent,
    encoded_tick,
    event_record,
    reject_record,
)
from .writer import MAX_RAW_BYTES, Recorder, b64, encode_record

RETRY_S = 5.0
LOG_EVERY_S = 60.0
MAX_SENDERS_KEPT = 1024


class RecordingSink:
    def __init__(self, open_recorder: Callable[[dict[str, Any]], Recorder], log: Callable[[str], None],
                 clock: Callable[[], float] = time.monotonic) -> None:
        """``open_recorder(extra_header)`` opens the next file of the chain; ``log`` tells the operator."""
        self.open_recorder = open_recorder
        self.log = log
        self.clock = clock
        self.recorder: Recorder | None = None
        self.records_lost = 0
        self.files_removed = 0  # by the retention limits
        self.last_error = ""
        self._retry_at = 0.0
        self._logged_at: float | None = None
        self._batch: list[bytes] = []  # encoded inputs not yet written, in order
        self._batch_seq = 0  # the seq of the first of them
        self._senders: dict[bytes, bytes] = {}  # routing id -> its base64, for the few connections there are
        self._try_open()

    @property
    def state(self) -> str:
        return "on" if self.recorder is not None else "paused"

    # --- failures -------------------------------------------------------------------

    def _try_open(self) -> None:
        try:
            self.recorder = self.open_recorder({"records_lost": self.records_lost} if self.records_lost else {})
        except OSError as error:
            self._paused_by(error)
            return
        self.files_removed += self.recorder.removed
        if self.records_lost:
            self.log(f"recording resumed in {self.recorder.path.name} after {self.records_lost} records "
                     f"could not be written")
            self._logged_at = None

    def _paused_by(self, error: OSError) -> None:
        if self.recorder is not None:
            self.records_lost += self.recorder.unflushed  # accepted, but they never reached the disk
            self.recorder.abandon()
            self.recorder = None
        self.last_error = f"{error.strerror or error}" + (f": {error.filename}" if error.filename else "")
        self._retry_at = self.clock() + RETRY_S
        self._tell()

    def _tell(self) -> None:
        now = self.clock()
        if self._logged_at is None or now - self._logged_at >= LOG_EVERY_S:
            self._logged_at = now
            self.log(f"recording paused ({self.last_error}); {self.records_lost} records not written so far; "
                     f"the election goes on, retrying every {RETRY_S:g} s")

    def _write(self, topic: str, record: dict[str, Any]) -> None:
        self._write_raw(topic, encode_record(record))

    def _write_raw(self, topic: str, data: bytes, count: int = 1) -> None:
        """``count``: how many records ``data`` holds (an /input batch holds one per input)."""
        if self.recorder is None:
            self.records_lost += count
            return
        try:
            self.recorder.write_raw(topic, data, count=count)
        except OSError as error:
            self.records_lost += count
            self._paused_by(error)

    # --- what is recorded -------------------------------------------------------------

    def input(self, seq: int, kind: str, details: dict[str, Any] | None = None) -> None:
        """Any input but a received message: it ends the batch, which is written with it."""
        self._add_input(seq, encoded_input(kind, details))
        self._write_batch()

    def received(self, seq: int, message: Message, sender: bytes) -> None:
        """A peer message's input (one election's part of a wire message), held for the batch that the next
        tick writes, as the message's fields in JSON: all replay needs (docs/RECORDING.md)."""
        encoded = self._senders.get(sender)
        if encoded is None:
            if len(self._senders) >= MAX_SENDERS_KEPT:  # connections come and go: keep only the recent
                self._senders.clear()
            encoded = self._senders[sender] = b64(sender).encode()
        self._add_input(seq, encoded_received(message, encoded))

    def _add_input(self, seq: int, item: bytes) -> None:
        if not self._batch:
            self._batch_seq = seq
        self._batch.append(item)

    def _write_batch(self) -> None:
        """The inputs held so far as one /input record: ``seq`` is the first one's, the rest follow."""
        if not self._batch:
            return
        items, self._batch = self._batch, []
        if self.recorder is None:
            self.records_lost += len(items)
            return
        self._write_raw("/input", b'{"seq":%d,"inputs":[%s]}' % (self._batch_seq, b",".join(items)),
                        count=len(items))

    def step(self, seq: int, step: Step) -> None:
        """The outputs of input ``seq``: its tick record, its sends, its events."""
        if step.tick is not None:
            self._write_raw("/tick", encoded_tick(seq, step.tick, step.readout))
        if step.sends:
            for record in encoded_sent(seq, step.sends):
                self._write_raw("/sent", record)
        for event in step.events:
            self._write("/events", event_record(seq, event))

    def rejected(self, reason: str, detail: str, frames: list[bytes]) -> None:
        self._write("/rejects", reject_record(reason, detail, [b64(f, MAX_RAW_BYTES) for f in list(frames)[:8]]))

    def control(self, request_type: bytes, request: dict[str, Any], reply_kind: str, reply: dict[str, Any]) -> None:
        self._write("/control", control_record(request_type, request, reply_kind, reply))

    def maybe_flush(self) -> None:
        """Flush or rotate when due; while paused, retry a new file every RETRY_S (and say so once a minute)."""
        self._write_batch()  # received messages wait for the next tick, but not past a flush
        if self.recorder is None:
            if self.clock() >= self._retry_at:
                self._try_open()
            if self.recorder is None:
                self._tell()
            return
        try:
            removed_before = self.recorder.removed
            self.recorder.maybe_flush()
            self.files_removed += self.recorder.removed - removed_before
        except OSError as error:
            self._paused_by(error)

    def close(self) -> None:
        self._write_batch()
        if self.recorder is None:
            return
        try:
            self.recorder.close()
        except OSError as error:
            self.last_error = str(error)
            self.recorder.abandon()
        self.recorder = None


class NullSink(RecordingSink):
    """Records nothing (``--no-record``)."""

    records_lost = 0
    files_removed = 0
    state = "off"

    def __init__(self) -> None:
        pass

    def input(self, seq: int, kind: str, details: dict[str, Any] | None = None) -> None:
        pass

    def received(self, seq: int, message: Message, sender: bytes) -> None:
        pass

    def step(self, seq: int, step: Step) -> None:
        pass

    def rejected(self, reason: str, detail: str, frames: list[bytes]) -> None:
        pass

    def control(self, request_type: bytes, request: dict[str, Any], reply_kind: str, reply: dict[str, Any]) -> None:
        pass

    def maybe_flush(self) -> None:
        pass

    def close(self) -> None:
        pass
