"""Scenarios: members, communication structure, timed events, horizon (docs/SCENARIOS.md).

A scenario is parsed strictly (unknown keys, members or event kinds are errors)
and checked phase by phase: after the events of each iteration are applied, every
present member must satisfy the paper's parameter rules and every network must be
I*-connected. Conventions (issue 2):

- an event at iteration t takes effect before x^{t+1} is computed from x^t;
- a member that joins at t has x^t = its initial value (default M_i);
- a member that leaves at t is absent from x^t on;
- events change parameters and links, never the estimate of a member that stays;
- h is evaluated at the global iteration t.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import law, topology
from .errors import ParameterError, ScenarioError
from .excitation import Excitation, excitation_from_dict

EVENT_KINDS = ("join", "leave", "crash", "set", "topology")
MEMBER_KEYS = {"name", "M", "mu", "k", "kappa", "h", "x0", "network"}
DEFAULT_KEYS = {"mu", "k", "kappa", "h", "network"}
SETTABLE_KEYS = {"M", "mu", "k", "h"}
TOP_KEYS = {"name", "description", "horizon", "defaults", "members", "topology", "events", "cluster"}


class ZeroExcitationWarning(UserWarning):
    """A periodic excitation never switches on: that member never excites."""


@dataclass(frozen=True)
class MemberSpec:
    """One member's parameters; ``x0`` is its initial (or joining) estimate.

    The gain is either fixed (``k``) or, as in the member daemons, recomputed from the
    neighbour count of every phase (``kappa``: k = kappa / |N_i|).
    """

    name: str
    M: float
    mu: float
    k: float | None
    h: Excitation
    x0: float | None = None
    network: str = "main"
    kappa: float | None = None

    @property
    def initial_estimate(self) -> float:
        return self.M if self.x0 is None else self.x0


@dataclass(frozen=True)
class Event:
    """A timed change. ``kind`` is one of EVENT_KINDS."""

    t: int
    kind: str
    member: str | None = None
    spec: MemberSpec | None = None
    links: tuple[str, ...] = ()
    changes: Mapping[str, Any] = field(default_factory=dict)
    structure: Mapping[str, frozenset[str]] | None = None


@dataclass(frozen=True)
class Phase:
    """The network in force from iteration ``start`` until the next phase."""

    start: int
    members: Mapping[str, MemberSpec]
    structure: Mapping[str, frozenset[str]]
    joins: Mapping[str, float]
    leaves: frozenset[str]

    def gain(self, name: str) -> float:
        """k_i in force: the fixed k, or kappa / |N_i| for the neighbours of this phase."""
        spec = self.members[name]
        if spec.k is not None:
            return spec.k
        assert spec.kappa is not None
        return spec.kappa / max(1, len(self.structure[name]))

    def mstar(self, network: str) -> float:
        return min(m.M for m in self.members.values() if m.network == network)

    def networks(self) -> list[str]:
        return sorted({m.network for m in self.members.values()})


@dataclass(frozen=True)
class Scenario:
    name: str
    horizon: int
    members: tuple[MemberSpec, ...]
    structure: Mapping[str, frozenset[str]]
    events: tuple[Event, ...] = ()
    description: str = ""
    source: str = "<scenario>"
    cluster: Mapping[str, Any] = field(default_factory=dict)

    def all_members(self) -> list[MemberSpec]:
        """Every member that is ever present, initial ones first, in order of appearance."""
        seen = {m.name: m for m in self.members}
        for event in self.events:
            if event.kind == "join" and event.spec is not None and event.spec.name not in seen:
                seen[event.spec.name] = event.spec
        return list(seen.values())

    def phases(self) -> list[Phase]:
        """Apply the events in time order and check every resulting phase."""
        return build_phases(self)


def check_phase(phase: Phase) -> None:
    """The paper's rules for every present member, and I*-connectedness per network."""
    for spec in phase.members.values():
        try:
            law.check_value_bounds(spec.name, spec.M, spec.mu)
            if spec.kappa is not None and not 0 < spec.kappa <= 1:
                raise ParameterError(f"kappa = {spec.kappa!r} must be in (0, 1] (k_i = kappa/|N_i|)", spec.name)
            law.check_gain(spec.name, phase.gain(spec.name), len(phase.structure[spec.name]))
            law.check_estimate(spec.name, spec.initial_estimate)
        except ParameterError as error:
            raise ParameterError(error.rule, error.member, phase.start) from None
    for network in phase.networks():
        names = [n for n, m in phase.members.items() if m.network == network]
        sub = {n: phase.structure[n] for n in names}
        for n in names:
            foreign = sorted(j for j in sub[n] if phase.members[j].network != network)
            if foreign:
                raise ParameterError(f"links to {foreign} of another network", n, phase.start)
        mstar = phase.mstar(network)
        holders = [n for n in names if phase.members[n].M == mstar]
        if not topology.is_connected_from(sub, holders):
            raise ParameterError(
                f"network {network!r} is not I*-connected (paper Definition 2) from the minimum holder(s) "
                f"{holders}: some members never hear of M* = {mstar!r}",
                None,
                phase.start,
            )


def build_phases(scenario: Scenario) -> list[Phase]:
    members = {m.name: m for m in scenario.members}
    structure: dict[str, frozenset[str]] = dict(scenario.structure)
    by_time: dict[int, list[Event]] = {}
    for event in scenario.events:
        by_time.setdefault(event.t, []).append(event)
    phases = []
    for t in sorted(set(by_time) | {0}):
        joins = {m.name: m.initial_estimate for m in scenario.members} if t == 0 else {}
        leaves: set[str] = set()
        for event in by_time.get(t, []):
            _apply(event, members, structure, joins, leaves)
        phases.append(Phase(t, dict(members), dict(structure), joins, frozenset(leaves)))
    for phase in phases:
        check_phase(phase)
    return phases


def _apply(event: Event, members: dict[str, MemberSpec], structure: dict[str, frozenset[str]],
           joins: dict[str, float], leaves: set[str]) -> None:
    if event.kind == "join":
        spec = event.spec
        assert spec is not None
        if spec.name in members:
            raise ParameterError("joins but is already present", spec.name, event.t)
        unknown = [j for j in event.links if j not in members]
        if unknown:
            raise ParameterError(f"links to unknown or absent member(s) {unknown}", spec.name, event.t)
        members[spec.name] = spec
        structure[spec.name] = frozenset(event.links)
        for j in event.links:
            structure[j] = structure[j] | {spec.name}
        joins[spec.name] = spec.initial_estimate
        leaves.discard(spec.name)
    elif event.kind in ("leave", "crash"):
        name = event.member
        if name not in members:
            raise ParameterError("leaves but is not present", name, event.t)
        del members[name]
        del structure[name]
        for j in structure:
            structure[j] = structure[j] - {name}
        joins.pop(name, None)
        leaves.add(name)
    elif event.kind == "set":
        name = event.member
        if name not in members:
            raise ParameterError("is changed but is not present", name, event.t)
        members[name] = dataclasses.replace(members[name], **dict(event.changes))
    elif event.kind == "topology":
        assert event.structure is not None
        named = {n for n, heard in event.structure.items() if heard}
        named |= {j for heard in event.structure.values() for j in heard}
        absent = sorted(named - set(members))
        if absent:
            raise ParameterError(f"topology names member(s) {absent} that are not present", None, event.t)
        structure.clear()
        structure.update({n: event.structure.get(n, frozenset()) for n in members})


def _warn_zero_excitation(phase: Phase, scenario: Scenario) -> None:
    for spec in phase.members.values():
        if spec.h.periodic and spec.h.is_identically_zero() and (phase.start == 0 or spec.name in phase.joins):
            warnings.warn(
                f"{scenario.source}: member {spec.name!r}: excitation {spec.h.describe()} is identically zero "
                "at integer iterations; this member never excites",
                ZeroExcitationWarning,
                stacklevel=3,
            )


# ---------------------------------------------------------------------------
# Parsing


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a TOML scenario; every problem is a ScenarioError naming the file."""
    source = str(path)
    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except FileNotFoundError:
        raise ScenarioError(source, "no such file") from None
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(source, f"TOML syntax error: {error}") from None
    except OSError as error:
        raise ScenarioError(source, f"cannot read: {error.strerror}") from None
    return scenario_from_dict(data, source)


def scenario_from_dict(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    try:
        scenario = _parse(data, source)
        for phase in scenario.phases():
            _warn_zero_excitation(phase, scenario)
    except ParameterError as error:
        raise ScenarioError(source, str(error)) from None
    return scenario


def _reject_unknown(table: Mapping[str, Any], allowed: set[str], where: str, member: str | None = None) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ParameterError(f"unknown key(s) {unknown} in {where}; allowed: {sorted(allowed)}", member)


def _name(value: Any, where: str) -> str:
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise ParameterError(f"member name in {where} must be a string, got {value!r}")
    return str(value)


def _parse(data: Mapping[str, Any], source: str) -> Scenario:
    _reject_unknown(data, TOP_KEYS, "the top level")
    horizon = data.get("horizon")
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ParameterError(f"horizon must be an integer >= 1, got {horizon!r}")
    defaults = data.get("defaults", {})
    _reject_unknown(defaults, DEFAULT_KEYS, "[defaults]")
    raw_members = data.get("members")
    if not isinstance(raw_members, list) or not raw_members:
        raise ParameterError("a scenario needs at least one [[members]] table")
    members = [_member(raw, defaults, "[[members]]") for raw in raw_members]
    names = [m.name for m in members]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ParameterError(f"member name(s) {duplicates} defined twice")
    known = set(names)
    structure = _structure(data.get("topology", {}), names, "[topology]")
    events: list[Event] = []
    raw_events = data.get("events", [])
    if not isinstance(raw_events, list):
        raise ParameterError("events must be an array of tables [[events]]")
    last_t = 0
    for raw in raw_events:
        event = _event(raw, defaults, known, horizon)
        if event.t < last_t:
            raise ParameterError(f"events must be in time order: t = {event.t} after t = {last_t}")
        last_t = event.t
        if event.spec is not None:
            known.add(event.spec.name)
        events.append(event)
    return Scenario(
        name=str(data.get("name", Path(source).stem)),
        horizon=horizon,
        members=tuple(members),
        structure=structure,
        events=tuple(events),
        description=str(data.get("description", "")),
        source=source,
        cluster=_table(data.get("cluster", {}), "[cluster]"),
    )


def _table(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ParameterError(f"{where} must be a table")
    return dict(value)


def _number(value: Any, key: str, member: str | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{key} must be a number, got {value!r}", member)
    if not math.isfinite(float(value)):
        raise ParameterError(f"{key} = {value!r} is not finite", member)
    return float(value)


def _excitation(value: Any, member: str | None) -> Excitation:
    try:
        return excitation_from_dict(value)
    except ParameterError as error:
        raise ParameterError(error.rule, member) from None
    except TypeError as error:
        raise ParameterError(f"bad excitation {value!r}: {error}", member) from None


def _member(raw: Any, defaults: Mapping[str, Any], where: str, extra: set[str] = frozenset()) -> MemberSpec:  # type: ignore[assignment]
    if not isinstance(raw, Mapping):
        raise ParameterError(f"{where} entries must be tables")
    name = _name(raw.get("name"), where)
    table = {k: v for k, v in raw.items() if k not in extra}
    _reject_unknown(table, MEMBER_KEYS, where, name)
    merged = {**defaults, **table}
    for key in ("M", "mu", "h"):
        if key not in merged:
            raise ParameterError(f"missing {key} (give it in the member or in [defaults])", name)
    gain_source = next((src for src in (table, defaults) if "k" in src or "kappa" in src), None)
    if gain_source is None:
        raise ParameterError("missing k (or kappa, for k = kappa/|N_i|) in the member or in [defaults]", name)
    fixed = "k" in gain_source
    x0 = merged.get("x0")
    return MemberSpec(
        name=name,
        M=_number(merged["M"], "M", name),
        mu=_number(merged["mu"], "mu", name),
        k=_number(gain_source["k"], "k", name) if fixed else None,
        kappa=None if fixed else _number(gain_source["kappa"], "kappa", name),
        h=_excitation(merged["h"], name),
        x0=None if x0 is None else _number(x0, "x0", name),
        network=str(merged.get("network", "main")),
    )


def _structure(raw: Any, names: list[str], where: str) -> dict[str, frozenset[str]]:
    if not isinstance(raw, Mapping):
        raise ParameterError(f"{where} must be a table with edges or neighbourhoods")
    _reject_unknown(raw, {"edges", "neighbourhoods", "t", "kind"}, where)
    known = set(names)
    if "edges" in raw and "neighbourhoods" in raw:
        raise ParameterError(f"{where}: give edges or neighbourhoods, not both")
    if "neighbourhoods" in raw:
        hoods = raw["neighbourhoods"]
        if not isinstance(hoods, Mapping):
            raise ParameterError(f"{where}: neighbourhoods must be a table of member = [members]")
        parsed: dict[str, list[str]] = {}
        for member, listed in hoods.items():
            if member not in known:
                raise ParameterError(f"unknown member in {where} neighbourhoods", member)
            if not isinstance(listed, list):
                raise ParameterError(f"neighbourhood in {where} must be a list", member)
            parsed[member] = [_known(_name(j, where), known, where) for j in listed]
        return topology.from_neighbourhoods(names, parsed)
    edges = raw.get("edges", [])
    if not isinstance(edges, list):
        raise ParameterError(f"{where}: edges must be a list of [a, b] pairs")
    pairs = []
    for edge in edges:
        if not isinstance(edge, list) or len(edge) != 2:
            raise ParameterError(f"{where}: edge {edge!r} must be a pair [a, b]")
        pairs.append((_known(_name(edge[0], where), known, where), _known(_name(edge[1], where), known, where)))
    return topology.from_edges(names, pairs)


def _known(name: str, known: set[str], where: str) -> str:
    if name not in known:
        raise ParameterError(f"unknown member in {where}", name)
    return name


def _event(raw: Any, defaults: Mapping[str, Any], known: set[str], horizon: int) -> Event:
    if not isinstance(raw, Mapping):
        raise ParameterError("[[events]] entries must be tables")
    t = raw.get("t")
    if isinstance(t, bool) or not isinstance(t, int) or t < 0:
        raise ParameterError(f"event time t must be an integer >= 0, got {t!r}")
    if t >= horizon:
        raise ParameterError(f"event at t = {t} is at or after the horizon {horizon}")
    kind = raw.get("kind")
    if kind not in EVENT_KINDS:
        raise ParameterError(f"unknown event kind {kind!r} at t = {t}; known: {', '.join(EVENT_KINDS)}")
    if kind == "join":
        spec = _member(raw, defaults, f"join event at t = {t}", extra={"t", "kind", "links"})
        links = raw.get("links", [])
        if not isinstance(links, list):
            raise ParameterError("links must be a list of member names", spec.name)
        return Event(t, kind, spec.name, spec=spec, links=tuple(_name(j, "links") for j in links))
    if kind in ("leave", "crash"):
        _reject_unknown(raw, {"t", "kind", "member"}, f"{kind} event at t = {t}")
        member = _known(_name(raw.get("member"), f"{kind} event"), known, f"{kind} event at t = {t}")
        return Event(t, kind, member)
    if kind == "set":
        member = _known(_name(raw.get("member"), "set event"), known, f"set event at t = {t}")
        _reject_unknown(raw, SETTABLE_KEYS | {"t", "kind", "member"}, f"set event at t = {t}", member)
        changes: dict[str, Any] = {}
        for key in SETTABLE_KEYS & set(raw):
            changes[key] = _excitation(raw[key], member) if key == "h" else _number(raw[key], key, member)
        if not changes:
            raise ParameterError(f"set event at t = {t} changes nothing (give M, mu, k or h)", member)
        return Event(t, kind, member, changes=changes)
    names = sorted(known)
    return Event(t, kind, structure=_structure(raw, names, f"topology event at t = {t}"))
