"""A fingerprint of the members' behaviour: the hash of every Step every member took over explorer schedules.

Run it in two checkouts (each from its own directory) to check that a change meant to be only
faster changes nothing the members do: the same digest means the same sends, events, tick
records, readouts, paces and estimates, input for input, over every schedule (joins, crashes,
leaves, ID changes, partitions, loss and duplication on the virtual-time network). Asserts
nothing; prints one digest per seed and one for all of them.

    python benchmarks/behaviour_digest.py [--first 0] [--count 60]
"""

from __future__ import annotations

import argparse
import hashlib
from typing import Any

from leader_elect.core.driver import Driver
from leader_elect.core.inputs import Input
from leader_elect.core.outputs import Step
from leader_elect.sim import schedules


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first", type=int, default=0)
    parser.add_argument("--count", type=int, default=60)
    args = parser.parse_args()
    digest = hashlib.sha256()
    feed = Driver.feed  # every input of every member of every election passes here

    def hashed_feed(self: Driver, value: Input, record: Any = None) -> Step:
        step = feed(self, value, record)
        member = self.member
        # (kind, details): what the digest hashed before inputs were values, so digests compare across the change
        digest.update(repr((member.config.endpoint, value.kind, value.details(), step.sends, step.events, step.tick,
                            step.readout, member.pace, member.x)).encode())
        return step

    Driver.feed = hashed_feed  # type: ignore[method-assign]
    for seed in range(args.first, args.first + args.count):
        outcome = schedules.explore(seed)
        print(f"seed {seed}: {digest.hexdigest()[:16]} ({outcome.delivered} messages delivered)", flush=True)
    print(f"all {args.count} schedules from seed {args.first}: {digest.hexdigest()}")


if __name__ == "__main__":
    main()
