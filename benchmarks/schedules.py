"""How many seeded random schedules the explorer checks, on every core (leader_elect/sim/schedules.py).

Runs seeds FIRST, FIRST + 1, ... in a process pool for ``--seconds`` of wall time, and prints
the schedules explored, the virtual time they covered, the checks made, the schedules per
minute, and every failing seed with the command that replays it. Asserts nothing.

    python benchmarks/schedules.py [--seconds 60] [--first 100000] [--jobs 2]
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from leader_elect.sim.schedules import explore

BATCH = 20


def run_batch(first: int) -> list[tuple[int, bool, float, int, str]]:
    outcomes = [explore(seed) for seed in range(first, first + BATCH)]
    return [(o.seed, o.ok, o.virtual_ms, o.checks, o.replay_command()) for o in outcomes]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--first", type=int, default=100_000,
                        help="first seed (the test suite runs 0..35, 0..299 with --run-slow)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    started = time.monotonic()
    explored = checks = 0
    virtual_ms = 0.0
    failing: list[str] = []
    next_first = args.first
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        pending = set()
        while time.monotonic() - started < args.seconds or pending:
            while time.monotonic() - started < args.seconds and len(pending) < 2 * args.jobs:
                pending.add(pool.submit(run_batch, next_first))
                next_first += BATCH
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                for seed, ok, virtual, made, command in future.result():
                    explored += 1
                    checks += made
                    virtual_ms += virtual
                    if not ok:
                        failing.append(f"seed {seed}: {command}")
    elapsed = time.monotonic() - started
    print(f"{explored} schedules (seeds {args.first}..{next_first - 1}) in {elapsed:.0f} s on {args.jobs} processes: "
          f"{explored / elapsed * 60:.0f} per minute, {virtual_ms / 1000:.0f} s of virtual time, {checks} checks; "
          f"{len(failing)} broke a promise", flush=True)
    for line in failing:
        print(f"  {line}")


if __name__ == "__main__":
    main()
