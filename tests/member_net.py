"""Member state machines wired in memory: synchronous rounds, for unit tests of the protocol."""

from __future__ import annotations

from leader_elect.member import Member


class Net:
    """Members wired by endpoint; every send is delivered before the next round of ticks."""

    def __init__(self) -> None:
        self.members: dict[str, Member] = {}
        self.pending: list[tuple[str, object]] = []
        self.sent_by: dict[str, list] = {}

    def add(self, member: Member) -> Member:
        self.members[member.config.endpoint] = member
        self.pending.extend(member.start().sends)
        return member

    def round(self) -> None:
        while self.pending:
            endpoint, message = self.pending.pop(0)
            if endpoint in self.members:
                self.pending.extend(self.members[endpoint].receive(message).sends)
        for endpoint, member in self.members.items():
            sends = member.tick().sends
            self.sent_by.setdefault(endpoint, []).extend(m for _, m in sends)
            self.pending.extend(sends)

    def remove(self, endpoint: str) -> Member:
        """The member vanishes (a kill -9): nothing more from it, nothing delivered to it."""
        return self.members.pop(endpoint)

    def all_stable_on(self, leader: int) -> bool:
        return all(m.readout.state == "stable" and m.readout.leader == leader for m in self.members.values())
