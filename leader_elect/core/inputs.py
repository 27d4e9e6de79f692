"""The member's inputs as values: what happened to it, one small type per kind.

An input is what the daemon, the virtual network and replay hand to ``Member.step`` (through the one
``Driver``), and what the recording keeps: each type names its ``kind`` on record, writes its fields
(``details``) and reads itself back (``read_input``), side by side. A received message is recorded by
the sink from its frames (record/sink.py), and read back here with the same checks it passed.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from typing import Any, ClassVar

from .protocol import MESSAGE_TYPES, Message, decode, from_body, message_type


@dataclass(frozen=True, slots=True)
class Start:
    """The member begins: it says HELLO to its seeds."""

    kind: ClassVar[str] = "start"

    def details(self) -> dict[str, Any] | None:
        return None


@dataclass(frozen=True, slots=True)
class Tick:
    """``elapsed`` ticks passed since the last (1, or the rest while resting: ``Member.pace``)."""

    elapsed: int = 1
    kind: ClassVar[str] = "tick"

    def details(self) -> dict[str, Any] | None:  # left out when 1, as in recordings made before rest
        return {"elapsed": self.elapsed} if self.elapsed != 1 else None


@dataclass(frozen=True, slots=True)
class Receive:
    """A peer's message, decoded and checked (a control request never reaches the member)."""

    message: Message
    kind: ClassVar[str] = "receive"

    def details(self) -> dict[str, Any] | None:  # the sink writes a message from its frames
        return None


@dataclass(frozen=True, slots=True)
class LinkLost:
    """The connection to ``endpoint`` closed after it had been up (a killed process's sockets closed)."""

    endpoint: str
    kind: ClassVar[str] = "link-lost"

    def details(self) -> dict[str, Any] | None:
        return {"endpoint": self.endpoint}


@dataclass(frozen=True, slots=True)
class SetId:
    """The operator asked for a new ID."""

    new_id: int
    kind: ClassVar[str] = "set-id"

    def details(self) -> dict[str, Any] | None:
        return {"new_id": self.new_id}


@dataclass(frozen=True, slots=True)
class Leave:
    """The member leaves: a last ESTIMATE releasing its claim, then BYE."""

    kind: ClassVar[str] = "leave"

    def details(self) -> dict[str, Any] | None:
        return None


@dataclass(frozen=True, slots=True)
class Resume:
    """The member's loop did not run for ``missed_ticks`` ticks (stopped, swapped, starved)."""

    missed_ticks: int
    kind: ClassVar[str] = "resume"

    def details(self) -> dict[str, Any] | None:
        return {"missed_ticks": self.missed_ticks}


@dataclass(frozen=True, slots=True)
class WorkStopped:
    """The `run` command's process group is gone: the claim may be released."""

    kind: ClassVar[str] = "work-stopped"

    def details(self) -> dict[str, Any] | None:
        return None


@dataclass(frozen=True, slots=True)
class SetSeeds:
    """The peers to say HELLO to while they are not neighbours are now these (the daemon's ``--peer``
    seeds and what ``--peers-dns`` resolves to, looked up again every few seconds)."""

    seeds: tuple[str, ...]
    kind: ClassVar[str] = "set-seeds"

    def details(self) -> dict[str, Any] | None:
        return {"seeds": list(self.seeds)}


@dataclass(frozen=True, slots=True)
class Quorum:
    """``--expect``: the daemon now knows of ``members`` members of its component from fresh news
    (core/membership.py); given to each election before the tick it counts for, when it changes."""

    members: int
    kind: ClassVar[str] = "quorum"

    def details(self) -> dict[str, Any] | None:
        return {"members": self.members}


Input = Start | Tick | Receive | LinkLost | SetId | Leave | Resume | WorkStopped | SetSeeds | Quorum
INPUT_TYPES: tuple[type, ...] = (Start, Tick, Receive, LinkLost, SetId, Leave, Resume, WorkStopped, SetSeeds, Quorum)
#: Every kind a recording may hold (record/writer.py's schema lists them from here).
INPUT_KINDS: tuple[str, ...] = tuple(cls.kind for cls in INPUT_TYPES)

#: ``protocol.message_type`` by the recorded type name (looked up for every received message).
_TYPES = {name.decode(): message_type(name) for name in MESSAGE_TYPES}
_LEGACY_TYPES = {name.decode(): message_type(name, legacy=True) for name in MESSAGE_TYPES}
_TICK = Tick()


def received_message(record: dict[str, Any], legacy: bool = False) -> Message:
    """A received message as the member decoded it: from the raw frames where a recording has them
    (before batching), else from its recorded fields, with the same checks (the other two frames of
    an accepted message are the protocol tag and the type). ``legacy``: a member of rules 1 or 2,
    which spoke protocol v1. Raw frames are of protocol v1 or v2: recordings keep fields since before v3."""
    if "frames_b64" in record:
        return decode([base64.b64decode(f) for f in record["frames_b64"]], legacy=True)  # LE/1 or LE/2 frames
    cls = _LEGACY_TYPES.get(record["type"]) if legacy else _TYPES.get(record["type"])
    if cls is None:
        raise ValueError(f"unknown message type {record['type']!r}")
    return from_body(cls, record["message"])


def elapsed_of(record: dict[str, Any]) -> int:
    """The ``elapsed`` of a recorded tick input (1 when left out: ``Tick.details``, and recordings made
    before rest)."""
    return record.get("elapsed", 1)


def read_input(record: dict[str, Any], legacy: bool = False) -> Input:
    """A recorded input (one item of an /input record) as its value; ValueError for a kind or message
    this release does not know. ``legacy``: the member spoke protocol v1 (``received_message``)."""
    kind = record["kind"]
    if kind == "tick":
        elapsed = elapsed_of(record)
        return _TICK if elapsed == 1 else Tick(elapsed)
    if kind == "receive":
        return Receive(received_message(record, legacy))
    if kind == "start":
        return Start()
    if kind == "link-lost":
        return LinkLost(record["endpoint"])
    if kind == "set-id":
        return SetId(record["new_id"])
    if kind == "leave":
        return Leave()
    if kind == "resume":
        return Resume(record["missed_ticks"])
    if kind == "work-stopped":
        return WorkStopped()
    if kind == "set-seeds":
        return SetSeeds(tuple(record["seeds"]))
    if kind == "quorum":
        return Quorum(record["members"])
    raise ValueError(f"unknown input kind {kind!r}")
