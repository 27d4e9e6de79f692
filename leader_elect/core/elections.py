"""A daemon's elections over its one set of links: one ``Member`` per election, one wire message per neighbour.

Each election is the paper's law and the readout on its own: a ``Member`` (core/member.py) fed through a
``Driver`` of its own (core/driver.py), so that each is recorded, replayed and analysed on its own, as a
daemon of one election always was. What they share is the links: a wire message in is split into the
messages of each election it speaks for (``protocol.member_messages``), and what the elections send after
one input is merged into one message per neighbour and kind (``merge``): one ESTIMATES frame carries every
election's estimate, one HELLO or BYE names the sender's ID in each. Each election ticks at its own
member's pace (``Member.pace``: 1 awake, the rest once calm) on the rounds' one clock, and the rounds come
as often as the most awake wants (``pace``): one election woken by a failure leaves the others resting, so a
failover costs the elections it touches, not all of them. Resting elections rest on one grid (a round whose
clock is a multiple of the rest: ``_align``), so that a round of ten resting elections is still one frame to
each neighbour, not one per election.
Under ``--expect`` the daemon's ``Membership`` (core/membership.py) counts the members of its component
from the MEMBERSHIP section of the frames, travels in the frames it sends, and each election is given
the count (``Quorum``, recorded in its chain) before the tick it counts for, whenever it changes.

Sans-I/O like the members: the daemon (node/daemon.py) hands in wire messages and ticks, and sends what
comes out.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from .driver import Driver
from .inputs import Input, Leave, Quorum, Receive, Start, Tick
from .member import Member, woken_elapsed
from .membership import Membership
from .outputs import Step
from .protocol import (
    MAX_ELECTIONS,
    Advert,
    Bye,
    Digest,
    ElectionAdvert,
    Estimate,
    Estimates,
    Farewell,
    Greeting,
    Hello,
    Message,
    check_election,
    member_messages,
)


@dataclass
class WireStep:
    """What one input to the elections gives: the wire messages to send, (endpoint, message) in order, and
    each election's own Step, (election, Step), for the caller to act on its events and readout."""

    sends: list[tuple[str, Message]] = field(default_factory=list)
    steps: list[tuple[str, Step]] = field(default_factory=list)


class Elections:
    """The elections of the daemon at ``endpoint``, by name, each a Member behind its Driver."""

    def __init__(self, endpoint: str, membership: Membership | None = None) -> None:
        self.endpoint = endpoint
        self.drivers: dict[str, Driver] = {}
        self.unknown = 0  # messages of elections we are not in, dropped (counted for status)
        self.membership = membership
        self.counted: int | None = None  # the count the elections were last given (``Quorum``)
        self._digest: Digest | None = None  # our membership digest of the last round, sent with every ESTIMATES
        #: The rounds' clock: the ticks every Tick so far has said elapsed. Each election's last tick and its
        #: next one on it: an election is fed a Tick when its next is due, with the ticks since its last.
        self.clock = 0
        self._last: dict[str, int] = {}
        self._next: dict[str, int] = {}
        #: Set by the caller while it runs behind its ticks (its process waits for a CPU): an election awake
        #: only to follow moving estimates (``Member.following``) ticks at its rest meanwhile (``_pace_of``).
        self.overloaded = False

    def __contains__(self, name: str) -> bool:
        return name in self.drivers

    def __len__(self) -> int:
        return len(self.drivers)

    def member(self, name: str) -> Member:
        return self.drivers[name].member

    def members(self) -> Iterable[tuple[str, Member]]:
        return ((name, driver.member) for name, driver in self.drivers.items())

    @property
    def pace(self) -> int:
        """Ticks until the next round: until the first election whose tick is then due."""
        return min(self._next.values(), default=self.clock + 1) - self.clock

    def woken(self) -> None:
        """An input that was not a tick came in (a lost link, claim news): an election that ticked at the last
        round and whose member now wants its next tick sooner than scheduled (its rest ended) has it one tick
        after the last (``member.woken_elapsed``). One resting since an earlier round keeps its rest: its
        ticks may only step by 1 or the rest, as its neighbours read any other step as lost messages (and
        stay awake for REST_AFTER_LOSS_TICKS), so it notices at its next round, as a resting member does."""
        clock = self.clock
        for name, driver in self.drivers.items():
            if self._last[name] == clock:
                self._next[name] = clock + woken_elapsed(self._pace_of(driver.member), self._next[name] - clock)

    def _pace_of(self, member: Member) -> int:
        """An election's pace: its member's, or its rest while it only follows moving estimates and we are
        overloaded or hold several elections. A member's loss moves the estimates of every election it was
        in: on a loaded machine the rounds of those that only re-settle starved the one whose leader it was
        (late, or only jittery, its neighbours' rounds slowed its climb), and on 16 members of 10 elections
        their rounds kept the cores busy also where nothing elected yet. Claim news of another election does
        not wake it either (``woken``): in a handover that came every round, and undid the rest."""
        pace = member.pace
        if pace == 1 and (self.overloaded or len(self.drivers) > 1) and member.following:
            return member.config.rest
        return pace

    def _align(self, rested: list[str]) -> None:
        """Of several elections, those resting from this round off the rest's grid (``rested``) tick once more
        first (their ticks may only step by 1 or the rest), so that resting elections tick together: one
        frame to each neighbour a rest, not one per election. Only while every election rests: while one is
        awake (the rounds come every tick anyway), a stirred election that only follows rests at once from
        wherever it is, and comes onto the grid once they all rest (in a failover each stir cost up to a
        rest of rounds, not one)."""
        if rested and len(self.drivers) > 1 and \
                all(self._pace_of(driver.member) > 1 for driver in self.drivers.values()):
            now, next_ = self.clock, self._next
            for name in rested:
                next_[name] = now + 1

    @property
    def claims_moved(self) -> bool:
        return any(driver.member.claims_moved for driver in self.drivers.values())

    def neighbours(self) -> set[str]:
        """The endpoints that are a neighbour in at least one election."""
        return set().union(*(driver.member.neighbours for driver in self.drivers.values()))

    # --- inputs -----------------------------------------------------------------------

    def add(self, name: str, driver: Driver, start: bool = True) -> WireStep:
        """Take part in election ``name`` from now on (``start``: its member says HELLO to its seeds, and to
        every neighbour of the other elections, who may be in this one too)."""
        check_election(name)
        if name in self.drivers:
            raise ValueError(f"already in election {name!r}")
        if len(self.drivers) >= MAX_ELECTIONS:
            raise ValueError(f"at most {MAX_ELECTIONS} elections in one member")
        expect = driver.member.config.expect
        if expect != (None if self.membership is None else self.membership.expect):
            raise ValueError(f"election {name!r} expects {expect}, not what the daemon's membership does")
        others = self.neighbours()
        self.drivers[name] = driver
        self._last[name], self._next[name] = self.clock, self.clock + 1
        if not start:
            return WireStep()
        step = driver.feed(Start())
        member = driver.member
        greeted = {endpoint for endpoint, _ in step.sends}
        hello = Hello(member.member_id, member.config.endpoint, True)
        extra = [(endpoint, hello) for endpoint in sorted(others - greeted)]
        steps = [(name, step)]
        if self.counted is not None:  # a count the others were given already
            steps.append((name, driver.feed(Quorum(self.counted))))
        return self._merged(steps, extra=[(name, extra)])

    def remove(self, name: str) -> WireStep:
        """Leave election ``name``: its member leaves (its claim released, BYE in it to every neighbour)."""
        driver = self.drivers[name]
        step = driver.feed(Leave())
        del self.drivers[name], self._last[name], self._next[name]
        return self._merged([(name, step)])

    def each(self, value: Input) -> WireStep:
        """An input every election takes (a lost link, a resume, new seeds, the start, the leave), or a round:
        a Tick of the ticks since the last round, which first counts the members and gives the elections the
        count if it changed, and is then each due election's Tick, of the ticks since its own last one."""
        if type(value) is not Tick:
            return self._merged([(name, driver.feed(value)) for name, driver in self.drivers.items()])
        steps = []
        membership = self.membership
        if membership is not None:
            counted = membership.tick(value.elapsed)  # type: ignore[attr-defined]
            if counted != self.counted:
                self.counted = counted
                steps += [(name, driver.feed(Quorum(counted))) for name, driver in self.drivers.items()]
            self._digest = membership.digest()
        self.clock = now = self.clock + value.elapsed  # type: ignore[attr-defined]
        last, next_ = self._last, self._next
        off_grid = []  # elections that rest from this round, off the rest's grid (``_align``)
        for name, driver in self.drivers.items():
            if next_[name] <= now:
                elapsed = now - last[name]
                steps.append((name, driver.feed(value if elapsed == value.elapsed else Tick(elapsed))))  # type: ignore[attr-defined]
                last[name] = now
                pace = self._pace_of(driver.member)
                next_[name] = now + pace
                if pace > 1 and now % pace:
                    off_grid.append(name)
        self._align(off_grid)
        return self._merged(steps)

    def lagged(self, ticks: int) -> None:
        """The caller skipped ``ticks`` ticks it was too late to run (a stall, an overload): none of the
        members is told (their timers count the ticks they ran), but the membership's clock counts them,
        so that what it heard before ages as it does in time (docs/SAFETY.md, "Partition-safe when asked")."""
        if self.membership is not None and ticks > 0:
            self.membership.lagged(ticks)

    def one(self, name: str, value: Input) -> WireStep:
        """An input of one election (an ID change, the end of its work)."""
        return self._merged([(name, self.drivers[name].feed(value))])

    def receive(self, message: Message, sender: bytes = b"") -> WireStep:
        """A wire peer message: each election it speaks for that we are in hears its part (recorded by that
        election's sink with the routing id ``sender``); the parts of elections we are not in are dropped."""
        membership = self.membership
        if membership is not None and type(message) is Estimates:
            digest = message.members  # type: ignore[attr-defined]
            if digest is None:
                membership.refused += 1  # a member without --expect: not counted
            else:
                membership.hear(digest)
        steps = []
        for name, part in member_messages(message):
            driver = self.drivers.get(name)
            if driver is None:
                self.unknown += 1
                continue
            sink = driver.sink
            steps.append((name, driver.feed(Receive(part), lambda seq, m=part, s=sink: s.received(seq, m, sender))))
        return self._merged(steps)

    # --- the merge ------------------------------------------------------------------------

    def _merged(self, steps: list[tuple[str, Step]],
                extra: list[tuple[str, list[tuple[str, Message]]]] = ()) -> WireStep:  # type: ignore[assignment]
        sends = [(name, step.sends) for name, step in steps if step.sends]
        return WireStep(merge(self.endpoint, [*sends, *extra], self._digest) if sends or extra else [], steps)


def merge(endpoint: str, sends: list[tuple[str, list[tuple[str, Message]]]],
          members: Digest | None = None) -> list[tuple[str, Message]]:
    """The sends of several elections (election, its member's sends) as wire messages: for each neighbour
    one ESTIMATES with every election's estimate, one HELLO and one BYE naming each election's ID, and the
    adverts; in that order (a leaving member's last estimate goes before its BYE). Neighbours that get the
    same estimates share one message object, so that it is encoded once. Every ESTIMATES carries ``members``,
    the daemon's membership digest (``--expect``)."""
    estimates: dict[str, list[tuple[str, Estimate]]] = {}
    hellos: dict[str, tuple[bool, dict[str, int]]] = {}
    byes: dict[str, dict[str, int]] = {}
    adverts: list[tuple[str, Message]] = []
    made: dict[int, ElectionAdvert] = {}
    for name, election_sends in sends:
        for to, message in election_sends:
            kind = type(message)
            if kind is Estimate:
                estimates.setdefault(to, []).append((name, message))  # type: ignore[arg-type]
            elif kind is Hello:
                reply, ids = hellos.get(to, (False, {}))
                hellos[to] = (reply or message.reply, {**ids, name: message.id})  # type: ignore[attr-defined]
            elif kind is Bye:
                byes.setdefault(to, {})[name] = message.id  # type: ignore[attr-defined]
            elif kind is Advert:
                wire = made.get(id(message))
                if wire is None:
                    wire = made[id(message)] = ElectionAdvert(name, message.id, message.endpoint,  # type: ignore[attr-defined]
                                                              message.origin, message.value)  # type: ignore[attr-defined]
                adverts.append((to, wire))
            else:
                raise TypeError(f"{kind.__name__} cannot go on the wire of protocol v5")
    wire_sends: list[tuple[str, Message]] = []
    shared: dict[tuple, Message] = {}
    for to, entries in estimates.items():
        key = tuple([id(message) for _, message in entries])
        wire = shared.get(key)
        if wire is None:
            wire = shared[key] = Estimates(endpoint, tuple(entries), members)
        wire_sends.append((to, wire))
    for to, (reply, ids) in hellos.items():
        key = ("hello", reply, *ids.items())
        wire = shared.get(key)
        if wire is None:
            wire = shared[key] = Greeting(endpoint, reply, ids)
        wire_sends.append((to, wire))
    wire_sends += adverts
    for to, ids in byes.items():
        key = ("bye", *ids.items())
        wire = shared.get(key)
        if wire is None:
            wire = shared[key] = Farewell(endpoint, ids)
        wire_sends.append((to, wire))
    return wire_sends
