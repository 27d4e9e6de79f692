"""How long a converged cluster stops agreeing when a member that is not the leader leaves or rejoins.

The members' own state machines (leader_elect.sim.members: neighbour expiry, quiet joins,
the readout), in synchronous rounds, so the figures are exact and independent of the
machine's load. For each topology and ID scale the cluster runs until every readout is
stable on the minimum; then, for each of a few members that are neither the leader nor a
cut member, from that same converged state: the member vanishes (kill -9) and we count
the rounds, over the next ``--rounds``, in which some survivor does not read the leader
as stable; then it restarts with its old configuration and we count the rounds in which
some *other* member does not (the restarted one always needs its own wait: staleness_ticks rounds from rules 6),
and the rounds until the restarted one is stable too.

Variants: the daemons' default (momentum with its deadband, quiet joins); the same
without the deadband; and without either (the behaviour before both existed).
Prints a table of medians and maxima over the members tried. Asserts nothing.

    python benchmarks/membership_calm.py [--victims 4] [--rounds 1200]
"""

from __future__ import annotations

import argparse
import copy
import statistics
from dataclasses import replace

import numpy as np

from leader_elect.core import topology
from leader_elect.core.excitation import DEFAULT_MOMENTUM
from leader_elect.core.member import Member
from leader_elect.sim import graphs
from leader_elect.sim.members import MemoryNet

CONVERGE_LIMIT = 40_000
VARIANTS = {
    "default": {"excitation": DEFAULT_MOMENTUM},
    "no deadband": {"excitation": replace(DEFAULT_MOMENTUM, deadband=0.0)},
    "neither": {"excitation": replace(DEFAULT_MOMENTUM, deadband=0.0), "listen_ticks": 0},
}


def converged(edges: graphs.Edges, ids: dict[str, int], settings: dict) -> tuple[MemoryNet, dict[str, str]]:
    net, endpoints = MemoryNet.from_edges(edges, ids, **settings)
    net.settle(min(ids.values()), CONVERGE_LIMIT)
    return net, endpoints


def trial(net: MemoryNet, endpoint: str, leader: int, rounds: int) -> tuple[int, int, int | None]:
    gone = net.remove(endpoint)
    after_kill = 0
    for _ in range(rounds):
        net.round()
        after_kill += not net.stable_on(leader)
    net.add(Member(gone.config, gone.seeds))
    others, joiner_stable = 0, None
    for t in range(rounds):
        net.round()
        others += not net.stable_on(leader, but=endpoint)
        readout = net.members[endpoint].readout
        if joiner_stable is None and readout.state == "stable" and readout.leader == leader:
            joiner_stable = t + 1
    return after_kill, others, joiner_stable


def victims(names: list[str], edges: graphs.Edges, ids: dict[str, int], count: int,
            rng: np.random.Generator) -> list[str]:
    chosen = []
    for candidate in rng.permutation(names):
        if ids[str(candidate)] != min(ids.values()) and topology.connected_without(names, edges, str(candidate)):
            chosen.append(str(candidate))
        if len(chosen) == count:
            break
    return chosen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--victims", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=1200)
    args = parser.parse_args()
    rng = np.random.default_rng(5)
    tops = {"ring16": graphs.ring(16), "grid8x8": graphs.grid(8, 8), "rgg64": graphs.random_geometric(64, rng)}
    print("rounds without agreement (median / max over the members tried): after the kill | others after the "
          "restart | until the restarted member is stable")
    print(f"{'topology':9} {'IDs':5} {'variant':12} | {'after kill':>11} | {'others':>11} | {'restarted':>11}")
    for name, edges in tops.items():
        n = max(max(int(a), int(b)) for a, b in edges)
        names = graphs.names(n)
        for scale in ("dense", "1e3"):
            values = rng.permutation(np.arange(1, n + 1)) if scale == "dense" else \
                rng.choice(np.arange(1, 1001), size=n, replace=False)
            ids = {m: int(v) for m, v in zip(names, values, strict=True)}
            picked = victims(names, edges, ids, args.victims, rng)
            for variant, settings in VARIANTS.items():
                net, endpoints = converged(edges, ids, settings)
                results = [trial(copy.deepcopy(net), endpoints[v], min(ids.values()), args.rounds) for v in picked]
                cells = []
                for column in range(3):
                    values_ = [r[column] for r in results]
                    if any(v is None for v in values_):
                        cells.append(f"{'>' + str(args.rounds):>11}")
                    else:
                        cells.append(f"{statistics.median(values_):>5.0f} / {max(values_):>3}")
                print(f"{name:9} {scale:5} {variant:12} | " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
