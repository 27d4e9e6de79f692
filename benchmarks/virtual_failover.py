"""Failover from rest on the virtual-time network: the real Member state machines, no processes.

The same topologies and IDs as benchmarks/failover.py (its ``build`` and ``member_ids``), the
members at the daemons' defaults on links with 0.1-0.5 ms delays that lose nothing. Each trial
waits until every member rests (docs/OPERATIONS.md, "Rest"), crashes the leader (as kill -9 does:
its links close, and its neighbours hear so; ``--silent``: as a dead host, found by the peer heartbeats of
its neighbours' links, as the daemons' are, ``VirtualNet.crash``), and measures
the virtual time until every survivor reads the next ID as stable; the leader then restarts.
Three variants in one run: members that never rest, resting members that sleep their whole rest
(the daemon's way), and resting members woken by any input that ends their rest. Deterministic
(seeded) and fast, so it isolates what rest does to failover from the noise of a shared machine;
real processes: benchmarks/failover.py. Prints the median and the largest; asserts nothing.

    python benchmarks/virtual_failover.py [--sizes 4 16] [--topologies random ring] [--ids dense scattered]
        [--trials 10] [--rules 3 4] [--silent]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np
from failover import build, member_ids

from leader_elect.core.config import MemberConfig
from leader_elect.core.outputs import STABLE
from leader_elect.core.rules import CURRENT_RULES
from leader_elect.sim.virtual import Network, VirtualNet

MS = 1_000_000
LIMIT_MS = 600_000  # a trial that has not settled by then is reported, not waited for


def trials_ms(n: int, kind: str, spread: str, trials: int, rest: bool, wake: bool, seed: int = 1,
              rules: int = CURRENT_RULES, silent: bool = False) -> list[float]:
    rng = np.random.default_rng(seed)
    edges = build(n, kind, rng)
    ids = member_ids(n, spread, rng)
    net = VirtualNet(seed, Network(delay_min_ms=0.1, delay_max_ms=0.5), wake_on_input=wake)
    endpoints = {str(i + 1): f"tcp://m{i + 1}:7000" for i in range(n)}
    seeds: dict[str, list[str]] = {name: [] for name in endpoints}
    for a, b in edges:
        seeds[b].append(endpoints[a])

    def start(i: int) -> None:
        config = MemberConfig(ids[i], endpoints[str(i + 1)], rest_ticks=None if rest else 1, rules=rules)
        net.add(config, tuple(seeds[str(i + 1)]))

    def run_while(condition: object, step_ms: float) -> None:
        t = net.now_ns
        while condition():  # type: ignore[operator]
            t += int(step_ms * MS)
            net.run_until(t)
            if t > LIMIT_MS * MS:
                raise RuntimeError(f"no settled cluster within {LIMIT_MS} ms of virtual time")

    def all_on(leader: int, resting: bool) -> bool:
        return all(node.readout.state == STABLE and node.readout.leader == leader and
                   (not resting or node.member.pace > 1) for node in net.live().values())

    for i in range(n):
        start(i)
    times = []
    for _ in range(trials):
        run_while(lambda: not all_on(ids[0], resting=rest), 10)
        net.run_until(net.now_ns + 1000 * MS)
        killed = net.now_ns
        net.crash(endpoints["1"], closes_links=not silent, heartbeats=True)
        run_while(lambda: not all_on(ids[1], resting=False), 1)
        times.append((net.now_ns - killed) / MS)
        start(0)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 16])
    parser.add_argument("--topologies", nargs="+", default=["random", "ring"])
    parser.add_argument("--ids", nargs="+", default=["dense"], choices=["dense", "scattered"])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--rules", type=int, nargs="+", default=[CURRENT_RULES],
                        help="the members' rules (member.py RULES), one table each")
    parser.add_argument("--silent", action="store_true", help="the leader dies without closing its links")
    args = parser.parse_args()
    for rules in args.rules:
        table(args, rules)


def table(args: argparse.Namespace, rules: int) -> None:
    variants = (("never resting", False, False), ("resting, sleeping", True, False), ("resting, woken", True, True))
    print(f"rules {rules}, {'silent crash' if args.silent else 'kill -9 (links close)'}")
    print(f"{'N':>3} {'topology':>8} {'ids':>9}" + "".join(f" {label + ' p50 / max ms':>32}" for label, *_ in variants))
    for n in args.sizes:
        for kind in args.topologies:
            for spread in args.ids:
                cells = []
                for _, rest, wake in variants:
                    times = trials_ms(n, kind, spread, args.trials, rest, wake, rules=rules, silent=args.silent)
                    cells.append(f"{statistics.median(times):>8.0f} / {max(times):<8.0f}")
                print(f"{n:>3} {kind:>8} {spread:>9}" + "".join(f" {cell:>32}" for cell in cells), flush=True)


if __name__ == "__main__":
    main()
