"""What an election costs a member: bytes per message, CPU per round, for 1, 10 and 100 elections a member.

Four real daemons' state (``Elections``, core/elections.py: one ``Member`` per election) on a full mesh, in
memory: each round every member ticks all its elections, its sends are merged into one wire message per
neighbour, encoded, decoded by the neighbour and received, as the daemons do, without sockets. Each
election ranks the members differently (election j: member i has ID 1 + (i + j) % 4). After every election
has settled, it prints the bytes of one ESTIMATES frame and the CPU time (process time) per member per
round: awake (members that never rest, once every election is stable: what a round costs while an election
elects) and at rest (once every election rests, as an idle cluster does; a round then covers a rest of
ticks); asserts nothing. Idle CPU of real processes:
``python benchmarks/idle_cpu.py --elections K``. ``--expect``: each row again with every member run with
``--expect 4`` (its membership digest in every frame, core/membership.py). ``--record``: every election
records as a daemon's does (a RecordingSink to MCAP files and their journals in a temporary directory,
flushed each round), so the rows are what a resting round costs a recording member, sockets apart.

    python benchmarks/election_cost.py [--elections 1 10 100] [--rounds 300] [--expect] [--record]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from leader_elect.core.config import MemberConfig
from leader_elect.core.driver import Driver
from leader_elect.core.elections import Elections, WireStep
from leader_elect.core.inputs import Start, Tick
from leader_elect.core.member import Member
from leader_elect.core.membership import Membership
from leader_elect.core.protocol import Estimates, decode, encode_sends
from leader_elect.record.sink import RecordingSink
from leader_elect.record.writer import Recorder

MEMBERS = 4


def build(count: int, expect: bool = False, directory: Path | None = None,
          rest_ticks: int | None = None) -> dict[str, Elections]:
    """``directory``: every election records there, as the daemon's do; ``rest_ticks`` 1: members never rest."""
    endpoints = [f"tcp://10.0.0.{i + 1}:7700" for i in range(MEMBERS)]
    nodes = {}
    for i, endpoint in enumerate(endpoints):
        first = MemberConfig(1 + i, endpoint, expect=MEMBERS if expect else None, rest_ticks=rest_ticks)
        node = nodes[endpoint] = Elections(endpoint, Membership.of(first) if expect else None)
        for j in range(count):
            name = "default" if j == 0 else f"election-{j}"
            config = MemberConfig(1 + (i + j) % MEMBERS, endpoint, expect=first.expect, rest_ticks=rest_ticks)
            member = Member(config, tuple(e for e in endpoints if e != endpoint))
            node.add(name, Driver(member) if directory is None else Driver(member, _sink(directory, f"{i}-{name}")),
                     start=False)
    return nodes


def _sink(directory: Path, name: str) -> RecordingSink:
    return RecordingSink(lambda extra: Recorder(directory, name, "bench", {"election": name, **extra}), print)


def deliver(nodes: dict[str, Elections], sender: str, step: WireStep, sizes: list[int]) -> None:
    for endpoint, message, frames in encode_sends(step.sends):
        if type(message) is Estimates:
            sizes.append(len(frames[0]))
        received = decode(frames)
        deliver(nodes, endpoint, nodes[endpoint].receive(received, sender.encode()), sizes)


def round_of(nodes: dict[str, Elections], sizes: list[int]) -> None:
    for endpoint, node in nodes.items():
        deliver(nodes, endpoint, node.each(Tick(node.pace)), sizes)
        for _, driver in node.drivers.items():
            if isinstance(driver.sink, RecordingSink):
                driver.sink.maybe_flush()  # as the daemon does after each round


def stable(nodes: dict[str, Elections]) -> bool:
    return all(member.readout.state == "stable" for node in nodes.values() for _, member in node.members())


def settled(nodes: dict[str, Elections]) -> bool:
    return stable(nodes) and all(member.pace > 1 for node in nodes.values() for _, member in node.members())


def measure(count: int, rounds: int, expect: bool = False, record: bool = False) -> dict[str, float]:
    """CPU per member per round of members that never rest (awake), once every election is stable, and of
    members at rest, once every election rests (``rounds_to_rest``: how many rounds that took)."""
    with tempfile.TemporaryDirectory() as awake_dir, tempfile.TemporaryDirectory() as rest_dir:
        awake_us, _, _ = _measure(build(count, expect, Path(awake_dir) if record else None, rest_ticks=1),
                                  rounds, stable)
        rest_us, rounds_to_rest, size = _measure(build(count, expect, Path(rest_dir) if record else None),
                                                 rounds, settled)
    return {"bytes": size, "awake_us": awake_us, "awake_rounds": rounds_to_rest, "rest_us": rest_us}


def _measure(nodes: dict[str, Elections], rounds: int, ready: Callable[[dict[str, Elections]], bool]) \
        -> tuple[float, int, float]:
    """(CPU µs per member per round over ``rounds`` rounds once ``ready``, the rounds until then, the mean bytes
    of an ESTIMATES frame meanwhile)."""
    sizes: list[int] = []
    for endpoint, node in nodes.items():
        deliver(nodes, endpoint, node.each(Start()), sizes)
    before = 0
    while not ready(nodes) and before < 5000:
        round_of(nodes, sizes)
        before += 1
    sizes.clear()
    began = time.process_time()
    for _ in range(rounds):
        round_of(nodes, sizes)
    spent_s = time.process_time() - began
    leaders = {name: {m.readout.leader for node in nodes.values() for n, m in node.members() if n == name}
               for name, _ in next(iter(nodes.values())).members()}
    assert all(len(found) == 1 for found in leaders.values()), leaders  # every election agreed
    for node in nodes.values():
        for _, driver in node.drivers.items():
            if isinstance(driver.sink, RecordingSink):
                driver.sink.close()
    return spent_s / (rounds * MEMBERS) * 1e6, before, sum(sizes) / len(sizes)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elections", type=int, nargs="+", default=[1, 10, 100])
    parser.add_argument("--rounds", type=int, default=300)
    parser.add_argument("--expect", action="store_true", help="each row again with --expect 4")
    parser.add_argument("--record", action="store_true", help="every election records to MCAP files, flushed a round")
    args = parser.parse_args()
    print(f"{MEMBERS} members, full mesh, in memory (encode, decode, merge included"
          f"{', recording on' if args.record else ''}); per member per round")
    print(f"{'elections':>9} {'bytes/ESTIMATES':>16} {'CPU awake':>12} {'rounds to rest':>15} {'CPU at rest':>12}")
    base = None
    for count, expect in ((c, e) for c in args.elections for e in ((False, True) if args.expect else (False,))):
        row = measure(count, args.rounds, expect, args.record)
        base = base or row
        label = f"{count}{' +expect' if expect else ''}"
        print(f"{label:>9} {row['bytes']:>16.0f} {row['awake_us']:>10.0f}us {row['awake_rounds']:>15} "
              f"{row['rest_us']:>10.0f}us   ({row['rest_us'] / base['rest_us']:.1f}x one election at rest)",
              flush=True)


if __name__ == "__main__":
    main()
