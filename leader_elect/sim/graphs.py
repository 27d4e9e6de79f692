"""Seeded generators of connected undirected topologies, as edge lists of member names.

Shared by the tests, the benchmarks and the tuner so that every one of them talks
about the same graphs. Pure: a ``numpy.random.Generator`` in, edges out.
"""

from __future__ import annotations

import numpy as np

Edges = list[tuple[str, str]]


def names(n: int) -> list[str]:
    return [str(i + 1) for i in range(n)]


def ring(n: int) -> Edges:
    return [(str(i + 1), str((i + 1) % n + 1)) for i in range(n)] if n > 2 else path(n)


def path(n: int) -> Edges:
    return [(str(i + 1), str(i + 2)) for i in range(n - 1)]


def grid(rows: int, cols: int) -> Edges:
    def node(r: int, c: int) -> str:
        return str(r * cols + c + 1)

    edges = [(node(r, c), node(r, c + 1)) for r in range(rows) for c in range(cols - 1)]
    edges += [(node(r, c), node(r + 1, c)) for r in range(rows - 1) for c in range(cols)]
    return edges


def random_connected(n: int, extra_edges: int, rng: np.random.Generator) -> Edges:
    """A random spanning tree (each node links to an earlier one) plus random extra edges."""
    order = rng.permutation(n)
    chosen: set[tuple[int, int]] = set()
    for position in range(1, n):
        a, b = int(order[position]), int(order[rng.integers(0, position)])
        chosen.add((min(a, b), max(a, b)))
    attempts = 0
    while len(chosen) < n - 1 + extra_edges and attempts < 100 * (extra_edges + 1):
        attempts += 1
        a, b = (int(v) for v in rng.integers(0, n, size=2))
        if a != b:
            chosen.add((min(a, b), max(a, b)))
    return [(str(a + 1), str(b + 1)) for a, b in sorted(chosen)]


def random_geometric(n: int, rng: np.random.Generator, radius: float | None = None) -> Edges:
    """Points uniform in the unit square, linked within ``radius``; redrawn until connected."""
    radius = radius if radius is not None else 1.6 * np.sqrt(np.log(n) / (np.pi * n))
    for _ in range(1000):
        points = rng.random((n, 2))
        distance = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n) if distance[i, j] <= radius]
        edges = [(str(i + 1), str(j + 1)) for i, j in pairs]
        if _connected(n, edges):
            return edges
    raise ValueError(f"no connected geometric graph with n={n}, radius={radius}")


def random_regular(n: int, degree: int, rng: np.random.Generator) -> Edges:
    """A connected simple random ``degree``-regular graph (configuration model with retries)."""
    if n * degree % 2:
        raise ValueError("n * degree must be even")
    for _ in range(1000):
        stubs = rng.permutation(np.repeat(np.arange(n), degree))
        pairs = {(min(a, b), max(a, b)) for a, b in zip(stubs[::2], stubs[1::2], strict=True)}
        if len(pairs) == n * degree // 2 and all(a != b for a, b in pairs):
            edges = [(str(a + 1), str(b + 1)) for a, b in sorted(pairs)]
            if _connected(n, edges):
                return edges
    raise ValueError(f"no simple connected {degree}-regular graph on {n} nodes found")


def star_of_paths(arms: int, length: int) -> Edges:
    """A hub (member 1) with ``arms`` paths of ``length`` members each: diameter 2 * length."""
    edges = []
    for arm in range(arms):
        previous = "1"
        for step in range(length):
            node = str(2 + arm * length + step)
            edges.append((previous, node))
            previous = node
    return edges


def _connected(n: int, edges: Edges) -> bool:
    neighbours: dict[str, set[str]] = {str(i + 1): set() for i in range(n)}
    for a, b in edges:
        neighbours[a].add(b)
        neighbours[b].add(a)
    seen, stack = {"1"}, ["1"]
    while stack:
        for nxt in neighbours[stack.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return len(seen) == n
