"""The peer links' heartbeats (core/defaults.py ``peer_heartbeat_ms``, node/transport.py) and the virtual network's
model of them (``VirtualNet.crash(heartbeats=True)``): a neighbour that goes silent is dropped as a lost link after
0.4 of the failure detection, within a PING interval more, not after the whole staleness."""

from __future__ import annotations

from leader_elect.core import defaults
from leader_elect.core.config import MemberConfig
from leader_elect.sim.virtual import Network, VirtualNet

MS = 1_000_000


def test_the_heartbeats_are_timed_from_the_failure_detection() -> None:
    assert defaults.peer_heartbeat_ms(250.0) == (100, 100)  # the defaults: 25 ticks of 10 ms
    assert defaults.peer_heartbeat_ms(1000.0) == (400, 400)
    assert defaults.peer_heartbeat_ms(1.0) == (1, 1)  # never 0, which would turn them off


def test_a_silent_member_is_lost_by_its_neighbours_heartbeats_before_it_would_go_stale() -> None:
    ends = [f"tcp://127.0.0.1:{1001 + i}" for i in range(5)]
    net = VirtualNet(7, Network(delay_min_ms=0.2, delay_max_ms=0.4))
    for i, end in enumerate(ends):  # a ring; a staleness long enough that it cannot be what drops the member
        net.add(MemberConfig(i + 1, end, staleness_ticks=50), (ends[i - 1],))
    net.run_until(20_000 * MS)
    holders = [net.nodes[end] for end in (ends[1], ends[-1])]
    assert all(ends[0] in node.member.neighbours for node in holders)
    ivl_ms, timeout_ms = defaults.peer_heartbeat_ms(holders[0].member.config.staleness_ticks * defaults.TICK_MS)
    net.crash(ends[0], heartbeats=True)
    net.run_until(net.now_ns + (timeout_ms - 1) * MS)
    assert all(ends[0] in node.member.neighbours for node in holders)  # not before the timeout
    net.run_until(net.now_ns + (ivl_ms + 2) * MS)  # a lost link is an input: dropped as it comes
    assert not any(ends[0] in node.member.neighbours for node in holders)
    # Staleness could not have: the crashed member was heard at most a rest before it crashed.
    staleness_ms = holders[0].member.config.staleness_ticks * defaults.TICK_MS
    assert timeout_ms + ivl_ms + 2 < staleness_ms - defaults.REST_TICKS * defaults.TICK_MS
