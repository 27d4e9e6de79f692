"""A reply no client would take (over MAX_REPLY_BODY_BYTES) is answered with an ``error`` saying so: a unit
test of node/control.py, its daemon and transport stood in for (no real status grows that large)."""

from __future__ import annotations

from leader_elect.core.protocol import StatusRequest
from leader_elect.core.wire import MAX_REPLY_BODY_BYTES, Reply, decode_reply
from leader_elect.node.control import Control
from leader_elect.record.sink import NullSink


class _Host:
    elections = None

    def sink_of(self, name: str) -> NullSink:
        return NullSink()


class _Transport:
    def __init__(self) -> None:
        self.sent: list[tuple[list[bytes], list[bytes]]] = []

    def reply(self, envelope: list[bytes], frames: list[bytes]) -> bool:
        self.sent.append((envelope, frames))
        return True


def _answered(data: dict) -> Reply:
    transport = _Transport()
    control = Control(_Host(), transport, dict)  # type: ignore[arg-type]
    control._reply_to = lambda envelope, message: Reply("status", data)  # type: ignore[method-assign]
    control.answer([b"client"], StatusRequest())
    [(envelope, frames)] = transport.sent
    assert envelope == [b"client"]
    return decode_reply(frames)


def test_a_reply_too_large_for_a_client_is_an_error_saying_so() -> None:
    reply = _answered({"padding": "x" * MAX_REPLY_BODY_BYTES})
    assert reply.kind == "error" and reply.data["reason"] == "size"
    assert "leader --election NAME" in reply.data["error"]


def test_a_large_reply_within_the_bound_goes_as_it_is() -> None:
    data = {"padding": "x" * (MAX_REPLY_BODY_BYTES // 2)}
    assert _answered(data) == Reply("status", data)
