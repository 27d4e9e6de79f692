"""Where a replay's time goes: one member's chain of a synthesised 16-member run, on one core, by phase.

The run is synthesised as benchmarks/fleet_analysis.py does (the real members on the virtual-time
network, recorded by the daemon's own sink), ``--minutes`` long. Then one member's chain is read,
its received messages decoded again, its inputs fed to a fresh state machine (receive and tick
timed apart), and the whole replay of that chain timed; each ``--repeat`` times, medians shown.
The rest of the replay (what is not reading, decoding or the state machine) is comparing. Asserts
nothing.

    python benchmarks/replay_cost.py [--minutes 5] [--member 1] [--repeat 5]
"""

from __future__ import annotations

import argparse
import gc
import statistics
import tempfile
import time
from pathlib import Path

from fleet_analysis import synthesise

from leader_elect.core.config import MemberConfig
from leader_elect.core.inputs import read_input, received_message
from leader_elect.core.member import Member
from leader_elect.record import replay as replay_module
from leader_elect.record.reader import member_files, numbered_inputs, read_file


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument("--member", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        run = Path(folder) / "fleet"
        synthesise(run, 16, args.minutes, 4, 10.0, 1)
        files = member_files(run)[f"m{args.member}"]
        phases: dict[str, list[float]] = {"read": [], "decode": [], "receive": [], "tick": [], "replay": []}
        gc.disable()  # as replay_member runs
        try:
            for _ in range(args.repeat):
                started = time.perf_counter()
                entries = [entry for file in files for entry in read_file(file).entries]
                phases["read"].append(time.perf_counter() - started)
                header = next(e.data for e in entries if e.topic == "/config")
                body = [e for e in entries if e.topic != "/config"]
                records = list(numbered_inputs([e.data for e in body if e.topic == "/input"]))
                started = time.perf_counter()
                messages = [received_message(r) if r["kind"] == "receive" else None for _, r in records]
                phases["decode"].append(time.perf_counter() - started)
                member = Member(MemberConfig.from_dict(header["config"]), tuple(header["seeds"]))
                receiving = ticking = 0.0
                for (_, record), message in zip(records, messages, strict=True):
                    started = time.perf_counter()
                    if message is not None:
                        member.receive(message)
                        receiving += time.perf_counter() - started
                    elif record["kind"] == "tick":
                        member.tick(record.get("elapsed", 1))
                        ticking += time.perf_counter() - started
                    else:
                        member.step(read_input(record))
                phases["receive"].append(receiving)
                phases["tick"].append(ticking)
                started = time.perf_counter()
                report = replay_module.replay_member(f"m{args.member}", files)
                phases["replay"].append(time.perf_counter() - started)
                assert report.difference is None, report.difference
        finally:
            gc.enable()
    receives = sum(message is not None for message in messages)
    ticks = sum(record["kind"] == "tick" for _, record in records)
    median = {name: statistics.median(values) for name, values in phases.items()}
    whole = median["replay"]
    print(f"member {args.member}, {args.minutes:g} min: {len(records)} inputs ({receives} received, {ticks} ticks), "
          f"replay {whole:.3f} s = {len(records) / whole:.0f} inputs/s on one core")
    for name in ("read", "decode", "receive", "tick"):
        print(f"  {name:8} {median[name]:.3f} s  {median[name] / whole:4.0%}")
    print(f"  {'compare':8} {whole - sum(median[n] for n in ('read', 'decode', 'receive', 'tick')):.3f} s  (the rest)")
    print(f"  in the state machine: a received message {median['receive'] / receives * 1e6:.2f} us, "
          f"a round {median['tick'] / ticks * 1e6:.1f} us (timing included)")


if __name__ == "__main__":
    main()
