"""The one driver of a member: record the input, step the member, record its Step.

The daemon (node/daemon.py), the virtual network (sim/virtual.py) and replay (record/replay.py) all feed
their member through a ``Driver``, so an input reaches the state machine one way, numbered one way and
recorded one way; what a caller does with the Step after (send, act on events, compare) is its own.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from .inputs import Input
from .member import Member
from .outputs import Step


class Sink(Protocol):
    """What a member's recorder is told (record.sink.RecordingSink and NullSink have this shape)."""

    def input(self, seq: int, kind: str, details: dict[str, Any] | None = None) -> None: ...
    def step(self, seq: int, step: Step) -> None: ...


class _NoSink:
    def input(self, seq: int, kind: str, details: dict[str, Any] | None = None) -> None:
        pass

    def step(self, seq: int, step: Step) -> None:
        pass


NO_SINK: Sink = _NoSink()


class Driver:
    """``member`` fed input by input; ``seq`` numbers them from 1, as the recording does."""

    __slots__ = ("member", "sink", "seq")

    def __init__(self, member: Member, sink: Sink = NO_SINK) -> None:
        self.member = member
        self.sink = sink
        self.seq = 0

    def feed(self, value: Input, record: Callable[[int], None] | None = None) -> Step:
        """``value`` recorded (by ``record(seq)`` when given: a received message is written from its frames),
        run through the member, and its Step recorded."""
        self.seq += 1
        seq = self.seq
        sink = self.sink
        if sink is NO_SINK:  # nothing recorded (the virtual network's members, mostly): not even the details
            return self.member.step(value)
        if record is not None:
            record(seq)
        else:
            sink.input(seq, value.kind, value.details())
        step = self.member.step(value)
        sink.step(seq, step)
        return step
