"""Member state machines wired in memory, in synchronous rounds: the daemons' logic without I/O.

The vectorised simulator runs the paper's law; this runs the members themselves (neighbour
discovery, expiry, quiet joins, the readout), so a benchmark or a test can measure what an
operator would see, in rounds, exactly and fast. Each round delivers every pending message,
then ticks every member in the order they were added.
"""

from __future__ import annotations

from .member import STABLE, Member
from .protocol import Message


class MemoryNet:
    """Members by endpoint; a message to an endpoint that is not (or no longer) here is lost."""

    def __init__(self) -> None:
        self.members: dict[str, Member] = {}
        self.pending: list[tuple[str, Message]] = []
        self.sent_by: dict[str, list[Message]] = {}

    def add(self, member: Member) -> Member:
        self.members[member.config.endpoint] = member
        self.pending.extend(member.start().sends)
        return member

    def remove(self, endpoint: str) -> Member:
        """The member vanishes (a kill -9): nothing more from it, nothing delivered to it."""
        return self.members.pop(endpoint)

    def round(self) -> None:
        while self.pending:
            endpoint, message = self.pending.pop(0)
            if endpoint in self.members:
                self.pending.extend(self.members[endpoint].receive(message).sends)
        for endpoint, member in self.members.items():
            sends = member.tick().sends
            self.sent_by.setdefault(endpoint, []).extend(m for _, m in sends)
            self.pending.extend(sends)

    def stable_on(self, leader: int, but: str | None = None) -> bool:
        """True when every member (except ``but``) reads ``leader`` as stable."""
        return all(m.readout.state == STABLE and m.readout.leader == leader
                   for endpoint, m in self.members.items() if endpoint != but)
