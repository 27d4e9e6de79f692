"""Cost and speed of recording: CPU on against off, bytes per member-hour, replay and analysis speed.

A hub member with 4 (then 16) real neighbour processes, 10 ms ticks; the hub runs
alternately with recording on and off (same neighbours, same run), ``--rounds`` times
each, for ``--seconds`` each; its CPU (user + system from /proc) is compared. Then the
recorded hub file is replayed and the run analysed, in messages per second, and the
time to analyse a one-hour 16-member run is extrapolated from the member-seconds analysed
(benchmarks/fleet_analysis.py measures it on a full hour). Replay speed is given in MCAP
records, in inputs (received messages and ticks) and in messages (received and sent, each
sent message counted once per recipient) per second. Asserts nothing.

    python benchmarks/recording.py [--neighbours 4 16] [--seconds 20] [--rounds 2]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from leader_elect.ops.local import LocalCluster, cpu_seconds
from leader_elect.record.analysis import analyze
from leader_elect.record.reader import read_file
from leader_elect.record.replay import replay


def hub_cpu(cluster: LocalCluster, workdir: Path, neighbours: list, record: bool, seconds: float) -> float:
    """CPU share of a hub member over ``seconds`` after a warm-up, recording on or off."""
    hub = cluster.add(1, start=False)
    hub.peers = [n.endpoint for n in neighbours]
    if not record:
        hub.settings = {**hub.settings, "__no_record__": True}
    hub.start()
    cluster.wait_for_leader(1, timeout=120)
    time.sleep(2.0)  # warm-up: imports and the first convergence are not what we measure
    start_cpu, start = cpu_seconds(hub.process.pid), time.monotonic()
    time.sleep(seconds)
    share = (cpu_seconds(hub.process.pid) - start_cpu) / (time.monotonic() - start)
    hub.signal(15)
    return share


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--neighbours", type=int, nargs="+", default=[4, 16])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    print(f"{'nbrs':>4} {'CPU off':>8} {'CPU on':>8} {'overhead':>9} {'MB/member-hour':>15} "
          f"{'replay rec/s':>13} {'replay in/s':>12} {'replay msg/s':>13} {'analyze rec/s':>14} "
          f"{'1 h x 16 members':>17}", flush=True)
    for count in args.neighbours:
        with tempfile.TemporaryDirectory() as folder:
            workdir = Path(folder)
            settings = {"tick_ms": 10, "h": '{ kind = "constant", amplitude = 5e-3 }', "staleness_ticks": 25,
                        "window": 40}
            with LocalCluster(workdir, settings) as cluster:
                neighbours = [cluster.add(i + 2) for i in range(count)]
                off, on = [], []
                for _ in range(args.rounds):
                    off.append(hub_cpu(cluster, workdir, neighbours, False, args.seconds))
                    on.append(hub_cpu(cluster, workdir, neighbours, True, args.seconds))
            reads = {f: read_file(f) for f in (workdir / "run").glob("*.mcap")}
            hub_files = [f for f, read in reads.items() if read.topic("/config")[0].data["config"]["member_id"] == 1]
            size = sum(f.stat().st_size for f in hub_files)
            recorded_s = sum((reads[f].last_log_time - reads[f].entries[0].log_time) / 1e9 for f in hub_files)
            member_s = sum((r.last_log_time - r.entries[0].log_time) / 1e9 for r in reads.values())
            records = sum(sum(r.counts.values()) for r in reads.values())
            started = time.perf_counter()
            result = replay(workdir / "run")
            replay_s = time.perf_counter() - started
            started = time.perf_counter()
            analyze(workdir / "run")
            analyze_s = time.perf_counter() - started
            assert result["match"], result
            inputs = sum(m["inputs"] for m in result["members"])
            messages = sum(r.receives for r in reads.values()) + sum(m["messages_compared"] for m in result["members"])
            hour_16 = 16 * 3600 * analyze_s / member_s  # analysis time scales with member-seconds recorded
            print(f"{count:>4} {statistics.median(off):>8.1%} {statistics.median(on):>8.1%} "
                  f"{statistics.median(on) / statistics.median(off) - 1:>9.1%} "
                  f"{size / recorded_s * 3600 / 1e6:>15.1f} {records / replay_s:>13.0f} {inputs / replay_s:>12.0f} "
                  f"{messages / replay_s:>13.0f} "
                  f"{records / analyze_s:>14.0f} {hour_16:>15.0f} s", flush=True)


if __name__ == "__main__":
    main()
