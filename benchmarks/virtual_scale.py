"""Failover at fleet sizes on the virtual-time network: real Member state machines, no processes.

For each size (16, 64, 256, 1000 members by default) and topology (a random geometric graph, a ring,
a grid), the members start at the daemons' defaults on links with 0.1-0.5 ms delays, with the lowest
ID as their initial estimate (a cluster that has elected once: its members read the leader at once,
and then creep to the law's settled profile until they rest, which is most of the wall time of a
row), run until every member rests on the leader (``--start stable``: until every member reads it as
stable, awake, which is what large rows can reach in minutes), and then the leader crashes: as kill -9 (its links
close, its neighbours hear so) or as a dead host (``silent``: the peer heartbeats of its neighbours' links
find it, as the daemons' do, ``VirtualNet.crash``). A trial ends when
every survivor reads the next ID as stable, or after ``--limit-s`` of virtual time. Prints, per row:
the wall time to set up and reach rest (or stable), the failover in virtual ms, the wall time of the failover,
and per member and second of virtual time during the failover the rounds run, messages and bytes
sent. One seeded trial per row (deterministic; the kill and silent rows of a size and topology start from
one rested network, copied); asserts nothing. Real processes:
benchmarks/failover.py; rest variants: benchmarks/virtual_failover.py.

    python benchmarks/virtual_scale.py [--sizes 16 64 256 1000] [--topologies geometric ring grid]
        [--crash kill silent] [--limit-s 60] [--max-ring 256] [--start rest|stable]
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


def rested_net(n: int, kind: str, limit_s: float, resting: bool = True,
               seed: int = 1) -> tuple[VirtualNet | None, dict]:
    """A seeded network of ``n`` members run until every member reads the leader (member 1) as stable, and
    with ``resting`` also rests, and its row's set-up figures; None for the network if it did not within
    ``limit_s`` of virtual time."""
    rng = np.random.default_rng(seed)
    edges = edges_of(n, kind, rng)
    size = len({name for edge in edges for name in edge})
    net = VirtualNet(seed, Network(delay_min_ms=0.1, delay_max_ms=0.5), count_bytes=True)
    endpoints = {str(i + 1): endpoint_of(i + 1) for i in range(size)}
    seeds: dict[str, list[str]] = {name: [] for name in endpoints}
    for a, b in edges:
        seeds[b].append(endpoints[a])
    began = time.perf_counter()
    for name, endpoint in endpoints.items():  # member "i" has ID i: member 1 leads, member 2 is next
        net.add(MemberConfig(int(name), endpoint, initial_estimate=1.0), tuple(seeds[name]))
    rested = run_until(net, lambda: all_on(net, 1, resting), 50 if resting else 5, limit_s)
    row = {"n": size, "topology": kind, "edges": len(edges), "setup_wall_s": time.perf_counter() - began,
           "rested": rested}
    return (net if rested else None), row


def endpoint_of(member_id: int) -> str:
    return f"tcp://m{member_id}:7000"


def all_on(net: VirtualNet, leader: int, resting: bool) -> bool:
    return all(node.readout.state == STABLE and node.readout.leader == leader and
               (not resting or node.member.pace > 1) for node in net.live().values())


def run_until(net: VirtualNet, condition, step_ms: float, limit_s: float) -> bool:  # noqa: ANN001
    deadline = net.now_ns + int(limit_s * 1000 * MS)
    while not condition():
        if net.now_ns >= deadline:
            return False
        net.run_until(net.now_ns + int(step_ms * MS))
    return True


def failover(rested: VirtualNet, silent: bool, limit_s: float) -> dict:
    """The leader of a rested network (a copy of it: each crash starts from the same rest) crashes; until
    every survivor reads member 2 as stable, or ``limit_s``."""
    net = rested.copy()
    size = len(net.live())
    rounds, sent, sent_bytes, killed = net.rounds, net.sent, net.bytes_sent, net.now_ns
    began = time.perf_counter()
    net.crash(endpoint_of(1), closes_links=not silent, heartbeats=True)
    settled = run_until(net, lambda: all_on(net, 2, resting=False), 1, limit_s)
    virtual_s = (net.now_ns - killed) / 1e9
    per = max(virtual_s, 1e-9) * (size - 1)
    return {"settled": settled, "failover_ms": virtual_s * 1000, "failover_wall_s": time.perf_counter() - began,
            "rounds": (net.rounds - rounds) / per, "messages": (net.sent - sent) / per,
            "bytes": (net.bytes_sent - sent_bytes) / per}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 64, 256, 1000])
    parser.add_argument("--topologies", nargs="+", default=["geometric", "ring", "grid"],
                        choices=["geometric", "ring", "grid"])
    parser.add_argument("--crash", nargs="+", default=["kill", "silent"], choices=["kill", "silent"])
    parser.add_argument("--limit-s", type=float, default=60.0, help="virtual seconds a phase may take")
    parser.add_argument("--start", choices=["rest", "stable"], default="rest",
                        help="crash once every member rests (a settled cluster), or as soon as every member "
                             "reads the leader as stable (awake: the set-up of large rows is the creep to rest)")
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
            net, setup = rested_net(n, kind, args.limit_s, resting=args.start == "rest")
            for crash in args.crash:
                head = f"{setup['n']:>5} {kind:>9} {crash:>6} {setup['edges']:>6} {setup['setup_wall_s']:>12.1f}"
                if net is None:
                    reached = "rest" if args.start == "rest" else "all read the leader as stable"
                    print(f"{head}  did not {reached} within {args.limit_s:g} s of virtual time", flush=True)
                    continue
                row = failover(net, crash == "silent", args.limit_s)
                failover_ms = f"{row['failover_ms']:>11.0f}" if row["settled"] else f"{'>' + str(args.limit_s):>11}"
                print(f"{head} {failover_ms} {row['failover_wall_s']:>7.1f} {row['rounds']:>15.1f} "
                      f"{row['messages']:>13.0f} {row['bytes']:>14.0f}", flush=True)


if __name__ == "__main__":
    main()
