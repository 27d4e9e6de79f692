"""Simulator throughput: agent-updates and edge-updates per second.

Sparse random graph with average degree about 6 (3N random undirected pairs),
constant excitation, admissible k_i = 0.9/|N_i|. Prints a table; asserts nothing.

    python benchmarks/simulator.py [--sizes 10000 100000 1000000] [--steps 50]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp

from leader_elect.core.excitation import Constant
from leader_elect.sim.arrays import ExcitationBank, NetworkArrays


def random_network(n: int, rng: np.random.Generator) -> NetworkArrays:
    a = rng.integers(0, n, size=3 * n)
    b = rng.integers(0, n, size=3 * n)
    keep = a != b
    rows = np.concatenate([a[keep], b[keep]])
    cols = np.concatenate([b[keep], a[keep]])
    adjacency = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    adjacency.data[:] = 1.0  # merge duplicate pairs into one link
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    M = rng.permutation(n).astype(float) + 1
    k = np.where(degree > 0, 0.9 / np.maximum(degree, 1), 0.5)
    bank = ExcitationBank([Constant(1e-3)] * n)
    return NetworkArrays(np.ones(n, dtype=bool), M, np.full(n, 0.5), k, adjacency.indptr, adjacency.indices, bank)


def measure(n: int, steps: int, seed: int = 0) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    network = random_network(n, rng)
    x = rng.uniform(0.5, n, size=n)
    network.excited_step(x, 0)  # warm-up
    started = time.perf_counter()
    for t in range(steps):
        x = network.excited_step(x, t)
    elapsed = time.perf_counter() - started
    edges = network.indices.size
    return {"n": n, "edges": edges, "steps": steps, "seconds": elapsed,
            "agent_updates_per_s": n * steps / elapsed, "edge_updates_per_s": edges * steps / elapsed}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args()
    print(f"{'N':>10} {'edges (directed)':>17} {'steps':>6} {'agent-upd/s':>13} {'edge-upd/s':>13}")
    for n in args.sizes:
        row = measure(n, args.steps)
        print(f"{n:>10} {row['edges']:>17} {row['steps']:>6} {row['agent_updates_per_s']:>13.3e} "
              f"{row['edge_updates_per_s']:>13.3e}", flush=True)


if __name__ == "__main__":
    main()
