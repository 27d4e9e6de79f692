"""How tests/data/rules7-run was made: six members on lossy links (5% lost, 3% twice) through churn,
on the virtual-time network, each recorded by the daemon's own sink and recorder. Run by the members
of commit fd28d37 (before the state machine was made faster), so that replaying it with today's
members proves they behave the same, input for input:

    cd CHECKOUT_OF_fd28d37 && python PATH/TO/make_rules7_run.py OUT_DIR
"""
from __future__ import annotations

import sys
from pathlib import Path

from leader_elect.core.config import MemberConfig
from leader_elect.record.sink import RecordingSink
from leader_elect.record.writer import Recorder
from leader_elect.sim.virtual import Network, VirtualNet

SECOND = 1_000_000_000
EPOCH = 1_800_000_000 * SECOND
run = Path(sys.argv[1])
# Endpoints are labels on the virtual network: nothing is dialled.
net = VirtualNet(11, Network(delay_min_ms=0.2, delay_max_ms=4.0, loss=0.05, duplicate=0.03))
ids = {"a": 7, "b": 3, "c": 12, "d": 5, "e": 9, "f": 4}
ep = {n: f"tcp://10.1.0.{i + 1}:7700" for i, n in enumerate(ids)}
links = [("a", "b"), ("b", "c"), ("c", "d"), ("d", "e"), ("e", "f"), ("f", "a"), ("a", "d")]
seeds = {n: tuple(ep[y] for x, y in links if x == n) for n in ids}


def start(name: str, member_id: int) -> None:
    def sink_for(config: MemberConfig) -> RecordingSink:
        header = {"config": config.to_dict(), "seeds": list(seeds[name]), "tick_ms": 10.0, "bind": ep[name],
                  "process": f"{name}-{net.now_ns}"}
        return RecordingSink(lambda extra: Recorder(run, name, "churn", {**header, **extra},
                                                    clock_ns=lambda: EPOCH + net.now_ns), log=print,
                             clock=lambda: net.now_ns / 1e9)
    net.add(MemberConfig(member_id, ep[name], advertise=f"{name}.example:8080"), seeds[name], sink_for=sink_for)


for n, i in ids.items():
    start(n, i)
net.run_until(int(2 * SECOND))
net.crash(ep["b"], closes_links=True)          # the leader dies (kill -9)
net.run_until(int(3.5 * SECOND))
start("b", 3)                                   # and comes back
net.run_until(int(5 * SECOND))
net.set_id(ep["c"], 2)                          # a lower ID takes over
net.run_until(int(6.5 * SECOND))
net.partition({ep["a"], ep["b"], ep["f"]}, {ep["c"], ep["d"], ep["e"]})
net.run_until(int(8 * SECOND))
net.heal()
net.run_until(int(9.5 * SECOND))
net.leave(ep["c"])                              # the leader leaves with a BYE
net.run_until(int(11 * SECOND))
net.crash(ep["e"])                              # a host vanishes: only staleness tells
net.run_until(int(12.5 * SECOND))
for node in net.live().values():
    node.sink.close()
print("delivered", net.delivered, "lost", net.lost, "duplicated", net.duplicated)
