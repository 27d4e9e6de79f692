"""Analysis and replay at fleet scale: an hour of a 16-member cluster, synthesised, then analysed.

The recording is synthesised, not run in real time: the real Member state machines on the
virtual-time network (leader_elect/sim/virtual.py: 10 ms ticks with random phases, message
delays of 0.1-1 ms), each recorded by the daemon's own RecordingSink and Recorder on the
virtual clock (so chunks span the second a live member's do). Every ``--churn-min``
minutes the leader is killed (-9) and comes back 20 s later. Then the real ``analyze``
(all of it, and a 5-minute window) and ``replay`` run over it, timed, ``--replays`` times;
and ``leader-elect analyze`` once more in its own process, for its peak memory. ``--keep DIR``
keeps the recording; ``--run DIR`` measures one kept before (to compare two checkouts on one
recording) instead of synthesising. Asserts nothing.

    python benchmarks/fleet_analysis.py [--members 16] [--minutes 60] [--degree 4] [--churn-min 10] [--seed 1]
                                        [--replays 1] [--keep DIR | --run DIR]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from leader_elect.core.config import MemberConfig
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
    parser.add_argument("--replays", type=int, default=1, help="times to replay (0: none)")
    parser.add_argument("--keep", type=Path, help="synthesise into this folder and keep it")
    parser.add_argument("--run", type=Path, help="measure this recording (an earlier --keep) instead")
    args = parser.parse_args()
    if args.run is not None and args.keep is not None:
        parser.error("--run measures a kept recording; --keep makes one: not both")
    if args.run is not None and not member_files(args.run):
        parser.error(f"--run {args.run}: no recording there")
    if args.keep is not None and args.keep.exists() and any(args.keep.iterdir()):
        parser.error(f"--keep {args.keep}: not empty (the new members' files would join what is there)")
    with tempfile.TemporaryDirectory() as folder:
        run = args.run or args.keep or Path(folder) / "fleet"
        if args.run is None:
            started = time.perf_counter()
            made = synthesise(run, args.members, args.minutes, args.degree, args.churn_min, args.seed)
            print(f"synthesised {args.members} members x {args.minutes:g} min (degree {args.degree}, "
                  f"{made['kills']} leader kills) in {time.perf_counter() - started:.0f} s", flush=True)
        measure(run)
        for _ in range(args.replays):
            measure_replay(run)


def measure(run: Path) -> None:
    """Size, ``analyze`` of all of it and of 5 minutes in the middle, and analyze's peak memory."""
    chains = member_files(run)
    files = [f for chain in chains.values() for f in chain]
    size = sum(f.stat().st_size for f in files)
    started = time.perf_counter()
    report = analyze(run)
    analyse_s = time.perf_counter() - started
    hours = len(chains) * report["duration_s"] / 3600
    print(f"{run}: {len(chains)} members x {report['duration_s'] / 60:.0f} min, {len(files)} files, "
          f"{size / 1e6:.0f} MB, {size / 1e6 / hours:.1f} MB per member-hour", flush=True)
    print(f"analyze, all of it: {analyse_s:.1f} s; {len(report['changes'])} changes of leader, safety "
          f"{report['safety']}", flush=True)
    middle = report["duration_s"] / 2
    started = time.perf_counter()
    analyze(run, start_s=middle, end_s=middle + 300.0)
    print(f"analyze --from {middle:g} --to {middle + 300:g} (5 minutes): {time.perf_counter() - started:.1f} s",
          flush=True)
    # Its own process (with its workers) is this one's first child: the children's peak is its peak.
    subprocess.run([sys.executable, "-m", "leader_elect", "analyze", str(run), "--json"], check=True,
                   stdout=subprocess.DEVNULL)
    print(f"leader-elect analyze, peak memory: {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024:.0f} MB",
          flush=True)


def measure_replay(run: Path) -> None:
    files = [f for chain in member_files(run).values() for f in chain]
    records = received = 0
    for file in files:  # counted without decoding (a day's records would not fit in memory)
        read = read_file(file, topics=set())
        records += sum(read.counts.values())
        received += read.receives
    started = time.perf_counter()
    result = replay(run)
    replay_s = time.perf_counter() - started
    inputs = sum(m["inputs"] for m in result["members"])
    messages = received + sum(m["messages_compared"] for m in result["members"])
    print(f"replay: {replay_s:.1f} s, match {result['match']}; {records / replay_s:.0f} records/s, "
          f"{inputs / replay_s:.0f} inputs/s, {messages / replay_s:.0f} messages/s (received and sent)",
          flush=True)


if __name__ == "__main__":
    main()
