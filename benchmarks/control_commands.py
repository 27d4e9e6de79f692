"""How long a control command takes, from start to exit, against a running member (median of N),
and how long a member process takes from its spawn until it answers.

`leader`, `is-leader`, `status` and `set-id` (to the same ID) as real processes, the way a script
or a probe runs them, two commands that talk to no member, and `--help` (the one path that loads
typer); `etcdctl version` beside them when etcd-client is installed. A restarted
member is away for its start-up (a soak counts that time against agreement), so the last row
starts a member beside the running two and asks it until it answers (each ask waits 30 ms), then
stops it by its PID, N times. Prints medians in
ms; asserts nothing.

    python benchmarks/control_commands.py [--runs 20]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from leader_elect.node import client
from leader_elect.ops.local import LocalCluster, LocalMember

#: As an installed package runs: its modules compiled once (pip compiles them; where PYTHONDONTWRITEBYTECODE
#: is set, as in this CI image, every run would compile every module it imports, a third of its time).
ENV = {name: value for name, value in os.environ.items() if name != "PYTHONDONTWRITEBYTECODE"}


def timed(command: list[str], runs: int) -> float:
    """Median ms of ``command`` (``{n}`` in a part becomes the run's number, for a fresh file each run),
    after one run that is not counted (it writes the bytecode the others read)."""
    times = []
    for n in range(-1, runs):
        began = time.perf_counter()
        subprocess.run([part.replace("{n}", str(n)) for part in command], capture_output=True, timeout=60, env=ENV)
        if n >= 0:
            times.append(time.perf_counter() - began)
    return statistics.median(times) * 1000.0


def start_until_answering(member: LocalMember, runs: int) -> float:
    """Median ms from spawning ``member`` until it answers a leader query; stopped by its PID each time."""
    times = []
    for _ in range(runs):
        began = time.perf_counter()
        member.start()
        try:
            while True:
                try:
                    client.leader(member.endpoint, 0.03)
                    break
                except client.Unreachable:
                    if time.perf_counter() - began > 60:
                        raise RuntimeError("the member did not answer within 60 s") from None
            times.append(time.perf_counter() - began)
        finally:
            member.signal(9)
    return statistics.median(times) * 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    args = parser.parse_args()
    cli = [sys.executable, "-m", "leader_elect"]
    with tempfile.TemporaryDirectory() as workdir, LocalCluster(Path(workdir)) as cluster:
        first = cluster.add(3)
        cluster.add(6, [first])
        cluster.wait_for_leader(3)
        endpoint = ["--connect", first.endpoint]
        keys = Path(workdir) / "keys"
        rows = {"leader": [*cli, "leader", *endpoint], "is-leader": [*cli, "is-leader", *endpoint],
                "status": [*cli, "status", *endpoint], "set-id (same id)": [*cli, "set-id", "3", *endpoint],
                "keys generate (a client key)": [*cli, "keys", "generate", str(keys), "--name", "ops-{n}"],
                "logs recover of a missing file (exit 2)": [*cli, "logs", "recover", str(keys / "none.mcap")],
                "replay --help (typer prints it)": [*cli, "replay", "--help"],
                "python -c pass (the interpreter alone)": [sys.executable, "-c", "pass"]}
        for label, command in rows.items():
            print(f"{label:<40} {timed(command, args.runs):7.0f} ms", flush=True)
        joiner = cluster.add(9, [first], start=False)
        print(f"{'member start until it answers':<40} {start_until_answering(joiner, args.runs):7.0f} ms", flush=True)
    etcdctl = shutil.which("etcdctl")
    if etcdctl is None:
        print(f"{'etcdctl version':<40} skipped: etcdctl is not on the PATH (Debian package etcd-client)")
    else:
        print(f"{'etcdctl version':<40} {timed([etcdctl, 'version'], args.runs):7.0f} ms")


if __name__ == "__main__":
    main()
