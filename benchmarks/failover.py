"""Failover of real member processes: kill -9 of the leader until every survivor agrees.

For each N and topology (random connected, ring), tick 10 ms, IDs 1..N, and each design (the
daemons' default excitation as it is, and the paper's constant design tuned for that topology
by simulation: the largest amplitude with a settled error under 0.5 ID before and after the
leader leaves), the cluster is started, and each trial kills the leader (ID 1) with SIGKILL and
measures the time until every surviving member reports leader 2 as stable and exactly one
claims it (all members are asked at once, every 10 ms); the killed member is then restarted and
the cluster returns to leader 1 before the next trial. Prints p50 and p95 in ms and in ticks,
the CPU per member (user + system time over the run, from /proc), ``fo cores``: the survivors' CPU time in
all from the failure until they agreed, divided by that time (the cores they kept busy; median of the
trials), and the safety ledger over every trial (leader_elect/core/safety.py: seconds with two claims,
seconds stable on a departed or non-minimum leader after staleness + window, the longest stretch without
one stable leader).
IDs are 1..N or, with ``--ids scattered``, N IDs scattered over 1..1000. Beside them, in the
same run, a 3-member etcd (benchmarks/etcd_cluster.py; skipped with a note when etcd is not
installed) at its default timing (heartbeat 100 ms, election 1000 ms) and tuned (10 ms / 100
ms): kill -9 of its leader until a survivor reports itself leader, the same number of trials.
Members rest when settled (docs/OPERATIONS.md, "Rest"), as an idle cluster does: each trial waits
until every member rests before the kill (up to REST_WAIT_S; column ``rest``: trials killed from
rest); ``--rest-ms 0`` runs members that never rest. ``--failures stop``: the leader's host goes
silent instead (SIGSTOP: no FIN, no RST; the survivors find it by staleness), then it is killed and
restarted. ``--expect none all``: one row without ``--expect`` and one with every member run with
``--expect N`` (docs/SAFETY.md, "Partition-safe when asked"). The last two columns say how fast the host was
(benchmarks/machine.py): ``probe ms`` times a fixed piece of Python before the row, ``steal`` the CPU time
the host took while the row ran. Rows near the CPU's limit (10 elections a member) vary with them. Asserts
nothing.

    python benchmarks/failover.py [--sizes 4 16 32] [--topologies random ring] [--ids dense scattered]
        [--designs default] [--trials 10] [--tick-ms 10] [--no-etcd] [--rest-ms 0 ...] [--commands]
        [--failures kill stop] [--expect none all]

LEADER_ELECT_BENCH_KEEP=DIR keeps the members' logs and recordings in DIR (else a temporary directory).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import etcd_cluster
import machine
import numpy as np

from leader_elect.core import topology
from leader_elect.core.excitation import excitation_from_json
from leader_elect.core.safety import SafetyLedger, components_of, one_stable_leader
from leader_elect.node import client
from leader_elect.node.settings import DEFAULT_EXCITATION
from leader_elect.ops.commands import CHILD, Children
from leader_elect.ops.local import LocalCluster, cpu_seconds, views_at_once, wait_until
from leader_elect.sim import graphs
from leader_elect.sim.tuning import largest_amplitude_for, settled_error_for


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q))


def build(n: int, kind: str, rng: np.random.Generator) -> graphs.Edges:
    """A ring, or a random connected graph that stays connected without member 1 (the leader)."""
    if kind == "ring":
        return graphs.ring(n)
    while True:
        edges = graphs.random_connected(n, n // 2, rng)
        rest = topology.from_edges(graphs.names(n)[1:], [e for e in edges if "1" not in e])
        if topology.is_connected_from(rest, ["2"]):
            return edges


def member_ids(n: int, spread: str, rng: np.random.Generator) -> list[int]:
    """Member i (name str(i + 1)) gets the i-th ID: 1..N, or N distinct IDs scattered over 1..1000."""
    if spread == "dense":
        return list(range(1, n + 1))
    return sorted(int(v) for v in rng.choice(np.arange(1, 1001), size=n, replace=False))


REST_WAIT_S = 120.0  # the longest a trial waits for every member to rest before it kills the leader anyway


def all_resting(members: list) -> bool:
    """Every election of every member at rest (``status`` shows each election's pace)."""
    try:
        return all(election["pace_ticks"] > 1 for m in members for election in m.status()["elections"].values())
    except client.Unreachable:
        return False


def elections_of(index: int, n: int, count: int) -> dict[str, str]:
    """Member ``index``'s extra settings for ``count`` elections in all: election j ranks it 1 + (index + j) % n."""
    if count <= 1:
        return {}
    table = ", ".join(f"e{j} = {1 + (index + j) % n}" for j in range(1, count))
    return {"elections": f"{{ {table} }}"}


def measure(n: int, kind: str, trials: int, tick_ms: float, seed: int, design: str, spread: str = "dense",
            rest_ms: float | None = None, commands: bool = False, elections: int = 1, failure: str = "kill",
            expect: bool = False) -> dict:
    rng = np.random.default_rng(seed)
    edges = build(n, kind, rng)
    ids = member_ids(n, spread, rng)
    everyone = {str(i + 1): v for i, v in enumerate(ids)}
    survivors = {name: v for name, v in everyone.items() if name != "1"}
    configurations = [(edges, everyone), ([e for e in edges if "1" not in e], survivors)]
    if design == "tuned-constant":
        excitation, error = largest_amplitude_for(configurations)
    else:  # the daemons' default (or a design given as JSON), untuned: its error on the same configurations
        excitation = DEFAULT_EXCITATION if design == "default" else excitation_from_json(design)
        error = settled_error_for(configurations, excitation)
    diameter = topology.diameter(topology.from_edges(graphs.names(n), edges))
    settings = {"tick_ms": tick_ms, "h": excitation.to_toml(), "staleness_ticks": 25, "window": 40}
    if rest_ms is not None:
        settings["rest_ms"] = rest_ms
    if expect:
        settings["expect"] = n
    from_rest = 0  # trials whose kill found every member at rest
    times_ms: list[float] = []
    failover_cores: list[float] = []  # the survivors' CPU time from the failure until they agreed, per ms of it
    keep = os.environ.get("LEADER_ELECT_BENCH_KEEP")  # a directory to keep the members' logs in, for a look after
    with (tempfile.TemporaryDirectory() if keep is None else contextlib.nullcontext(keep)) as workdir, \
            LocalCluster(Path(workdir), settings) as cluster, \
            ThreadPoolExecutor(max_workers=n) as asking:
        children = None
        if commands:  # `run` members, whose commands' pid files the ledger counts
            pids = Path(workdir) / "pids"
            pids.mkdir()
            cluster.settings.update({"__run__": [sys.executable, "-c", CHILD, str(pids)], "__grace_s__": 2.0})
            children = Children(pids, strict=False)
        # K - 1 more elections over the same members and links, ranked another way (benchmarks/idle_cpu.py):
        # the failover timed is the default election's
        members = [cluster.add(v, start=False, extra=elections_of(i, n, elections)) for i, v in enumerate(ids)]
        for a, b in edges:
            members[int(b) - 1].peers.append(members[int(a) - 1].endpoint)
        for member in members:
            member.start()
        cluster.wait_for_leader(ids[0], timeout=300)
        started = time.monotonic()
        cpu_start = {m.port: cpu_seconds(m.process.pid) for m in members[1:]}
        ledger = SafetyLedger((settings["staleness_ticks"] + settings["window"]) * tick_ms / 1000.0)
        double_claims: list[tuple[float, list]] = []  # samples in which two members claimed (s from the start)
        links = [(members[int(a) - 1].port, members[int(b) - 1].port) for a, b in edges]

        def agreed_on(leader_id: int, stopped: object = None) -> bool:
            """One sweep of every live member, all asked at once (``views_at_once``): fed to the ledger,
            and True if all agree on ``leader_id``. A restarted member joins the ledger's components
            once it is up (``LocalMember.up``): counted from its spawn, the grace ran out before it had
            sockets. ``stopped``: a member stopped with SIGSTOP, which answers nothing, left out."""
            live = [m for m in cluster.alive() if m is not stopped]
            views = views_at_once(live, asking)
            up = [m for m in live if m.up]
            counts = None if children is None else children.by_member({m.member_id: m.port for m in members})
            now = time.monotonic()
            ledger.observe(now, components_of([m.port for m in up], links),
                           {m.port: m.member_id for m in up}, {m.port: views[m.port] for m in up}, counts)
            claiming = [(m.member_id, views[m.port]) for m in up if (views[m.port] or {}).get("is_leader")]
            if len(claiming) >= 2:  # the sample the ledger counted, for a look at what each said
                double_claims.append((round(now - started, 3), claiming))
            return one_stable_leader(views.values()) and next(iter(views.values()))["leader"] == leader_id

        for _ in range(trials):
            if rest_ms != 0:  # an idle cluster rests: kill its leader from there, as in production
                deadline = time.monotonic() + REST_WAIT_S
                while not all_resting(members) and time.monotonic() < deadline:
                    agreed_on(ids[0])  # the ledger looks on meanwhile: what a sample sees holds back to the last
                    time.sleep(0.1)
                from_rest += all_resting(members)
            leader = members[0]
            agreed_on(ids[0])  # the ledger's last look before the kill is now, not before the wait for rest
            survivors_cpu = sum(cpu_seconds(m.process.pid) for m in members[1:])
            killed_at = time.monotonic()
            if failure == "stop":  # silent: no FIN, no RST; killed and restarted once the others agree
                leader.process.send_signal(signal.SIGSTOP)
                wait_until(lambda: agreed_on(ids[1], members[0]), timeout=300, interval=0.01)
            else:
                leader.signal(signal.SIGKILL)
                wait_until(lambda: agreed_on(ids[1]), timeout=300, interval=0.01)
            times_ms.append((time.monotonic() - killed_at) * 1000.0)
            spent_s = sum(cpu_seconds(m.process.pid) for m in members[1:]) - survivors_cpu
            failover_cores.append(spent_s * 1e3 / times_ms[-1])
            if failure == "stop":
                leader.signal(signal.SIGKILL)
            leader.start()
            wait_until(lambda: agreed_on(ids[0]), timeout=300, interval=0.01)
        elapsed = time.monotonic() - started
        cpu = [(cpu_seconds(m.process.pid) - cpu_start[m.port]) / elapsed for m in members[1:]]
    label = design if len(design) <= 22 else excitation.describe()[:22]
    return {"n": n, "topology": kind, "ids": spread, "diameter": diameter, "h": label,
            "amplitude": excitation.describe(), "settled_error": error,
            "p50_ms": percentile(times_ms, 50), "p95_ms": percentile(times_ms, 95),
            "p50_ticks": percentile(times_ms, 50) / tick_ms, "p95_ticks": percentile(times_ms, 95) / tick_ms,
            "cpu_per_member": statistics.mean(cpu), "failover_cores": statistics.median(failover_cores),
            "trials": trials, "from_rest": from_rest,
            "safety": ledger.to_dict(), "double_claims": double_claims}


def etcd_rows(trials: int) -> None:
    """The anchor in the same run: a 3-member etcd, default and tuned timing, kill -9 of its leader."""
    if not etcd_cluster.available():
        print("etcd: skipped, etcd is not on the PATH (Debian packages etcd-server, etcd-client)", flush=True)
        return
    for heartbeat, election in (etcd_cluster.DEFAULT_TIMING, etcd_cluster.TUNED_TIMING):
        with etcd_cluster.EtcdCluster(heartbeat, election) as etcd:
            times_ms = [etcd.kill_leader_ms() for _ in range(trials)]
        label = f"etcd hb {heartbeat}/el {election}"
        print(f"{3:>3} {'etcd':>8} {'':>9} {label:>22} {'':>6} {percentile(times_ms, 50):>8.0f} "
              f"{percentile(times_ms, 95):>8.0f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 16, 32])
    parser.add_argument("--topologies", nargs="+", default=["random", "ring"])
    parser.add_argument("--ids", nargs="+", default=["dense"], choices=["dense", "scattered"],
                        help="IDs 1..N, or N IDs scattered over 1..1000")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--tick-ms", type=float, default=10.0)
    parser.add_argument("--designs", nargs="+", default=["default", "tuned-constant"],
                        help="default (the daemons' default excitation, untuned), tuned-constant, or a "
                             "design as JSON, e.g. '{\"kind\": \"constant\", \"amplitude\": 1e-3}'")
    parser.add_argument("--no-etcd", action="store_true", help="leave out the etcd rows")
    parser.add_argument("--commands", action="store_true", help="`run` members: count their live commands in the "
                        "ledger (2cmd s; docs/SAFETY.md, \"Never two at once\")")
    parser.add_argument("--elections", type=int, nargs="+", default=[1],
                        help="elections per member, one row each: the default one and K - 1 more, ranked another "
                             "way; the failover timed is the default election's")
    parser.add_argument("--failures", nargs="+", default=["kill"], choices=["kill", "stop"],
                        help="how the leader fails, one row each: kill -9, or SIGSTOP (its host goes silent)")
    parser.add_argument("--expect", nargs="+", default=["none"], choices=["none", "all"],
                        help="one row each: without --expect, or every member with --expect N")
    parser.add_argument("--rest-ms", nargs="+", default=[None],  # argparse does not convert a list default
                        type=lambda text: None if text == "default" else float(text),
                        help="the members' rest_ms, one row each: 'default' (theirs) or milliseconds (0: never "
                             "rest); resting members are killed from rest")
    args = parser.parse_args()
    print(f"members run {machine.member_code()}", flush=True)
    print(f"{'N':>3} {'topology':>8} {'ids':>5} {'D':>3} {'h':>22} {'err':>6} {'p50 ms':>8} {'p95 ms':>8} "
          f"{'p50 tk':>7} {'p95 tk':>7} {'CPU/mem':>8} {'fo cores':>8} {'2claim s':>8} {'2cmd s':>7} {'wrong s':>7} "
          f"{'no-ldr s':>8} {'rest':>9} {'probe ms':>8} {'steal':>6}",
          flush=True)
    if not args.no_etcd:
        etcd_rows(args.trials)
    for n in args.sizes:
        for kind in args.topologies:
            for spread in args.ids:
                for design, rest_ms, count, failure, expect in (
                        (d, r, k, f, e) for d in args.designs for r in args.rest_ms for k in args.elections
                        for f in args.failures for e in args.expect):
                    probe, steal = machine.probe_ms(), machine.Steal()  # how fast the host is: the row's last columns
                    row = measure(n, kind, args.trials, args.tick_ms, seed=n, design=design, spread=spread,
                                  rest_ms=rest_ms, commands=args.commands, elections=count, failure=failure,
                                  expect=expect == "all")
                    if len(args.elections) > 1:
                        print(f"{'':>16} {count} election(s) a member", flush=True)
                    if len(args.failures) > 1 or len(args.expect) > 1:
                        print(f"{'':>16} {'kill -9' if failure == 'kill' else 'SIGSTOP'}"
                              f"{f', --expect {n}' if expect == 'all' else ''}", flush=True)
                    commands = f"{row['safety']['two_commands_s']:>7.2f}" if args.commands else f"{'-':>7}"
                    rest = "never" if rest_ms == 0 else f"{row['from_rest']}/{row['trials']}"
                    print(f"{row['n']:>3} {row['topology']:>8} {spread[:5]:>5} {row['diameter']:>3} {row['h']:>22} "
                          f"{row['settled_error']:>6.3f} {row['p50_ms']:>8.0f} {row['p95_ms']:>8.0f} "
                          f"{row['p50_ticks']:>7.0f} {row['p95_ticks']:>7.0f} {row['cpu_per_member']:>7.1%} "
                          f"{row['failover_cores']:>8.2f} "
                          f"{row['safety']['two_claims_s']:>8.2f} {commands} {row['safety']['wrong_stable_s']:>7.2f} "
                          f"{row['safety']['longest_leaderless_s']:>8.2f} {rest:>9} {probe:>8.2f} "
                          f"{steal.share():>6.1%}", flush=True)
                    for at, claiming in row["double_claims"]:  # the views are sampled at once, answered apart
                        print(f"{'':>16} two claims {at} s into the run: {claiming}", flush=True)
                    if design == "tuned-constant":
                        print(f"{'':>16} tuned constant h = {row['amplitude']}", flush=True)


if __name__ == "__main__":
    main()
