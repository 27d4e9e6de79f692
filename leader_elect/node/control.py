"""Control requests (LEADER?, STATUS?, SET-ID, WATCH): exactly one reply each, and leader changes
pushed to watchers. The replies' fields are docs/PROTOCOL.md's tables."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from ..core.member import Member
from ..core.protocol import (
    MAX_ID,
    LeaderRequest,
    Message,
    Reply,
    SetIdRequest,
    StatusRequest,
    StepDownRequest,
    WatchRequest,
    encode,
)
from ..record.sink import RecordingSink
from .transport import Transport

WATCH_LEASE_S = 10.0
MAX_WATCHERS = 64
#: A member stepping down takes this ID for the time (above any ID in use: it cannot be the
#: minimum while another member is reachable), then its own again.
STEP_DOWN_ID = MAX_ID


def error_reply(reason: str, detail: str) -> Reply:
    """The one shape of every error answer: a stable ``reason`` key and a readable ``error``."""
    return Reply("error", {"error": f"{reason}: {detail}" if detail else reason, "reason": reason})


class Control:
    def __init__(self, member: Member, transport: Transport, sink: RecordingSink, set_id: Callable[[int], object],
                 status_extras: Callable[[], dict[str, Any]]) -> None:
        self.member = member
        self.transport = transport
        self.sink = sink
        self.set_id = set_id  # feeds SET-ID to the member through the daemon's one door (recorded)
        self.status_extras = status_extras  # what only the daemon knows: endpoint, counters, uptime
        self.watchers: dict[bytes, float] = {}  # routing id -> lease end (monotonic)
        self.requests = 0
        self.stepped_down: tuple[int, float] | None = None  # (the ID to take back, when: monotonic)

    def answer(self, envelope: list[bytes], message: Message) -> None:
        self.requests += 1
        reply = self._reply_to(envelope, message)
        self.sink.control(message.type, message.body(), reply.kind, reply.data)
        self.transport.reply(envelope, encode(reply))

    def refuse(self, envelope: list[bytes], reason: str, detail: str) -> None:
        """A request that is not valid, or not allowed, still gets its one reply, saying why."""
        self.transport.reply(envelope, encode(error_reply(reason, detail)))

    def _reply_to(self, envelope: list[bytes], message: Message) -> Reply:
        if isinstance(message, LeaderRequest):
            return Reply("leader", self.member.leader_view())
        if isinstance(message, StatusRequest):
            return Reply("status", self.status())
        if isinstance(message, SetIdRequest):
            try:
                self.set_id(message.id)
            except ValueError as error:
                return error_reply("id", str(error))
            self.stepped_down = None  # an operator's explicit ID ends a step-down
            return Reply("ok", {"id": message.id})
        if isinstance(message, StepDownRequest):
            original = self.stepped_down[0] if self.stepped_down else self.member.member_id
            if self.stepped_down is None:
                self.set_id(STEP_DOWN_ID)
            self.stepped_down = (original, time.monotonic() + message.for_s)
            return Reply("ok", {"id": original, "for_s": message.for_s})
        if isinstance(message, WatchRequest):
            identity = envelope[0]
            if identity not in self.watchers and len(self.watchers) >= MAX_WATCHERS:
                return error_reply("watchers", f"too many watchers (limit {MAX_WATCHERS})")
            self.watchers[identity] = time.monotonic() + WATCH_LEASE_S
            return Reply("watching", {"lease_s": WATCH_LEASE_S, **self.member.leader_view()})
        return error_reply("type", f"unsupported request {message.type!r}")  # pragma: no cover

    def due(self, now: float) -> None:
        """Take the ID back when a step-down's time is up."""
        if self.stepped_down is not None and now >= self.stepped_down[1]:
            original, self.stepped_down = self.stepped_down[0], None
            self.set_id(original)

    def status(self) -> dict[str, Any]:
        view = self.member.status_view()
        extras = self.status_extras()
        tick_ms = extras["tick_ms"]
        neighbours = [{**n, "age_ms": n["age_ticks"] * tick_ms} for n in view["neighbours"]]
        return {
            **self.member.leader_view(),
            "endpoint": extras["endpoint"],
            "joining": view["joining"],
            "pace_ticks": view["pace_ticks"],  # ticks between rounds: 1, or more while at rest
            "neighbours": neighbours,
            "parameters": {**self.member.config.to_dict(), "tick_ms": tick_ms, "k": view["k"]},
            "counters": extras["counters"],
            "duplicate_ids": view["duplicate_ids"],
            "claim": view["claim"],
            "recording": extras["recording"],
            "stepping_down": None if self.stepped_down is None else {
                "back_to": self.stepped_down[0], "s_left": max(0.0, self.stepped_down[1] - time.monotonic())},
            "uptime_s": extras["uptime_s"],
            "watchers": len(self.watchers),
            "seeds": extras["seeds"],
            "peers_dns": extras["peers_dns"],
        }

    def push(self, reply: Reply) -> None:
        """To every watcher whose lease runs; a watcher that is gone or not reading is dropped."""
        now = time.monotonic()
        frames = encode(reply)
        for identity, expiry in list(self.watchers.items()):
            if expiry < now or not self.transport.reply([identity], frames):
                del self.watchers[identity]
