"""Failover at fleet sizes on the virtual-time network: real Member state machines, no processes.

For each size (16, 64, 256, 1000 members by default) and topology (a random geometric graph, a ring,
a grid), the members start at the daemons' defaults on links with 0.1-0.5 ms delays, with the lowest
ID as their initial estimate (a cluster that has elected once: its members read the leader at once,
and then creep to the law's settled profile until they rest, which is most of the wall time of a
row), run until every member rests on the leader, and then the leader crashes: as kill -9 (its links
close, its neighbours hear so) or as a dead host (``silent``: staleness finds it). A trial ends when
every survivor reads the next ID as stable, or after ``--limit-s`` of virtual time. Prints, per row:
the wall time to set up and reach rest, the failover in virtual ms, the wall time of the failover,
and per member and second of virtual time during the failover the rounds run, messages and bytes
sent. One seeded trial per row (deterministic); asserts nothing. Real processes:
benchmarks/failover.py; rest variants: benchmarks/virtual_failover.py.

    python benchmarks/virtual_scale.py [--sizes 16 64 256 1000] [--topologies geometric ring grid]
        [--crash kill silent] [--limit-s 60] [--max-ring 256]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from leader_elect.core.config import MemberConfig
from leader_elect.core.outputs import STABLE
from leader_elect.sim import graphs
from leader_elect.sim.virtual import Network, VirtualNet

MS = 1_000_000


def edges_of(n: int, topology: str, rng: np.random.Generator) -> graphs.Edges:
    if topology == "ring":
        return graphs.ring(n)
    if topology == "grid":
        side = math.isqrt(n)
        return graphs.grid(side, math.ceil(n / side)) if side * side != n else graphs.grid(side, side)
    return graphs.random_geometric(n, rng)


def trial(n: int, kind: str, silent: bool, limit_s: float, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    edges = edges_of(n, kind, rng)
    size = len({name for edge in edges for name in edge})
    net = VirtualNet(seed, Network(delay_min_ms=0.1, delay_max_ms=0.5), count_bytes=True)
    endpoints = {str(i + 1): f"tcp://m{i + 1}:7000" for i in range(size)}
    seeds: dict[str, list[str]] = {name: [] for name in endpoints}
    for a, b in edges:
        seeds[b].append(endpoints[a])
    began = time.perf_counter()
    for name, endpoint in endpoints.items():  # member "i" has ID i: member 1 leads, member 2 is next
        net.add(MemberConfig(int(name), endpoint, initial_estimate=1.0), tuple(seeds[name]))

    def all_on(leader: int, resting: bool) -> bool:
        return all(node.readout.state == STABLE and node.readout.leader == leader and
                   (not resting or node.member.pace > 1) for node in net.live().values())

    def run_until(condition, step_ms: float) -> bool:  # noqa: ANN001
        deadline = net.now_ns + int(limit_s * 1000 * MS)
        while not condition():
            if net.now_ns >= deadline:
                return False
            net.run_until(net.now_ns + int(step_ms * MS))
        return True

    rested = run_until(lambda: all_on(1, resting=True), 50)
    setup_s = time.perf_counter() - began
    row = {"n": size, "topology": kind, "edges": len(edges), "setup_wall_s": setup_s, "rested": rested}
    if not rested:
        return row
    rounds, sent, sent_bytes, killed = net.rounds, net.sent, net.bytes_sent, net.now_ns
    began = time.perf_counter()
    net.crash(endpoints["1"], closes_links=not silent)
    settled = run_until(lambda: all_on(2, resting=False), 1)
    virtual_s = (net.now_ns - killed) / 1e9
    per = max(virtual_s, 1e-9) * (size - 1)
    row.update(settled=settled, failover_ms=virtual_s * 1000, failover_wall_s=time.perf_counter() - began,
               rounds=(net.rounds - rounds) / per, messages=(net.sent - sent) / per,
               bytes=(net.bytes_sent - sent_bytes) / per)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 64, 256, 1000])
    parser.add_argument("--topologies", nargs="+", default=["geometric", "ring", "grid"],
                        choices=["geometric", "ring", "grid"])
    parser.add_argument("--crash", nargs="+", default=["kill", "silent"], choices=["kill", "silent"])
    parser.add_argument("--limit-s", type=float, default=60.0, help="virtual seconds a phase may take")
    parser.add_argument("--max-ring", type=int, default=256,
                        help="larger rings are left out: their diameter is half their size")
    args = parser.parse_args()
    print(f"{'N':>5} {'topology':>9} {'crash':>6} {'edges':>6} {'setup wall s':>12} {'failover ms':>11} "
          f"{'wall s':>7} {'rounds/member/s':>15} {'msgs/member/s':>13} {'bytes/member/s':>14}", flush=True)
    for n in args.sizes:
        for kind in args.topologies:
            if kind == "ring" and n > args.max_ring:
                print(f"{n:>5} {kind:>9}  left out: a ring's diameter is N/2 (--max-ring {args.max_ring})")
                continue
            for crash in args.crash:
                row = trial(n, kind, crash == "silent", args.limit_s)
                head = f"{row['n']:>5} {kind:>9} {crash:>6} {row['edges']:>6} {row['setup_wall_s']:>12.1f}"
                if not row["rested"]:
                    print(f"{head}  did not rest within {args.limit_s:g} s of virtual time", flush=True)
                    continue
                failover = f"{row['failover_ms']:>11.0f}" if row["settled"] else f"{'>' + str(args.limit_s):>11}"
                print(f"{head} {failover} {row['failover_wall_s']:>7.1f} {row['rounds']:>15.1f} "
                      f"{row['messages']:>13.0f} {row['bytes']:>14.0f}", flush=True)


if __name__ == "__main__":
    main()
