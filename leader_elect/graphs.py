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
