"""How long a control command takes, from start to exit, against a running member (median of N).

`leader`, `is-leader`, `status` and `set-id` (to the same ID) as real processes, the way a script
or a probe runs them; `etcdctl version` beside them when etcd-client is installed. Prints
medians in ms; asserts nothing.

    python benchmarks/control_commands.py [--runs 20]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from leader_elect.ops.local import LocalCluster


def timed(command: list[str], runs: int) -> float:
    times = []
    for _ in range(runs):
        began = time.perf_counter()
        subprocess.run(command, capture_output=True, timeout=60)
        times.append(time.perf_counter() - began)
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
        rows = {"leader": [*cli, "leader", *endpoint], "is-leader": [*cli, "is-leader", *endpoint],
                "status": [*cli, "status", *endpoint], "set-id (same id)": [*cli, "set-id", "3", *endpoint],
                "python -c pass (the interpreter alone)": [sys.executable, "-c", "pass"]}
        for label, command in rows.items():
            print(f"{label:<40} {timed(command, args.runs):7.0f} ms", flush=True)
    etcdctl = shutil.which("etcdctl")
    if etcdctl is None:
        print(f"{'etcdctl version':<40} skipped: etcdctl is not on the PATH (Debian package etcd-client)")
    else:
        print(f"{'etcdctl version':<40} {timed([etcdctl, 'version'], args.runs):7.0f} ms")


if __name__ == "__main__":
    main()
