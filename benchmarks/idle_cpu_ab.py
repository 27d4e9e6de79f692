"""Idle CPU of two checkouts, interleaved: is a change cheaper, beyond the noise between runs?

Run to run, ``idle_cpu.py``'s rows move by 10-20% on this shared machine (etcd's own row moved
from 1.3% to 1.7% between two runs), more than most changes save. So this runs one
``idle_cpu.members_row`` at a time (``--members`` on a ring, ``--neighbours`` each, recording on),
alternating the checkouts (A B, then B A, ...), ``--pairs`` times, resting (the default) and
never resting (``rest_ms`` 0), and prints every run and the median of each; with ``--elections K``,
resting with one election and resting with K instead (and the ratio of their medians). Each row runs in a
subprocess whose working directory and PYTHONPATH are the checkout, so its member processes
(``python -m leader_elect``, which puts the working directory first on the path) run that
checkout's code. Make a checkout of the commit to compare with ``git worktree add``. Asserts nothing.

    python benchmarks/idle_cpu_ab.py A_CHECKOUT B_CHECKOUT [--pairs 3] [--members 4] [--neighbours 2] [--elections K]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROW = """
import json, sys
sys.path.insert(0, "benchmarks")
import idle_cpu
members, neighbours, seconds, never = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4] == "never"
elections = int(sys.argv[5])
print(json.dumps(idle_cpu.members_row(members, neighbours, seconds, True, 0 if never else None, elections)))
"""


def row(checkout: Path, mode: str, args: argparse.Namespace) -> float:
    """The median member's CPU share in one run of the row (``mode``: "never", or resting with that many
    elections), with ``checkout``'s code."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    never, elections = mode == "never", 1 if mode in ("never", "resting") else int(mode.split()[0])
    done = subprocess.run([sys.executable, "-c", ROW, str(args.members), str(args.neighbours), str(args.seconds),
                           "never" if never else "resting", str(elections)], cwd=checkout, env=env,
                          capture_output=True, text=True, timeout=900, check=True)
    return statistics.median(json.loads(done.stdout.strip().splitlines()[-1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkouts", type=Path, nargs=2)
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--members", type=int, default=4)
    parser.add_argument("--neighbours", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--elections", type=int, default=1, help="K > 1: resting with 1 and with K elections")
    args = parser.parse_args()
    checkouts = [path.resolve() for path in args.checkouts]
    modes = ("resting", "never") if args.elections == 1 else ("1 election", f"{args.elections} elections")
    runs: dict[tuple[Path, str], list[float]] = {(c, m): [] for c in checkouts for m in modes}
    for pair in range(args.pairs):
        for mode in modes:
            for checkout in checkouts if pair % 2 == 0 else checkouts[::-1]:
                share = row(checkout, mode, args)
                runs[(checkout, mode)].append(share)
                print(f"{checkout}  {mode:<8} {share:6.2%}", flush=True)
    print(f"{args.members} members, {args.neighbours} neighbours each, recording on, {args.seconds:g} s a run; "
          "median member, median of the runs:")
    for (checkout, mode), shares in runs.items():
        print(f"  {str(checkout):<40} {mode:<8} {statistics.median(shares):6.2%}   runs "
              + " ".join(f"{s:.2%}" for s in shares))
    if args.elections > 1:
        for checkout in checkouts:
            one, many = (statistics.median(runs[(checkout, mode)]) for mode in modes)
            print(f"  {str(checkout):<40} {modes[1]} / one: {many / one:.2f}x")


if __name__ == "__main__":
    main()
