"""Analysis and replay at fleet scale: an hour of a 16-member cluster, synthesised, then analysed.

The recording is synthesised, not run in real time: the real Member state machines on the
virtual-time network (leader_elect/sim/virtual.py: 10 ms ticks with random phases, message
delays of 0.1-1 ms), each recorded by the daemon's own RecordingSink and Recorder on the
virtual clock (so chunks span the second a live member's do). Every ``--churn-min``
minutes the leader is killed (-9) and comes back 20 s later. Then the real ``analyze``
(all of it, and a 5-minute window) and ``replay`` run over it, timed. Asserts nothing.

    python benchmarks/fleet_analysis.py [--members 16] [--minutes 60] [--degree 4] [--churn-min 10] [--seed 1]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from leader_elect.core.member import MemberConfig
from leader_elect.record.analysis import analyze
from leader_elect.record.reader import member_files, read_file
from leader_elect.record.replay import replay
from leader_elect.record.sink import RecordingSink
from leader_elect.record.writer import Recorder
from leader_elect.sim import graphs
from leader_elect.sim.virtual import VirtualNet

SECOND_NS = 1_000_000_000
EPOCH_NS = 1_800_000_000 * SECOND_NS  # the recording's wall-clock start (any time will do)


def synthesise(run: Path, members: int, minutes: float, degree: int, churn_min: float, seed: int) -> dict:
    net = VirtualNet(seed)
    edges = graphs.random_regular(members, degree, np.random.default_rng(seed))
    endpoint = {name: f"tcp://10.0.0.{name}:7700" for name in graphs.names(members)}
    seeds = {name: tuple(endpoint[b] for a, b in edges if a == name) for name in endpoint}

    def start(name: str) -> None:
        def sink_for(config: MemberConfig) -> RecordingSink:
            header = {"config": config.to_dict(), "seeds": list(seeds[name]), "tick_ms": 10.0,
                      "bind": endpoint[name], "process": f"{name}-{net.now_ns}"}
            return RecordingSink(lambda extra: Recorder(run, f"m{name}", "fleet", {**header, **extra},
                                                        clock_ns=lambda: EPOCH_NS + net.now_ns),
                                 log=print, clock=lambda: net.now_ns / 1e9)
        net.add(MemberConfig(int(name), endpoint[name]), seeds[name], sink_for=sink_for)

    for name in endpoint:
        start(name)
    end_ns = int(minutes * 60 * SECOND_NS)
    kills = 0
    t = 0
    while t < end_ns:
        t = min(end_ns, t + int(churn_min * 60 * SECOND_NS))
        net.run_until(t)
        if t >= end_ns:
            break
        leader = min(node.member.member_id for node in net.live().values())
        net.crash(endpoint[str(leader)])
        kills += 1
        net.run_until(t + 20 * SECOND_NS)
        start(str(leader))
        t += 20 * SECOND_NS
    for node in net.live().values():
        node.sink.close()  # type: ignore[union-attr]
    return {"kills": kills, "delivered": net.delivered}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=16)
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--degree", type=int, default=4)
    parser.add_argument("--churn-min", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-replay", action="store_true", help="skip the (longer) replay")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        run = Path(folder) / "fleet"
        started = time.perf_counter()
        made = synthesise(run, args.members, args.minutes, args.degree, args.churn_min, args.seed)
        synth_s = time.perf_counter() - started
        files = [f for chain in member_files(run).values() for f in chain]
        size = sum(f.stat().st_size for f in files)
        print(f"synthesised {args.members} members x {args.minutes:g} min (degree {args.degree}, "
              f"{made['kills']} leader kills) in {synth_s:.0f} s: {len(files)} files, {size / 1e6:.0f} MB, "
              f"{size / 1e6 / (args.members * args.minutes / 60):.1f} MB per member-hour", flush=True)
        started = time.perf_counter()
        report = analyze(run)
        analyse_s = time.perf_counter() - started
        print(f"analyze, all of it: {analyse_s:.1f} s; {len(report['changes'])} changes of leader, safety "
              f"{report['safety']}", flush=True)
        middle = args.minutes * 30.0
        started = time.perf_counter()
        analyze(run, start_s=middle, end_s=middle + 300.0)
        print(f"analyze --from {middle:g} --to {middle + 300:g} (5 minutes): {time.perf_counter() - started:.1f} s",
              flush=True)
        if not args.no_replay:
            reads = [read_file(f) for f in files]
            records = sum(sum(read.counts.values()) for read in reads)
            started = time.perf_counter()
            result = replay(run)
            replay_s = time.perf_counter() - started
            inputs = sum(m["inputs"] for m in result["members"])
            messages = sum(read.receives for read in reads) + sum(m["messages_compared"] for m in result["members"])
            print(f"replay: {replay_s:.0f} s, match {result['match']}; {records / replay_s:.0f} records/s, "
                  f"{inputs / replay_s:.0f} inputs/s, {messages / replay_s:.0f} messages/s (received and sent)",
                  flush=True)


if __name__ == "__main__":
    main()
