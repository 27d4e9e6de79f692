"""Where a member's round goes: CPU per round of one hub member, split by phase, recording on.

The hub is a real ``MemberDaemon`` run in a thread of this process (so its methods can be timed
with ``time.thread_time``), its ``--neighbours`` are real member processes; all at a 10 ms tick,
``--rest-ms 0`` by default (a round every tick, as while anything moves) or the default rest
with ``--rest``. After a warm-up, the hub thread's CPU (from /proc, so the timing itself is
included) is divided by its rounds, and each timed phase is shown in µs a round. Phases nest
(``_carry`` sends what ``each`` or ``receive`` stepped, through ``Driver.feed``, ``Member.step``...),
so they do not add up. Asserts nothing.

    python benchmarks/round_cost.py [--neighbours 4] [--seconds 15] [--rest] [--no-record]
"""

from __future__ import annotations

import argparse
import collections
import functools
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import leader_elect.node.daemon as daemon_module
from leader_elect.core.driver import Driver
from leader_elect.core.elections import Elections
from leader_elect.core.member import Member
from leader_elect.node.daemon import MemberDaemon
from leader_elect.node.settings import build_settings
from leader_elect.node.transport import Transport
from leader_elect.ops.local import LocalCluster
from leader_elect.ops.ports import free_port
from leader_elect.record.sink import RecordingSink
from leader_elect.record.writer import Recorder

spent: collections.Counter[str] = collections.Counter()


def timed(owner: Any, name: str) -> None:
    """Wrap ``owner.name`` so that its thread CPU is added to ``spent[name]``."""
    original = getattr(owner, name)

    @functools.wraps(original)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        began = time.thread_time()
        try:
            return original(*args, **kwargs)
        finally:
            spent[name] += time.thread_time() - began

    setattr(owner, name, wrapper)


def timed_generator(owner: Any, name: str) -> None:
    """As ``timed``, for a generator: only the time inside it counts, not the caller's between items."""
    original: Callable[..., Iterator[Any]] = getattr(owner, name)

    def wrapper(*args: Any, **kwargs: Any) -> Iterator[Any]:
        items = original(*args, **kwargs)
        while True:
            began = time.thread_time()
            try:
                item = next(items)
            except StopIteration:
                spent[name] += time.thread_time() - began
                return
            spent[name] += time.thread_time() - began
            yield item

    setattr(owner, name, wrapper)


def instrument() -> None:
    timed(Transport, "wait")
    timed_generator(Transport, "drain")
    timed(Transport, "send_peer")
    timed(MemberDaemon, "_handle")
    timed(MemberDaemon, "_carry")
    timed(Elections, "each")
    timed(Elections, "receive")
    timed(Driver, "feed")
    timed(Member, "step")
    timed(Member, "tick")
    timed(Member, "receive")
    for name in ("input", "received", "step", "maybe_flush"):
        timed(RecordingSink, name)
    timed(daemon_module, "decode")
    timed(daemon_module, "encode_sends")


def thread_cpu_s(native_id: int) -> float:
    """User + system time of one thread of this process."""
    stat = Path(f"/proc/self/task/{native_id}/stat").read_text()
    fields = stat[stat.rindex(")") + 2:].split()
    return (int(fields[11]) + int(fields[12])) / 100.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--neighbours", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--rest", action="store_true", help="the default rest instead of a round every tick")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    settings: dict[str, Any] = {"tick_ms": 10} if args.rest else {"tick_ms": 10, "rest_ms": 0}
    instrument()
    with tempfile.TemporaryDirectory() as folder, LocalCluster(Path(folder), settings) as cluster:
        neighbours = [cluster.add(i + 2) for i in range(args.neighbours)]
        hub = build_settings({**settings, "id": 1, "bind": f"tcp://127.0.0.1:{free_port()}",
                              "peers": [n.endpoint for n in neighbours]})
        directory = Path(folder) / "hub"
        directory.mkdir()
        factory = None if args.no_record else \
            (lambda header: Recorder(directory, "hub", "run", header, retention=hub.retention))
        daemon = MemberDaemon(hub.config, hub.bind, hub.peers, hub.tick_ms, quiet=True, recorder_factory=factory)
        thread = threading.Thread(target=daemon.run, kwargs={"install_signals": False}, name="hub")
        thread.start()
        try:
            time.sleep(8.0)  # warm-up: the election and the first rest are not what we measure
            spent.clear()
            ticks, cpu, began = daemon.ticks, thread_cpu_s(thread.native_id), time.monotonic()
            time.sleep(args.seconds)
            phases, rounds = dict(spent), daemon.ticks - ticks
            cpu, elapsed = thread_cpu_s(thread.native_id) - cpu, time.monotonic() - began
        finally:
            daemon.request_stop()
            thread.join(30)
    mode = "default rest" if args.rest else "a round every tick"
    print(f"hub with {args.neighbours} neighbours, {mode}, recording {'off' if args.no_record else 'on'}: "
          f"{cpu / elapsed:.2%} of a core (hub thread), {rounds} rounds, {cpu / rounds * 1e6:.0f} µs a round")
    for name, seconds in sorted(phases.items(), key=lambda item: -item[1]):
        print(f"  {name:<14} {seconds / rounds * 1e6:7.1f} µs a round")


if __name__ == "__main__":
    main()
