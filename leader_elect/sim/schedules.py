"""Seeded random schedules of the real members on the virtual-time network, checked for safety.

One seed gives one schedule: a few members on a random connected topology, each ticking at
its own period, links with their own delays (so messages reorder), loss and duplication, and
a random sequence of crashes, restarts, graceful leaves, joins of new members, ID changes up
and down, partitions and heals, and stalls (a member stopped for a while that then resumes with
its old state). Half the members run work as `leader-elect run` does (``virtual.Work``), with a
lease and a stop that takes its time. ``explore`` runs a schedule and checks, after every 10 ms of
virtual time, the promises of a leader election (the safety ledger's, core/safety.py), in
every connected component that has been unchanged (same members, same IDs) for the grace
of staleness + window ticks of its slowest member (connected: by links not cut over which one
end holds the other as a neighbour, as the ledger reads a recording; a link whose HELLOs are
all lost connects no one until one gets through):

- ``split``: two members stable on different leaders;
- ``two-claims``: two members claiming ``is_leader``;
- ``departed``: a member stable on a leader that is no live member's ID (a departed member,
  an old ID, a value passed on the way);
- ``not-minimum``: a member stable on a live member that is not the component's minimum;

and, at every work's start (docs/SAFETY.md, "Never two at once"):

- ``two-works``: another member's work still alive, that member connected to the starter for at
  least TOGETHER_MS (no grace: it is the time the claim news needs to cross; only members apart
  for less, across a partition or a merge just made, may overlap, and their tokens order them);
- ``token``: a generation not above that of an earlier work that lived while its member and the
  starter had been connected that long.

And, for liveness, that SETTLE_MS after the last event (links healed) every component has one
stable leader, its minimum, claimed by exactly one member (``no-leader``).

With ``elections`` > 1 every member also takes part in more elections (``e1``, ``e2``...) over the same
links, each with IDs of its own, about a quarter of the members only relaying it; ID changes happen in
any election, and every promise above is checked in every election on its own (the work is the default
election's), with one more: ``relay-claims``, a relay claiming ``is_leader``. A component whose members
only relay an election must name no leader in it.

With ``expect`` every member runs ``--expect N`` (docs/SAFETY.md, "Partition-safe when asked"), N the
members the schedule starts with, and nobody new joins (restarts come back at their endpoint). The
promises are then the cluster's, not a component's, and checked with no grace at all:
``two-claims-anywhere``, two running members claiming ``is_leader`` in one election, whatever the links,
and ``two-works-anywhere``, a work starting while another member's lives, whatever the links; in every
component unchanged for the grace, ``minority-leads``: a member of a component of at most N/2 members
stable on a leader; and for liveness, after the settle, only a component of more than N/2 members has
its leader, and the others name none.

The same seed replays the same schedule exactly (one ``random.Random`` drives it all), so a
failing seed is one command away: ``leader-elect explore --seed N --verbose``.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Any

from ..core import defaults
from ..core.config import MemberConfig
from ..core.outputs import STABLE, Readout
from ..core.protocol import DEFAULT_ELECTION
from ..core.safety import components_of
from .virtual import Network, VirtualNet, Work

MS = 1_000_000
CHECK_EVERY_MS = 10
SETTLE_MS = 10_000  # after the last event, links healed: by then every component has its one leader
#: Members connected (by links over which they hear each other) this long have heard each other's claims:
#: a staleness of the slowest member's ticks, longer than claim news takes across the largest schedule.
TOGETHER_MS = defaults.STALENESS_TICKS * 13.0
KINDS = ("crash", "restart", "leave", "join", "set-id-down", "set-id-up", "partition", "heal", "stall")
KINDS_EXPECTED = tuple(kind for kind in KINDS if kind != "join")  # --expect: the cluster keeps its N members


@dataclass
class Violation:
    t_ms: float
    kind: str
    detail: str


@dataclass
class Outcome:
    seed: int
    members: int
    events: list[str] = field(default_factory=list)
    violations: list[Violation] = field(default_factory=list)
    checks: int = 0
    virtual_ms: float = 0.0
    delivered: int = 0

    @property
    def ok(self) -> bool:
        return not self.violations

    def replay_command(self) -> str:
        return f"leader-elect explore --seed {self.seed} --verbose"

    def to_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "ok": self.ok, "members": self.members, "events": self.events,
                "violations": [v.__dict__ for v in self.violations[:20]], "checks": self.checks,
                "virtual_ms": self.virtual_ms, "messages_delivered": self.delivered,
                "replay": self.replay_command()}


class _World:
    """The schedule's bookkeeping: who exists, their IDs, the seed links, the cut links."""

    def __init__(self, seed: int, elections: int = 1) -> None:
        self.rng = random.Random(seed)
        self.expect: int | None = None  # --expect N, set once the first members are in (``explore``)
        #: The other elections' names, and in each: its members' IDs, its relays, the IDs used.
        self.extra = tuple(f"e{j}" for j in range(1, elections))
        self.extra_ids: dict[str, dict[str, int]] = {name: {} for name in self.extra}
        self.relays: dict[str, set[str]] = {name: set() for name in self.extra}
        self.extra_used: dict[str, set[int]] = {name: set() for name in self.extra}
        self.net = VirtualNet(self.rng.getrandbits(64), Network(
            delay_min_ms=self.rng.uniform(0.05, 1.0), delay_max_ms=self.rng.uniform(1.0, 12.0),
            loss=self.rng.choice([0.0, 0.0, 0.05, 0.2]), duplicate=self.rng.choice([0.0, 0.0, 0.05])),
            work_stop_ms=self.rng.choice([0.0, 30.0, 400.0, 1500.0]), on_work_start=self._work_started)
        self.work_problems: list[tuple[int, str, str]] = []  # (virtual ns, kind, detail)
        self.together: dict[frozenset[str], int] = {}  # two members -> since when connected (virtual ns)
        self.ids: dict[str, int] = {}
        self.ticks_ms: dict[str, float] = {}
        self.links: set[frozenset[str]] = set()
        self.used_ids: set[int] = set()
        self.joined = 0
        self.groups: tuple[set[str], ...] | None = None

    def fresh_id(self, used: set[int] | None = None) -> int:
        used = self.used_ids if used is None else used
        while True:
            candidate = self.rng.randint(1, 60)
            if candidate not in used:
                used.add(candidate)
                return candidate

    def start(self, endpoint: str, member_id: int, seeds: tuple[str, ...]) -> None:
        lease = defaults.lease_ticks_for(defaults.STALENESS_TICKS) if self.rng.random() < 0.5 else None
        config = MemberConfig(member_id, endpoint, work_lease_ticks=lease, expect=self.expect)
        self.ids[endpoint] = member_id
        self.ticks_ms.setdefault(endpoint, self.rng.uniform(8.0, 13.0))
        others = {}
        for name in self.extra:  # a restarted member comes back as it was in the other elections
            ids = self.extra_ids[name]
            if endpoint not in ids:
                ids[endpoint] = self.fresh_id(self.extra_used[name])
                if self.rng.random() < 0.25:
                    self.relays[name].add(endpoint)
            others[name] = MemberConfig(ids[endpoint], endpoint, relay=endpoint in self.relays[name],
                                        expect=self.expect)
        self.net.add(config, seeds, tick_ms=self.ticks_ms[endpoint], elections=others)

    def election_ids(self, name: str) -> dict[str, int]:
        return self.ids if name == DEFAULT_ELECTION else self.extra_ids[name]

    def readout(self, endpoint: str, name: str) -> Readout:
        node = self.net.nodes[endpoint]
        return node.readout if name == DEFAULT_ELECTION else node.elections.member(name).readout

    def is_relay(self, endpoint: str, name: str) -> bool:
        return name != DEFAULT_ELECTION and endpoint in self.relays[name]

    def join(self) -> str:
        endpoint = f"tcp://sim-{self.joined}:7000"
        self.joined += 1
        others = [e for e, n in self.net.nodes.items() if n.alive]
        seeds = tuple(self.rng.sample(others, k=min(len(others), self.rng.randint(1, 2))))
        self.links.update(frozenset((endpoint, s)) for s in seeds)
        self.start(endpoint, self.fresh_id(), seeds)
        return endpoint

    def seeds_of(self, endpoint: str) -> tuple[str, ...]:
        return tuple(sorted(next(iter(link - {endpoint})) for link in self.links if endpoint in link))

    def live(self) -> list[str]:
        return sorted(e for e, n in self.net.nodes.items() if n.alive)

    def components(self, heard: bool = False, running: bool = False) -> list[set[str]]:
        """The live members joined by the links that are not cut; ``heard``: only by the links over which
        one end holds the other as a neighbour (it heard it within staleness), as the safety ledger
        of a recording reads them: a link whose HELLOs were all lost joins no one yet. ``running``: not
        the stalled members (nobody can read their frozen readouts, as if they had gone)."""
        live = self.live()
        if running:
            live = [e for e in live if self.net.nodes[e].stalled_until_ns <= self.net.now_ns]
        edges = [tuple(link) for link in self.links if link not in self.net.cut and
                 (not heard or self._heard(*link))]
        return components_of(live, edges)  # type: ignore[arg-type]

    def _work_started(self, work: Work) -> None:
        """The checks at a work's start: no other work alive in its component, and a greater token."""
        now = self.net.now_ns
        # Connected as the members know it (``heard``): a link just healed joins no one until a HELLO crosses
        # it, and until then each side is a partition of its own, whose leader's work is allowed and fenced.
        together_ns = int(TOGETHER_MS * MS)
        for other in self.net.works:
            if other is work or (other.endpoint == work.endpoint and other.generation == work.generation):
                continue  # the same claim's work started again (its lease ran out in a short stall)
            if self.expect is not None and other.endpoint != work.endpoint and other.alive(now):
                self.work_problems.append((now, "two-works-anywhere", f"{work.endpoint} (generation "
                                           f"{work.generation}) started while {other.endpoint}'s work lives"))
                continue
            since = self.together.get(frozenset((work.endpoint, other.endpoint)))
            if other.endpoint != work.endpoint and (since is None or since + together_ns > min(now, other.gone_ns)):
                continue  # apart, or not long enough while it lived: a partition's
            if other.alive(now):
                self.work_problems.append((now, "two-works", f"{work.endpoint} (generation {work.generation}) "
                                           f"started while {other.endpoint}'s work lives"))
            elif other.generation >= work.generation:
                self.work_problems.append((now, "token", f"{work.endpoint} started generation {work.generation}, "
                                           f"not above {other.endpoint}'s {other.generation}"))

    def note_together(self, stalled: set[str], groups: list[set[str]]) -> None:
        """Which members are connected now, since when: ``groups``, the components of the running members as they
        hear each other, and each of the ``stalled`` members with the members it is linked to and their groups.
        A stalled member relays nothing: it joins no two groups (two sides whose only path is a stopped process
        are apart, as across a cut, and each may lead; seed 100010 found the checker counting them together)."""
        now = self.net.now_ns
        pairs = {frozenset((a, b)) for group in groups for a in group for b in group if a < b}
        for s in stalled:  # with the running members it is linked to, their groups, and the stalled it is linked to
            linked = {e for link in self.links if s in link and link not in self.net.cut and self._heard(*link)
                      for e in link - {s}}
            reached = linked | {e for group in groups if group & linked for e in group}
            pairs |= {frozenset((s, e)) for e in reached}
        self.together = {pair: self.together.get(pair, now) for pair in pairs}

    def _heard(self, a: str, b: str) -> bool:
        nodes = self.net.nodes
        return nodes[a].alive and nodes[b].alive and \
            (b in nodes[a].member.neighbours or a in nodes[b].member.neighbours)


def _act(world: _World, kind: str) -> str | None:
    """Carry out one event of ``kind`` if it makes sense now; what happened, or None."""
    rng, net = world.rng, world.net
    live = world.live()
    dead = sorted(e for e, n in net.nodes.items() if not n.alive)
    running = [e for e in live if net.nodes[e].stalled_until_ns <= net.now_ns]  # a stopped process does nothing
    if kind == "leave" or kind.startswith("set-id"):
        live = running
    if kind in ("crash", "leave") and len(live) >= 2:
        victim = min(live, key=world.ids.get) if rng.random() < 0.6 else rng.choice(live)  # often the leader
        if kind == "crash":
            closes = rng.random() < 0.5  # a killed process (its kernel closes its links), or a dead host
            net.crash(victim, closes_links=closes)
            return f"crash {victim} (id {world.ids[victim]}{', links closed' if closes else ''})"
        net.leave(victim)
        return f"leave {victim} (id {world.ids[victim]})"
    if kind == "restart" and dead:
        back = rng.choice(dead)
        new_id = world.ids[back] if rng.random() < 0.5 else world.fresh_id()
        world.start(back, new_id, world.seeds_of(back))
        return f"restart {back} as id {new_id}"
    if kind == "join" and len(world.ids) < 9:
        endpoint = world.join()
        return f"join {endpoint} (id {world.ids[endpoint]}, seeds {world.seeds_of(endpoint)})"
    if kind.startswith("set-id") and live:
        name = rng.choice((DEFAULT_ELECTION, *world.extra)) if world.extra else DEFAULT_ELECTION
        ids = world.election_ids(name)
        live = [e for e in live if not world.is_relay(e, name)]  # a relay has no ID to change
        if not live:
            return None
        used = world.used_ids if name == DEFAULT_ELECTION else world.extra_used[name]
        who = min(live, key=ids.get) if rng.random() < 0.5 else rng.choice(live)
        old = ids[who]
        candidates = [i for i in range(1, 61) if i not in used and (i < old if kind == "set-id-down" else i > old)]
        if not candidates:
            return None
        new_id = rng.choice(candidates)
        used.add(new_id)
        ids[who] = new_id
        net.set_id(who, new_id, name)
        return f"set-id {who} {old} -> {new_id}" + (f" in {name}" if name != DEFAULT_ELECTION else "")
    if kind == "partition" and len(live) >= 2:
        shuffled = live[:]
        rng.shuffle(shuffled)
        cut = rng.randint(1, len(shuffled) - 1)
        groups = (set(shuffled[:cut]), set(shuffled[cut:]))
        net.partition(*groups)
        return f"partition {sorted(groups[0])} | {sorted(groups[1])}"
    if kind == "heal" and net.cut:
        net.heal()
        return "heal"
    if kind == "stall" and live:
        who = min(live, key=world.ids.get) if rng.random() < 0.6 else rng.choice(live)  # often the leader
        for_ms = rng.choice([rng.uniform(50, 240), rng.uniform(250, 800), rng.uniform(800, 4000)])
        net.stall(who, for_ms)
        return f"stall {who} (id {world.ids[who]}) for {for_ms:.0f} ms"
    return None


def _check(world: _World, now_ms: float, since: dict[frozenset, float], outcome: Outcome) -> dict[frozenset, float]:
    """The promises, in every component unchanged for its grace; returns the components' first-seen times.
    Notes who is connected to whom (``note_together``) on the way."""
    fresh: dict[frozenset, float] = {}
    now_ns = world.net.now_ns
    stalled = {e for e, node in world.net.nodes.items() if node.alive and node.stalled_until_ns > now_ns}
    heard = world.components(heard=True)
    running = world.components(heard=True, running=True) if stalled else heard  # as nobody can read a stalled one
    world.note_together(stalled, running)
    if world.expect is not None:
        for kind, detail in _cluster_problems(world):
            outcome.violations.append(Violation(now_ms, kind, detail))
    for component in running:
        key = frozenset((e, world.ids[e], *(world.extra_ids[n][e] for n in world.extra)) for e in component)
        fresh[key] = since.get(key, now_ms)
        slowest = max(world.ticks_ms[e] for e in component)
        grace = (defaults.STALENESS_TICKS + defaults.WINDOW) * slowest
        if now_ms - fresh[key] < grace:
            continue
        outcome.checks += 1
        for name in (DEFAULT_ELECTION, *world.extra):
            where = f" in {sorted(component)}" + (f", election {name}" if name != DEFAULT_ELECTION else "")
            for kind, detail in _problems(world, name, component):
                outcome.violations.append(Violation(now_ms, kind, detail + where))
    return fresh


def _cluster_problems(world: _World) -> list[tuple[str, str]]:
    """``--expect``: two running members claiming in one election, wherever they are (no grace)."""
    now_ns = world.net.now_ns
    running = [e for e in world.live() if world.net.nodes[e].stalled_until_ns <= now_ns]
    problems = []
    for name in (DEFAULT_ELECTION, *world.extra):
        claims = [e for e in running if world.readout(e, name).is_leader]
        if len(claims) > 1:
            where = "" if name == DEFAULT_ELECTION else f" in election {name}"
            problems.append(("two-claims-anywhere", f"{claims}{where}"))
    return problems


def _problems(world: _World, name: str, component: set[str]) -> list[tuple[str, str]]:
    """The broken promises of election ``name`` in one component: (kind, detail)."""
    ids = world.election_ids(name)
    live_ids = {ids[e] for e in world.live() if not world.is_relay(e, name)}
    readouts = {e: world.readout(e, name) for e in component}
    stable = {e: r.leader for e, r in readouts.items() if r.state == STABLE}
    candidates = [ids[e] for e in component if not world.is_relay(e, name)]
    minimum = min(candidates, default=None)
    problems = []
    if len(set(stable.values())) > 1:
        problems.append(("split", f"stable on {sorted(set(stable.values()))}"))
    claims = [e for e, r in readouts.items() if r.is_leader]
    if len(claims) > 1:
        problems.append(("two-claims", f"{claims}"))
    problems += [("relay-claims", f"{e} claims, a relay") for e in claims if world.is_relay(e, name)]
    if world.expect is not None and len(component) <= world.expect // 2 and stable:
        problems.append(("minority-leads", f"{sorted(stable)} stable in a component of {len(component)} of "
                                           f"{world.expect}"))
    for e, leader in sorted(stable.items()):
        if leader not in live_ids:
            problems.append(("departed", f"{e} stable on {leader}, no live member's ID"))
        elif leader != minimum:
            problems.append(("not-minimum", f"{e} stable on {leader}, component minimum {minimum}"))
    return problems


def _work_violations(world: _World, outcome: Outcome) -> None:
    for now_ns, kind, detail in world.work_problems:
        outcome.violations.append(Violation(now_ns / MS, kind, detail))
    world.work_problems.clear()


def explore(seed: int, max_virtual_s: float = 12.0, stop_after: int = 50, elections: int = 1,
            expect: bool = False) -> Outcome:
    """Generate schedule ``seed``, run it, and check it (module docstring); stop early once ``stop_after``
    promises are broken (a checker's own test needs only the first). ``elections``: how many each member
    takes part in (the default one and ``elections`` - 1 more); ``expect``: every member runs ``--expect``
    the number it starts with."""
    world = _World(seed, elections)
    count = world.rng.randint(2, 6)
    if expect:
        world.expect = count
    for _ in range(count):
        world.join()
    kinds = KINDS_EXPECTED if expect else KINDS
    outcome = Outcome(seed, len(world.ids))
    horizon_ms = world.rng.uniform(4.0, max_virtual_s) * 1000.0
    next_event_ms = world.rng.uniform(500.0, 3000.0)
    since: dict[frozenset, float] = {}
    now_ms = 0.0
    while now_ms < horizon_ms:
        now_ms += CHECK_EVERY_MS
        world.net.run_until(int(now_ms * MS))
        if now_ms >= next_event_ms:
            happened = _act(world, world.rng.choice(kinds))
            if happened:
                outcome.events.append(f"{now_ms:.0f} ms: {happened}")
            next_event_ms = now_ms + world.rng.choice([world.rng.uniform(50, 700), world.rng.uniform(700, 4000)])
        since = _check(world, now_ms, since, outcome)
        _work_violations(world, outcome)
        if len(outcome.violations) >= stop_after:
            break
    # Liveness: heal, let it settle, and ask every component for its one stable leader.
    world.net.heal()
    settle_until = now_ms + SETTLE_MS
    while now_ms < settle_until and len(outcome.violations) < stop_after:
        now_ms += CHECK_EVERY_MS
        world.net.run_until(int(now_ms * MS))
        since = _check(world, now_ms, since, outcome)
        _work_violations(world, outcome)
    for component in world.components():
        for name in (DEFAULT_ELECTION, *world.extra):
            readouts = [world.readout(e, name) for e in component]
            ids = world.election_ids(name)
            minimum = min((ids[e] for e in component if not world.is_relay(e, name)), default=None)
            where = "" if name == DEFAULT_ELECTION else f" in election {name}"
            if minimum is None:  # relays only: nobody may lead
                if any(r.state == STABLE or r.is_leader for r in readouts):
                    outcome.violations.append(Violation(now_ms, "relay-claims", f"{sorted(component)} relays only, "
                                                        f"but a leader is named{where}"))
            elif world.expect is not None and len(component) <= world.expect // 2:  # a minority: nobody leads
                if any(r.state == STABLE or r.is_leader for r in readouts):
                    outcome.violations.append(Violation(now_ms, "minority-leads", f"{sorted(component)}, a minority "
                                                        f"of {world.expect}, names a leader{where}"))
            elif not all(r.state == STABLE and r.leader == minimum for r in readouts) or \
                    sum(r.is_leader for r in readouts) != 1:
                outcome.violations.append(Violation(now_ms, "no-leader", f"{sorted(component)} not all stable on "
                                                    f"{minimum}{where} {SETTLE_MS / 1000:g} s after the last event"))
    outcome.virtual_ms = now_ms
    outcome.delivered = world.net.delivered
    return outcome
