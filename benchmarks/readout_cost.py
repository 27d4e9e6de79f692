"""Where failover time goes: the estimates being right versus the readout saying so.

The members' own state machines (leader_elect.sim.members) in synchronous rounds, daemon
defaults. From a converged cluster the leader (ID 1, given to a member whose loss does not split the
network) vanishes; printed per topology: the
round from which every survivor's floor(x + 1e-9) names the new minimum and keeps naming
it (what the excitation suite counts; HOLD rounds), the round at which every survivor's readout
says ``stable`` with it (what an operator sees; before the estimates are right when they
overshoot, and then the readout share is negative), and the member-rounds in which some member
still read the departed leader as stable (bounded by staleness plus the news travelling).
Exact and independent of the machine's load. Asserts nothing.

    python benchmarks/readout_cost.py [--seeds 3] [--rules 3 4]
"""

from __future__ import annotations

import argparse
import math
import random
import statistics

import numpy as np

from leader_elect.core import topology
from leader_elect.core.outputs import STABLE
from leader_elect.core.rules import CURRENT_RULES
from leader_elect.sim import graphs
from leader_elect.sim.members import MemoryNet

LIMIT = 20_000
HOLD = 200  # rounds the estimates must stay right to count as right


def failover(edges: graphs.Edges, n: int, seed: int, rules: int = CURRENT_RULES) -> tuple[int | None, int | None, int]:
    names = graphs.names(n)
    ids = list(range(1, n + 1))
    random.Random(seed).shuffle(ids)
    id_of = dict(zip(names, ids, strict=True))
    # The leader must be able to leave without splitting the rest (else each part elects its own).
    holder = next(m for m in names if id_of[m] == 1)
    leaver = next(m for m in [holder, *names] if topology.connected_without(names, edges, m))
    id_of[holder], id_of[leaver] = id_of[leaver], id_of[holder]
    net, endpoint = MemoryNet.from_edges(edges, id_of, rules=rules)
    net.settle(1, LIMIT)
    leader = next(m for m in names if id_of[m] == 1)
    net.remove(endpoint[leader])
    right_since: int | None = None
    stable_at: int | None = None
    stale = 0
    for t in range(1, LIMIT):
        net.round()
        if all(math.floor(m.x + 1e-9) == 2 for m in net.members.values()):
            right_since = t if right_since is None else right_since
        else:
            right_since = None
        stale += sum(1 for m in net.members.values() if m.readout.state == STABLE and m.readout.leader == 1)
        if stable_at is None and net.stable_on(2):
            stable_at = t
        # The readout may say stable before every estimate is in 2's integer (it does not wait for an
        # overshoot to come back): run on until the estimates have been right for HOLD rounds too.
        if stable_at is not None and right_since is not None and t - right_since >= HOLD:
            return right_since, stable_at, stale
    return right_since, stable_at, stale


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--rules", type=int, nargs="+", default=[CURRENT_RULES],
                        help="the members' rules (member.py RULES), one table each")
    args = parser.parse_args()
    rng = np.random.default_rng(2)
    tops = {"ring16": (graphs.ring(16), 16), "random16": (graphs.random_connected(16, 8, rng), 16),
            "grid8x8": (graphs.grid(8, 8), 64), "rgg64": (graphs.random_geometric(64, rng), 64)}
    for rules in args.rules:
        table(tops, args.seeds, rules)


def table(tops: dict, seeds: int, rules: int) -> None:
    print(f"rules {rules}: rounds after the leader vanished, median (and worst) over seeds "
          "(IDs 1..N shuffled per seed)")
    print(f"{'topology':9} | {'estimates right':>15} | {'readout stable':>14} | {'worst stable':>12} | "
          f"{'readout share':>13} | {'stale-stable member-rounds':>26}")
    for name, (edges, n) in tops.items():
        runs = [failover(edges, n, seed, rules) for seed in range(1, seeds + 1)]
        if any(r[0] is None or r[1] is None for r in runs):
            print(f"{name:9} | did not settle within {LIMIT} rounds: {runs}")
            continue
        right = statistics.median(r[0] for r in runs)  # type: ignore[misc]
        stable = statistics.median(r[1] for r in runs)  # type: ignore[misc]
        worst = max(r[1] for r in runs)  # type: ignore[type-var]
        stale = statistics.median(r[2] for r in runs)
        print(f"{name:9} | {right:>15.0f} | {stable:>14.0f} | {worst:>12} | {1 - right / stable:>13.0%} | "
              f"{stale:>26.0f}", flush=True)


if __name__ == "__main__":
    main()
