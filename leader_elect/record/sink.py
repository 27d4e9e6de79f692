"""What a member daemon records, and in which shape: the one place the daemon's records are built.

Topics (docs/RECORDING.md): ``/input`` every input in the order it reached the member (what
replay feeds back), ``/tick`` the law's inputs and result with the readout, ``/sent`` the
messages sent per input, ``/events``, ``/rejects`` refused frames, ``/control`` control
requests and replies. ``NullSink`` is the sink of a member run with ``--no-record``.
"""

from __future__ import annotations

from typing import Any

from ..core.member import Step, tick_fields
from .writer import MAX_RAW_BYTES, Recorder, b64, group_sends


class RecordingSink:
    def __init__(self, recorder: Recorder) -> None:
        self.recorder = recorder

    def input(self, seq: int, kind: str, details: dict[str, Any] | None = None) -> None:
        self.recorder.write("/input", {"seq": seq, "kind": kind, **(details or {})})

    def received(self, seq: int, type_: bytes, payload: list[bytes], sender: bytes) -> None:
        """A peer message's input record. The body frame is the decoded fields' JSON, validated
        just now: it is embedded as it is rather than encoded again (the hottest recording path)."""
        frames = ",".join(f'"{b64(f)}"' for f in payload)
        raw = (b'"type":"' + type_ + b'","message":' + bytes(payload[2]) +
               f',"frames_b64":[{frames}],"sender_b64":"{b64(sender)}"'.encode())
        self.recorder.write_raw("/input", b'{"seq":%d,"kind":"receive",%s}' % (seq, raw))

    def step(self, seq: int, step: Step) -> None:
        """The outputs of input ``seq``: its tick record, its sends, its events."""
        if step.tick is not None:
            readout = step.readout
            self.recorder.write("/tick", {"input_seq": seq, **tick_fields(step.tick), "leader": readout.leader,
                                          "state": readout.state})
        for group in group_sends(step.sends):
            self.recorder.write("/sent", {"input_seq": seq, **group})
        for event in step.events:
            self.recorder.write("/events", {"input_seq": seq, "kind": event.kind, "data": event.data})

    def rejected(self, reason: str, detail: str, frames: list[bytes]) -> None:
        self.recorder.write("/rejects", {"reason": reason, "detail": detail[:200],
                                         "frames_b64": [b64(f, MAX_RAW_BYTES) for f in list(frames)[:8]]})

    def control(self, request_type: bytes, request: dict[str, Any], reply_kind: str, reply: dict[str, Any]) -> None:
        self.recorder.write("/control", {"request_type": request_type.decode(), "request": request,
                                         "reply_kind": reply_kind, "reply": reply})

    def maybe_flush(self) -> None:
        self.recorder.maybe_flush()

    def close(self) -> None:
        self.recorder.close()


class NullSink(RecordingSink):
    """Records nothing (``--no-record``)."""

    def __init__(self) -> None:
        pass

    def input(self, seq: int, kind: str, details: dict[str, Any] | None = None) -> None:
        pass

    def received(self, seq: int, type_: bytes, payload: list[bytes], sender: bytes) -> None:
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
