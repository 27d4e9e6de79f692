"""Control requests (LEADER?, STATUS?, SET-ID, STEP-DOWN, WATCH, JOIN-ELECTION, LEAVE-ELECTION): exactly one
reply each, and leader changes pushed to watchers, each about the election it names. The replies' fields
are docs/PROTOCOL.md's tables."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

from ..core.elections import Elections
from ..core.protocol import (
    MAX_ID,
    JoinElectionRequest,
    LeaderRequest,
    LeaveElectionRequest,
    Message,
    Reply,
    SetIdRequest,
    StatusRequest,
    StepDownRequest,
    WatchRequest,
    encode,
)
from ..core.wire import MAX_REPLY_BODY_BYTES
from ..record.sink import RecordingSink
from .transport import Transport


class Host(Protocol):
    """What control needs of its daemon (node/daemon.py): its elections, and its doors into them."""

    elections: Elections

    def sink_of(self, name: str) -> RecordingSink: ...
    def leader_view(self, name: str) -> dict[str, Any]: ...
    def set_id(self, name: str, new_id: int) -> None: ...
    def join_election(self, name: str, member_id: int, relay: bool) -> None: ...
    def leave_election(self, name: str) -> None: ...

WATCH_LEASE_S = 10.0
MAX_WATCHERS = 64
#: A member stepping down takes this ID for the time (above any ID in use: it cannot be the
#: minimum while another member is reachable), then its own again.
STEP_DOWN_ID = MAX_ID


def error_reply(reason: str, detail: str) -> Reply:
    """The one shape of every error answer: a stable ``reason`` key and a readable ``error``."""
    return Reply("error", {"error": f"{reason}: {detail}" if detail else reason, "reason": reason})


class Control:
    def __init__(self, daemon: Host, transport: Transport,
                 status_extras: Callable[[], dict[str, Any]]) -> None:
        self.daemon = daemon  # its elections, and the door into them (``set_id``, ``join_election``...)
        self.transport = transport
        self.status_extras = status_extras  # what only the daemon knows: endpoint, counters, uptime
        self.watchers: dict[bytes, tuple[str, float]] = {}  # routing id -> (its election, lease end: monotonic)
        self.requests = 0
        #: Elections stepped down from: name -> (the ID to take back, when: monotonic).
        self.stepped_down: dict[str, tuple[int, float]] = {}

    def answer(self, envelope: list[bytes], message: Message) -> None:
        self.requests += 1
        reply = self._reply_to(envelope, message)
        frames = encode(reply)
        if len(frames[-1]) > MAX_REPLY_BODY_BYTES:  # a client would refuse it: say so instead
            reply = error_reply("size", f"the {reply.kind} reply is {len(frames[-1])} bytes, over the "
                                        f"{MAX_REPLY_BODY_BYTES} a client takes (`leader --election NAME` "
                                        "asks of one election)")
            frames = encode(reply)
        self.daemon.sink_of(getattr(message, "election", "")).control(message.type, message.body(), reply.kind,
                                                                      reply.data)
        self.transport.reply(envelope, frames)

    def refuse(self, envelope: list[bytes], reason: str, detail: str) -> None:
        """A request that is not valid, or not allowed, still gets its one reply, saying why."""
        self.transport.reply(envelope, encode(error_reply(reason, detail)))

    def _reply_to(self, envelope: list[bytes], message: Message) -> Reply:
        daemon = self.daemon
        if isinstance(message, StatusRequest):
            return Reply("status", self.status())
        name = message.election  # type: ignore[attr-defined]  # every other request names one
        if isinstance(message, JoinElectionRequest):
            try:
                daemon.join_election(name, message.id, message.relay)
            except ValueError as error:
                return error_reply("election", str(error))
            return Reply("ok", {"election": name, "id": message.id, "relay": message.relay})
        if name not in daemon.elections:
            return error_reply("election", f"this member is not in election {name!r} (its elections: "
                                           f"{sorted(daemon.elections.drivers)})")
        if isinstance(message, LeaveElectionRequest):
            try:
                daemon.leave_election(name)
            except ValueError as error:
                return error_reply("election", str(error))
            return Reply("ok", {"election": name})
        if isinstance(message, LeaderRequest):
            return Reply("leader", daemon.leader_view(name))
        member = daemon.elections.member(name)
        if isinstance(message, (SetIdRequest, StepDownRequest)) and member.config.relay:
            return error_reply("relay", f"this member only relays election {name!r}: it has no ID to change "
                                        "and never leads")
        if isinstance(message, SetIdRequest):
            try:
                daemon.set_id(name, message.id)
            except ValueError as error:
                return error_reply("id", str(error))
            self.stepped_down.pop(name, None)  # an operator's explicit ID ends a step-down
            return Reply("ok", {"election": name, "id": message.id})
        if isinstance(message, StepDownRequest):
            held = self.stepped_down.get(name)
            original = held[0] if held else member.member_id
            if held is None:
                daemon.set_id(name, STEP_DOWN_ID)
            self.stepped_down[name] = (original, time.monotonic() + message.for_s)
            return Reply("ok", {"election": name, "id": original, "for_s": message.for_s})
        if isinstance(message, WatchRequest):
            identity = envelope[0]
            if identity not in self.watchers and len(self.watchers) >= MAX_WATCHERS:
                return error_reply("watchers", f"too many watchers (limit {MAX_WATCHERS})")
            self.watchers[identity] = (name, time.monotonic() + WATCH_LEASE_S)
            return Reply("watching", {"lease_s": WATCH_LEASE_S, **daemon.leader_view(name)})
        return error_reply("type", f"unsupported request {message.type!r}")  # pragma: no cover

    def due(self, now: float) -> None:
        """Take the ID back when a step-down's time is up."""
        for name, (original, until) in list(self.stepped_down.items()):
            if now >= until:
                del self.stepped_down[name]
                self.daemon.set_id(name, original)

    def forget(self, name: str) -> None:
        """An election left: its step-down and its watchers are gone with it."""
        self.stepped_down.pop(name, None)
        for identity, (watched, _) in list(self.watchers.items()):
            if watched == name:
                del self.watchers[identity]

    def election_status(self, name: str, tick_ms: float) -> dict[str, Any]:
        """What ``status`` shows of one election."""
        member = self.daemon.elections.member(name)
        view = member.status_view()
        neighbours = [{**n, "age_ms": n["age_ticks"] * tick_ms} for n in view["neighbours"]]
        held = self.stepped_down.get(name)
        return {
            **self.daemon.leader_view(name),
            "joining": view["joining"],
            "pace_ticks": view["pace_ticks"],  # ticks between rounds: 1, or more while at rest
            "awake_for": view["awake_for"],  # why not at rest (None: it rests)
            "lost_messages_ticks_left": view["lost_messages_ticks_left"],
            "neighbours": neighbours,
            "parameters": {**member.config.to_dict(), "tick_ms": tick_ms, "k": view["k"]},
            "duplicate_ids": view["duplicate_ids"],
            "claim": view["claim"],
            "stepping_down": None if held is None else {"back_to": held[0],
                                                        "s_left": max(0.0, held[1] - time.monotonic())},
        }

    def status(self) -> dict[str, Any]:
        """The first election's fields at the top (the default election, if we are in it: what a member of one
        election always showed), every election's under ``elections``, then what the daemon has once."""
        extras = self.status_extras()
        tick_ms = extras["tick_ms"]
        elections = {name: self.election_status(name, tick_ms) for name in self.daemon.elections.drivers}
        first = next(iter(elections.values()))
        return {
            **first,
            "endpoint": extras["endpoint"],
            "counters": extras["counters"],
            "recording": extras["recording"],
            "overloaded": extras["overloaded"],
            "uptime_s": extras["uptime_s"],
            "watchers": len(self.watchers),
            "seeds": extras["seeds"],
            "peers_dns": extras["peers_dns"],
            "elections": elections,
            **({"membership": extras["membership"]} if "membership" in extras else {}),
        }

    def push(self, name: str, reply: Reply) -> None:
        """To every watcher of election ``name`` whose lease runs; a watcher that is gone or not reading is dropped."""
        now = time.monotonic()
        frames = None
        for identity, (watched, expiry) in list(self.watchers.items()):
            if watched != name:
                continue
            if frames is None:
                frames = encode(reply)
            if expiry < now or not self.transport.reply([identity], frames):
                del self.watchers[identity]
