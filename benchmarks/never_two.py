"""Never two at once: `leader-elect run` commands through stalls, slow stops and resumes, measured.

The cases of docs/SAFETY.md ("Never two at once"), each with real `run` members on a line on
127.0.0.1 (tick 10 ms, the default lease), every command counted from its own pid file every 5 ms
(leader_elect/ops/commands.py):

- ``stall``: SIGSTOP of the leader's member (not its supervisor or command) for --stall-s, then
  SIGCONT: the longest time two commands lived at once, when the stalled command died (after the
  stop), when the next leader's started (after the old one died), and when the first leader's
  command came back after SIGCONT;
- ``slow-stop``: a command that takes --slow-s to exit after SIGTERM (grace 4 s) while a lower ID
  joins: the overlap, and the gap from the old command's exit to the new one's start;
- ``resume-claims``: four members on a line, the leader's member stopped --stall-s and continued:
  every member asked at once every 10 ms for 3 s after SIGCONT, the time two members claimed
  ``is_leader`` in one answer round;
- ``load``: the same ``stall`` case with two busy loops on both cores, and a leader left alone for
  --load-s under them: how often its lease ran out (a flap) while it merely ran slow.

Prints one row per case and trial, then the medians. Asserts nothing.

    python benchmarks/never_two.py [--trials 3] [--stall-s 3] [--slow-s 2.5] [--load-s 60]
        [--cases stall slow-stop resume-claims load]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

from leader_elect.ops.commands import CHILD, Children, line, run_settings
from leader_elect.ops.local import LocalCluster, LocalMember, views_at_once


def _ended(children: Children, owner: int, after: float) -> float | None:
    """When ``owner``'s command stopped counting, at or after ``after`` (seconds on the Children clock)."""
    alive = False
    for at, owners in children.timeline:
        if owner in owners:
            alive = True
        elif alive and at >= after:
            return at
    return None


def _started(children: Children, owner: int, after: float) -> float | None:
    return next((at for at, owners in children.timeline if at >= after and owner in owners), None)


@contextmanager
def busy_loops(count: int) -> Iterator[None]:
    loops = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def stall(workdir: Path, stall_s: float) -> dict:
    pids = workdir / "pids"
    pids.mkdir(parents=True)
    children = Children(pids, strict=False)
    with LocalCluster(workdir, run_settings(pids, grace_s=4.0)) as cluster:
        three, five, _ = line(cluster, [3, 5, 7])
        cluster.wait_for_leader(3, timeout=120)
        children.wait_for(3, timeout=60)
        assert three.process is not None
        stopped = time.monotonic() - children.started
        three.process.send_signal(signal.SIGSTOP)
        try:
            children.watch(stall_s)
        finally:
            three.process.send_signal(signal.SIGCONT)
        resumed = time.monotonic() - children.started
        children.wait_for(3, timeout=60)
        children.watch(0.5)
        lease_kills = _job_ends(cluster.members[0], "lease")
    died = _ended(children, 3, stopped)
    taken = _started(children, 5, stopped)
    back = _started(children, 3, resumed)
    return {"case": f"stall {stall_s:g} s", "two_at_once_s": children.overlap_s,
            "old_died_after_stop_s": None if died is None else round(died - stopped, 3),
            "next_started_after_old_died_s": None if taken is None or died is None else round(taken - died, 3),
            "back_after_sigcont_s": None if back is None else round(back - resumed, 3), "lease_kills": lease_kills}


def slow_stop(workdir: Path, slow_s: float) -> dict:
    pids = workdir / "pids"
    pids.mkdir(parents=True)
    children = Children(pids, strict=False)
    with LocalCluster(workdir, run_settings(pids, CHILD, str(slow_s), grace_s=4.0)) as cluster:
        _, _, seven = line(cluster, [3, 5, 7])
        cluster.wait_for_leader(3, timeout=120)
        children.wait_for(3, timeout=60)
        joined = time.monotonic() - children.started
        cluster.add(2, [seven])
        children.wait_for(2, timeout=60)
        children.watch(0.5)
    died = _ended(children, 3, joined)
    taken = _started(children, 2, joined)
    return {"case": f"slow stop {slow_s:g} s, lower ID joins", "two_at_once_s": children.overlap_s,
            "old_ran_after_join_s": None if died is None else round(died - joined, 3),
            "next_started_after_old_died_s": None if taken is None or died is None else round(taken - died, 3)}


def resume_claims(workdir: Path, stall_s: float) -> dict:
    pids = workdir / "pids"
    pids.mkdir(parents=True)
    with LocalCluster(workdir, run_settings(pids, grace_s=4.0)) as cluster, ThreadPoolExecutor(max_workers=4) as pool:
        members = line(cluster, [3, 5, 7, 9])
        cluster.wait_for_leader(3, timeout=120)
        first = members[0]
        assert first.process is not None
        first.process.send_signal(signal.SIGSTOP)
        time.sleep(stall_s)  # the stall itself is the case
        first.process.send_signal(signal.SIGCONT)
        rounds = two = 0
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            views = views_at_once(members, pool)
            rounds += 1
            if sum(1 for view in views.values() if view and view.get("is_leader")) > 1:
                two += 1
            time.sleep(0.01)
    return {"case": f"4 on a line, leader paused {stall_s:g} s: claims after SIGCONT", "answer_rounds": rounds,
            "rounds_with_two_claims": two}


def load(workdir: Path, stall_s: float, load_s: float) -> list[dict]:
    with busy_loops(2):
        rows = [{**stall(workdir / "stall", stall_s), "case": f"stall {stall_s:g} s, two busy loops"}]
        pids = workdir / "alone" / "pids"
        pids.mkdir(parents=True)
        children = Children(pids, strict=False)
        with LocalCluster(workdir / "alone", run_settings(pids, grace_s=4.0)) as cluster:
            line(cluster, [3, 5, 7])
            cluster.wait_for_leader(3, timeout=120)
            children.wait_for(3, timeout=60)
            children.watch(load_s)
            lease_kills = _job_ends(cluster.members[0], "lease")
        rows.append({"case": f"leader under two busy loops for {load_s:g} s", "two_at_once_s": children.overlap_s,
                     "lease_kills": lease_kills, "commands_started": len(children.generations)})
    return rows


def _job_ends(member: LocalMember, reason: str) -> int:
    return sum(1 for r in member.log_records() if r.get("event") == "job-ended" and r.get("reason") == reason)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--stall-s", type=float, default=3.0)
    parser.add_argument("--slow-s", type=float, default=2.5)
    parser.add_argument("--load-s", type=float, default=60.0)
    parser.add_argument("--cases", nargs="+", default=["stall", "slow-stop", "resume-claims", "load"],
                        choices=["stall", "slow-stop", "resume-claims", "load"])
    args = parser.parse_args()
    print(f"load before: {os.getloadavg()[0]:.2f}", flush=True)
    rows: list[dict] = []
    for trial in range(args.trials):
        for case in args.cases:
            with tempfile.TemporaryDirectory() as directory:
                workdir = Path(directory)
                if case == "stall":
                    found = [stall(workdir, args.stall_s)]
                elif case == "slow-stop":
                    found = [slow_stop(workdir, args.slow_s)]
                elif case == "resume-claims":
                    found = [resume_claims(workdir, args.stall_s)]
                else:
                    found = load(workdir, args.stall_s, args.load_s)
            for row in found:
                print(json.dumps({"trial": trial, **row}), flush=True)
            rows += found
    print("\nmedians over the trials:")
    for case in dict.fromkeys(row["case"] for row in rows):
        same = [row for row in rows if row["case"] == case]
        keys = [k for k in same[0] if k != "case"]
        medians = {k: statistics.median([row[k] for row in same if row.get(k) is not None] or [float("nan")])
                   for k in keys}
        print(f"  {case}: " + ", ".join(f"{k} {v:g}" for k, v in medians.items()))


if __name__ == "__main__":
    main()
