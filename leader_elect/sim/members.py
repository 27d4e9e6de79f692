"""Member state machines wired in memory, in synchronous rounds: the daemons' logic without I/O.

The vectorised simulator runs the paper's law; this runs the members themselves (neighbour
discovery, expiry, quiet joins, the readout), so a benchmark or a test can measure what an
operator would see, in rounds, exactly and fast. Each round delivers every pending message,
then ticks every member in the order they were added.
"""

from __future__ import annotations

from typing import Any

from ..core.config import MemberConfig
from ..core.member import Member
from ..core.outputs import STABLE, Readout
from ..core.protocol import Message

Edges = list[tuple[str, str]]


class MemoryNet:
    """Members by endpoint; a message to an endpoint that is not (or no longer) here is lost."""

    def __init__(self) -> None:
        self.members: dict[str, Member] = {}
        self.pending: list[tuple[str, Message]] = []
        self.sent_by: dict[str, list[Message]] = {}
        self.readouts: dict[str, Readout] = {}  # each member's readout after its last step

    @classmethod
    def from_edges(cls, edges: Edges, ids: dict[str, int], **config: Any) -> tuple[MemoryNet, dict[str, str]]:
        """One member per name in ``ids``; each edge (a, b) makes b a seed of a. Returns the net and endpoints.

        Endpoints are ``inproc://NAME``: labels only, nothing is ever dialled.
        """
        endpoints = {name: f"inproc://{name}" for name in ids}
        seeds: dict[str, list[str]] = {name: [] for name in ids}
        for a, b in edges:
            if a in ids and b in ids:
                seeds[a].append(endpoints[b])
        net = cls()
        for name, member_id in ids.items():
            net.add(Member(MemberConfig(member_id, endpoints[name], **config), tuple(seeds[name])))
        return net, endpoints

    def settle(self, leader: int, limit: int = 40_000, extra: int = 500) -> None:
        """Rounds until every readout is stable on ``leader``, then ``extra`` more; raises if it never is."""
        for rounds in range(limit):
            self.round()
            if rounds % 100 == 0 and self.stable_on(leader):
                break
        for _ in range(extra):
            self.round()
        if not self.stable_on(leader):
            raise RuntimeError(f"the members did not settle on leader {leader} within {limit} rounds")

    def add(self, member: Member) -> Member:
        self.members[member.config.endpoint] = member
        step = member.start()
        self.readouts[member.config.endpoint] = step.readout
        self.pending.extend(step.sends)
        return member

    def remove(self, endpoint: str) -> Member:
        """The member vanishes (a kill -9): nothing more from it, nothing delivered to it."""
        return self.members.pop(endpoint)

    def round(self) -> None:
        while self.pending:
            endpoint, message = self.pending.pop(0)
            if endpoint in self.members:
                step = self.members[endpoint].receive(message)
                self.readouts[endpoint] = step.readout
                self.pending.extend(step.sends)
        for endpoint, member in self.members.items():
            step = member.tick()
            self.readouts[endpoint] = step.readout
            self.sent_by.setdefault(endpoint, []).extend(m for _, m in step.sends)
            self.pending.extend(step.sends)

    def stable_on(self, leader: int, but: str | None = None) -> bool:
        """True when every member (except ``but``) reads ``leader`` as stable."""
        return all(self.readouts[endpoint].state == STABLE and self.readouts[endpoint].leader == leader
                   for endpoint in self.members if endpoint != but)
