"""Idle CPU per member: a settled cluster that nothing disturbs, beside a 3-member etcd in the same run.

Members on a ring with chords (each with ``--neighbours`` neighbours), the daemons' defaults
(tick 10 ms, momentum excitation), recording on and off. After every member agrees, the
CPU time (user + system, from /proc) of every member over ``--seconds`` is divided by the
wall time. etcd: three ``etcd`` processes on 127.0.0.1 (default timing, heartbeat 100 ms),
measured the same way once they have a leader; skipped with a note when ``etcd`` is not on
the PATH (Debian package etcd-server). Every process is stopped by its PID. Prints the
median and the largest per member; asserts nothing.

``--elections K``: every member also takes part in K - 1 named elections, each ranking the members
another way (``elections_of``), and only the rows with recording on, resting, are measured, once for
one election and once for K, in the same run; with ``--no-record`` as well, the same two rows with
recording off after them (what the elections cost without the recording of their rounds).

``--expect``: only the rows with recording on, resting, once without and once with every member run
with ``--expect N`` (N the members), in the same run.

    python benchmarks/idle_cpu.py [--members 4] [--neighbours 2] [--seconds 20] [--elections K [--no-record]] [--expect]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import etcd_cluster
import machine
from failover import all_resting, elections_of

from leader_elect.ops.local import LocalCluster, cpu_seconds, wait_until


def ring_edges(n: int, neighbours: int) -> list[tuple[int, int]]:
    """Each member linked to the next neighbours // 2 members around the ring."""
    edges = set()
    for i in range(n):
        for step in range(1, neighbours // 2 + 1):
            edges.add(tuple(sorted((i, (i + step) % n))))
    return sorted(edges)  # type: ignore[arg-type]


def cpu_share(pids: list[int], seconds: float) -> list[float]:
    start = {pid: cpu_seconds(pid) for pid in pids}
    began = time.monotonic()
    time.sleep(seconds)  # the measurement itself: nothing else runs
    elapsed = time.monotonic() - began
    return [(cpu_seconds(pid) - start[pid]) / elapsed for pid in pids]


def members_row(n: int, neighbours: int, seconds: float, record: bool, rest_ms: float | None = None,
                elections: int = 1, expect: bool = False) -> list[float]:
    settings: dict = {"tick_ms": 10}
    if expect:
        settings["expect"] = n
    if rest_ms is not None:
        settings["rest_ms"] = rest_ms
    if not record:
        settings["__no_record__"] = True
    with tempfile.TemporaryDirectory() as workdir, LocalCluster(Path(workdir), settings) as cluster:
        members = [cluster.add(i + 1, start=False, extra=elections_of(i, n, elections)) for i in range(n)]
        for a, b in ring_edges(n, neighbours):
            members[b].peers.append(members[a].endpoint)
        for member in members:
            member.start()
        cluster.wait_for_leader(1, timeout=300)
        if rest_ms != 0:  # measure members at rest, as a settled cluster is (status shows their pace)
            wait_until(lambda: all_resting(members), timeout=300, what="every member at rest")
        time.sleep(2.0)  # let the last joins settle before measuring
        return cpu_share([m.process.pid for m in members], seconds)  # type: ignore[union-attr]


def etcd_row(seconds: float) -> list[float] | None:
    if not etcd_cluster.available():
        return None
    with etcd_cluster.EtcdCluster() as etcd:  # default timing, heartbeat 100 ms
        time.sleep(2.0)
        return cpu_share(etcd.pids(), seconds)


def show(label: str, shares: list[float] | None) -> None:
    if shares is None:
        print(f"{label:<60} skipped: etcd is not on the PATH (Debian package etcd-server)")
        return
    print(f"{label:<60} median {statistics.median(shares):6.1%}   max {max(shares):6.1%}   ({len(shares)} processes)",
          flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=4)
    parser.add_argument("--neighbours", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--elections", type=int, default=1, help="K > 1: one election against K, recording on")
    parser.add_argument("--expect", action="store_true", help="without and with --expect N, recording on")
    parser.add_argument("--no-record", action="store_true", help="with --elections: the two rows again, recording off")
    args = parser.parse_args()
    print(f"idle CPU per process over {args.seconds:g} s, one after the other on this machine; members run "
          f"{machine.member_code()}, probe {machine.probe_ms():.2f} ms (benchmarks/machine.py)")
    if args.expect:
        for expect in (False, True):
            show(f"{args.members} members, {args.neighbours} nbrs, recording on, resting"
                 f"{f', --expect {args.members}' if expect else ''}",
                 members_row(args.members, args.neighbours, args.seconds, True, None, args.elections, expect))
        show("etcd, 3 members, default timing", etcd_row(args.seconds))
        return
    if args.elections > 1:
        for record in (True, False) if args.no_record else (True,):
            medians = []
            for count in (1, args.elections):
                shares = members_row(args.members, args.neighbours, args.seconds, record, None, count)
                medians.append(statistics.median(shares))
                show(f"{args.members} members, {args.neighbours} nbrs, recording {'on' if record else 'off'}, resting, "
                     f"{count} election(s)", shares)
            print(f"{'':<60} {args.elections} elections / one: {medians[1] / medians[0]:.2f}x", flush=True)
        show("etcd, 3 members, default timing", etcd_row(args.seconds))
        return
    if args.no_record:
        parser.error("--no-record goes with --elections K")
    for record in (True, False):
        for rest_ms in (None, 0):
            label = f"{args.members} members, {args.neighbours} nbrs, recording {'on' if record else 'off'}, " + \
                ("resting (default)" if rest_ms is None else "never resting")
            show(label, members_row(args.members, args.neighbours, args.seconds, record, rest_ms))
    show("etcd, 3 members, default timing", etcd_row(args.seconds))


if __name__ == "__main__":
    main()
