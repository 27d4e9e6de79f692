"""The safety ledger: how long the promises of a leader election were broken, from what members report.

Fed one sample at a time (the harness polls every live member and knows which members are
connected), it sums three times:

(a) ``two_claims_s``: two live members of one connected component both claim ``is_leader``;
(b) ``wrong_stable_s``: a member reports ``stable`` with a leader that is not a live member,
    or not the minimum ID of its component, once that component has been unchanged for
    ``grace_s`` (a departed leader cannot be noticed before its neighbours expire it, so the
    grace is staleness plus the readout window: docs/OPERATIONS.md); ``departed_stable_s`` is the
    part of it in which the leader named is no live member at all;
(c) ``longest_leaderless_s``: the longest stretch in which a component did not have one stable
    leader (every member stable on the same leader, exactly one claiming it);
(d) ``two_commands_s``: two live `run` commands of members of one connected component, when the
    harness counts them (``commands``): the promise an application buys (docs/SAFETY.md, "Never two
    at once"), with no grace.

A sample's state is taken to hold from the previous sample to it. Pure: no clock, no sockets.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

View = Mapping[str, Any]  # a LEADER? reply's data: leader, state, is_leader (None: no answer)


@dataclass
class SafetyLedger:
    grace_s: float
    two_claims_s: float = 0.0
    wrong_stable_s: float = 0.0
    departed_stable_s: float = 0.0
    longest_leaderless_s: float = 0.0
    two_commands_s: float = 0.0
    samples: int = 0
    _last_t: float | None = None
    _since: dict[frozenset, float] = field(default_factory=dict)  # component (with IDs) -> unchanged since
    _leaderless: dict[frozenset, float] = field(default_factory=dict)  # component -> current stretch

    def observe(self, t: float, components: Iterable[Iterable[Hashable]], ids: Mapping[Hashable, int],
                views: Mapping[Hashable, View | None], commands: Mapping[Hashable, int] | None = None) -> None:
        """``components``: the live members, grouped by who can reach whom; ``ids``: each one's current ID;
        ``commands``: how many live `run` commands each member has (None: not counted)."""
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        self.samples += 1
        live = set(ids.values())
        since: dict[frozenset, float] = {}
        leaderless: dict[frozenset, float] = {}
        two_claims = wrong = departed = two_commands = False
        for component in components:
            members = sorted(component, key=repr)
            if commands is not None and sum(commands.get(m, 0) for m in members) >= 2:
                two_commands = True
            key = frozenset((m, ids[m]) for m in members)
            since[key] = self._since.get(key, t)
            answered = [views.get(m) for m in members]
            if sum(1 for v in answered if v is not None and v.get("is_leader")) >= 2:
                two_claims = True
            minimum = min(ids[m] for m in members)
            if t - since[key] >= self.grace_s:
                named = [v.get("leader") for v in answered if v is not None and v.get("state") == "stable"]
                wrong = wrong or any(leader != minimum for leader in named)
                departed = departed or any(leader not in live for leader in named)
            if one_stable_leader(answered):
                continue
            leaderless[key] = self._leaderless.get(key, 0.0) + dt
            self.longest_leaderless_s = max(self.longest_leaderless_s, leaderless[key])
        self.two_claims_s += dt if two_claims else 0.0
        self.two_commands_s += dt if two_commands else 0.0
        self.wrong_stable_s += dt if wrong else 0.0
        self.departed_stable_s += dt if departed else 0.0
        self._since, self._leaderless = since, leaderless

    def to_dict(self) -> dict[str, Any]:
        return {"two_claims_s": self.two_claims_s, "two_commands_s": self.two_commands_s,
                "wrong_stable_s": self.wrong_stable_s,
                "departed_stable_s": self.departed_stable_s,
                "longest_leaderless_s": self.longest_leaderless_s, "grace_s": self.grace_s,
                "samples": self.samples}


def one_stable_leader(views: Iterable[View | None]) -> bool:
    """Every member answered, stable, on one leader, and exactly one of them claims it."""
    views = list(views)
    if not views or any(v is None or v.get("state") != "stable" for v in views):
        return False
    return len({v["leader"] for v in views}) == 1 and sum(1 for v in views if v["is_leader"]) == 1  # type: ignore[index]


def components_of(members: Iterable[Hashable], edges: Iterable[tuple[Hashable, Hashable]]) -> list[set[Hashable]]:
    """Connected components of the live ``members`` over the links ``edges`` between them."""
    alive = set(members)
    neighbours: dict[Hashable, set[Hashable]] = {m: set() for m in alive}
    for a, b in edges:
        if a in alive and b in alive:
            neighbours[a].add(b)
            neighbours[b].add(a)
    seen: set[Hashable] = set()
    result = []
    for start in sorted(alive, key=repr):
        if start in seen:
            continue
        component, todo = set(), [start]
        while todo:
            node = todo.pop()
            if node not in component:
                component.add(node)
                todo.extend(neighbours[node] - component)
        seen |= component
        result.append(component)
    return result
