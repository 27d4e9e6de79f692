"""Communication structures (paper Definition 1) and I-connectedness (Definition 2).

A structure maps each member to the set of members it hears from, [i] minus i.
Undirected edges give a symmetric structure; explicit neighbourhoods may be
directed, exactly as the paper allows.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

Structure = dict[str, frozenset[str]]


def from_edges(members: Iterable[str], edges: Iterable[tuple[str, str]]) -> Structure:
    """Symmetric structure: i hears j and j hears i for every edge (i, j)."""
    heard: dict[str, set[str]] = {m: set() for m in members}
    for a, b in edges:
        if a != b:
            heard[a].add(b)
            heard[b].add(a)
    return {m: frozenset(s) for m, s in heard.items()}


def from_neighbourhoods(members: Iterable[str], neighbourhoods: Mapping[str, Iterable[str]]) -> Structure:
    """Structure from explicit [i]; a member may list itself (the paper's i in [i])."""
    heard: dict[str, set[str]] = {m: set() for m in members}
    for member, listed in neighbourhoods.items():
        heard[member].update(j for j in listed if j != member)
    return {m: frozenset(s) for m, s in heard.items()}


def is_connected_from(structure: Mapping[str, frozenset[str]], sources: Iterable[str]) -> bool:
    """Definition 2: [I]^n = N for some n <= N, with [I]^n = union of [j], j in [I]^(n-1)."""
    reached = set(sources)
    frontier = set(reached)
    while frontier:
        grown = set()
        for j in frontier:
            grown |= structure.get(j, frozenset())
        frontier = grown - reached
        reached |= frontier
    return reached >= set(structure)


def connected_without(members: Iterable[str], edges: Iterable[tuple[str, str]], gone: str) -> bool:
    """True when the members other than ``gone`` stay connected by the edges that do not touch it.

    A leaving member that splits the rest would leave each part with its own minimum, so
    benchmarks pick their leavers with this.
    """
    rest = [m for m in members if m != gone]
    kept = [e for e in edges if gone not in e]
    return not rest or is_connected_from(from_edges(rest, kept), rest[:1])


def diameter(structure: Mapping[str, frozenset[str]]) -> int:
    """Longest shortest path (hops) over a connected structure, by breadth-first search."""
    longest = 0
    for start in structure:
        seen = {start: 0}
        queue = [start]
        for node in queue:
            for nxt in structure[node]:
                if nxt not in seen:
                    seen[nxt] = seen[node] + 1
                    queue.append(nxt)
        longest = max(longest, max(seen.values()))
    return longest
