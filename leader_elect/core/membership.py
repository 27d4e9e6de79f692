"""The membership count of ``--expect`` (docs/SAFETY.md, "Partition-safe when asked"): sans-I/O.

A daemon run with ``expect`` = N counts the members of its component from fresh news, so that its
elections claim only while it knows of more than N/2 (core/member.py, ``Member.quorum``). Each member
originates an entry about itself, keyed by its endpoint (``member_key``), with its own tick; entries
travel in the MEMBERSHIP section of every ESTIMATES frame (docs/PROTOCOL.md) and are relayed hop by
hop as the news is: only a later tick of a member replaces what a member holds, and only entries that
advanced since its last round are passed on, so one tick of a member crosses each member at most once.
An entry counts for ``fresh_ticks`` after it last advanced here; a member counts itself too, but only
once it has run ``announce_after`` ticks, so that an earlier process of it under another endpoint has
been forgotten everywhere first. A digest of another ``expect`` is refused and counted (``refused``):
a misconfigured member must not make a second majority.

One per daemon, not per election: the count is of daemons, whatever their part in each election (a
relay counts as a member). ``core/elections.py`` owns it and hands each election the count.
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

from .config import MemberConfig
from .protocol import MAX_HOPS, MAX_MEMBER_ENTRIES, Digest


def member_key(endpoint: str) -> int:
    """A member's key in the digest: 64 bits of a hash of its endpoint (never 0). Two endpoints with one
    key would be counted as one: fewer, never more, which is the safe side."""
    key = int.from_bytes(hashlib.blake2b(endpoint.encode(), digest_size=8).digest(), "little")
    return key or 1


class Entry(NamedTuple):
    tick: int  # its member's tick (on the wire)
    hops: int  # from us
    heard_at: int  # our tick when it last advanced


class Membership:
    """The members this daemon has fresh news of, and its own entry."""

    def __init__(self, endpoint: str, expect: int, fresh_ticks: int, announce_after: int, memory_ticks: int,
                 tick_epoch: int = 0) -> None:
        self.key = member_key(endpoint)
        self.expect = expect
        self.fresh_ticks = fresh_ticks
        self.announce_after = announce_after
        #: Entries no longer fresh are remembered this long after they last advanced, longer than one tick of a
        #: member can take to come back by any path, so that it is never taken again as new once forgotten.
        self.memory_ticks = memory_ticks
        self.tick_epoch = tick_epoch
        self.ticks = 0
        self._since = 0  # our tick at the round before the last: entries that advanced since are relayed
        self.entries: dict[int, Entry] = {}
        self.refused = 0  # digests of another expect, not taken

    @classmethod
    def of(cls, config: MemberConfig) -> Membership:
        """The membership of a daemon whose elections run with ``config``'s expect and timing: entries fresh
        for the staleness (as a silent neighbour is dropped), remembered for twice as long as one tick of
        a member can take to cross the cluster beyond that."""
        if config.expect is None:
            raise ValueError("no membership without expect")
        memory = config.announce_after_ticks + config.expect * config.membership_hop_ticks
        return cls(config.endpoint, config.expect, config.staleness_ticks, config.announce_after_ticks, memory,
                   config.tick_epoch)

    @property
    def announced(self) -> bool:
        return self.ticks >= self.announce_after

    def tick(self, elapsed: int) -> int:
        """A round ``elapsed`` ticks after the last: forget what is past memory; the count now."""
        self._since = self.ticks
        self.ticks += elapsed
        forgotten = self.ticks - self.memory_ticks
        if self.entries and min(entry.heard_at for entry in self.entries.values()) < forgotten:
            self.entries = {key: entry for key, entry in self.entries.items() if entry.heard_at >= forgotten}
        return self.count()

    def lagged(self, ticks: int) -> None:
        """The loop skipped ``ticks`` ticks (a stall, an overload): what we heard before is that much older."""
        self.ticks += ticks

    def count(self) -> int:
        """The members of our component we know of from fresh news, ourselves included once announced."""
        oldest = self.ticks - self.fresh_ticks
        return int(self.announced) + sum(1 for entry in self.entries.values() if entry.heard_at >= oldest)

    def hear(self, digest: Digest) -> None:
        """A neighbour's digest: note each entry that is later than what we hold."""
        if digest.expect != self.expect:
            self.refused += 1
            return
        own, ticks, entries = self.key, self.ticks, self.entries
        for key, tick, hops in digest.entries:
            if key == own or hops >= MAX_HOPS:
                continue
            held = entries.get(key)
            if held is None or tick > held.tick:
                entries[key] = Entry(tick, hops + 1, ticks)

    def digest(self) -> Digest:
        """What we send this round: our own entry (once announced) and the entries that advanced since our
        last round, nearest first, at most MAX_MEMBER_ENTRIES."""
        since = self._since
        moved = sorted((entry.hops, key, entry.tick) for key, entry in self.entries.items() if entry.heard_at >= since)
        entries = [(self.key, self.tick_epoch + self.ticks, 0)] if self.announced else []
        entries += [(key, tick, hops) for hops, key, tick in moved[:MAX_MEMBER_ENTRIES - len(entries)]]
        return Digest(self.expect, tuple(entries))

    def view(self) -> dict[str, int]:
        return {"members": self.count(), "expect": self.expect, "refused": self.refused}
