"""How a daemon's elections share its rounds (core/elections.py): each ticks at its own member's pace, the
resting ones together, so that a failure wakes the elections it touches and leaves the others resting."""

from __future__ import annotations

from collections import Counter
from typing import Any

import pytest

from leader_elect.core.config import MemberConfig
from leader_elect.core.driver import Driver
from leader_elect.core.inputs import Input, Tick
from leader_elect.core.outputs import Step
from leader_elect.core.protocol import Estimates
from leader_elect.sim.virtual import Network, VirtualNet

ENDS = [f"tcp://127.0.0.1:{1001 + i}" for i in range(4)]
OTHERS = ("e1", "e2")
SECOND = 1_000_000_000


def _ids(index: int, election: int) -> int:
    """Election j ranks member i at 1 + (i + j) % 4: member 0 leads only the default election."""
    return 1 + (index + election) % len(ENDS)


def _rested_mesh() -> VirtualNet:
    net = VirtualNet(3, Network(delay_min_ms=0.3, delay_max_ms=0.3))
    for i, end in enumerate(ENDS):
        others = {name: MemberConfig(_ids(i, j), end) for j, name in enumerate(OTHERS, start=1)}
        net.add(MemberConfig(_ids(i, 0), end), tuple(ENDS[:i]), elections=others)
    net.run_until(30 * SECOND)
    assert all(m.readout.state == "stable" and m.pace == m.config.rest
               for node in net.live().values() for _, m in node.elections.members())
    return net


def _ticks_fed(net: VirtualNet, monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, str, int]]:
    """Every Tick fed to an election from now on, as (endpoint, election, elapsed)."""
    fed: list[tuple[str, str, int]] = []
    names = {id(driver): (end, name) for end, node in net.nodes.items()
             for name, driver in node.elections.drivers.items()}
    feed = Driver.feed

    def spied(driver: Driver, value: Input, *args: Any) -> Step:
        if type(value) is Tick:
            fed.append((*names[id(driver)], value.elapsed))
        return feed(driver, value, *args)

    monkeypatch.setattr(Driver, "feed", spied)
    return fed


def test_resting_elections_tick_together_one_frame_a_round_at_the_rest(monkeypatch: pytest.MonkeyPatch) -> None:
    net = _rested_mesh()
    fed = _ticks_fed(net, monkeypatch)
    frames: list[Estimates] = []
    carry = net._carry
    net._carry = lambda node, step: (frames.extend(m for _, m in step.sends if type(m) is Estimates),  # type: ignore[method-assign]
                                     carry(node, step))[1]
    net.run_until(net.now_ns + 2 * SECOND)
    rest = net.nodes[ENDS[0]].member.config.rest
    assert fed and {elapsed for _, _, elapsed in fed} == {rest}
    assert frames and all(len(frame.elections) == 1 + len(OTHERS) for frame in frames)  # every election's estimate


@pytest.mark.parametrize("closes_links", [False, True], ids=["silent", "links-closed"])
def test_a_failure_wakes_the_election_it_touches_and_the_others_go_back_to_rest(
        closes_links: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Member 0 leads only the default election. Killed, its neighbours lose it in every election (at once
    when its links close, else once it is stale); the others settle back to rest within a few rounds, while
    the default election elects again at every tick. Every election's ticks step by 1 or its rest, so no
    neighbour takes them for a loss."""
    net = _rested_mesh()
    fed = _ticks_fed(net, monkeypatch)
    net.crash(ENDS[0], closes_links=closes_links)
    survivors = [net.nodes[end] for end in ENDS[1:]]
    rested_while_electing = set()
    deadline = net.now_ns + 30 * SECOND
    while net.now_ns < deadline:
        net.run_until(net.now_ns + 10_000_000)
        default = [node.readout for node in survivors]
        if all(r.state == "stable" and r.leader == 2 for r in default) and \
                all(m.pace > 1 for node in survivors for _, m in node.elections.members()):
            break
        if any(r.state != "stable" or r.leader != 2 for r in default):
            rested_while_electing |= {name for node in survivors for name, m in node.elections.members()
                                      if name in OTHERS and node.elections._pace_of(m) > 1}
    else:
        raise AssertionError("the survivors did not elect member 2 again and rest")
    for node in survivors:
        for name, member in node.elections.members():
            assert member.readout.state == "stable" and member.readout.leader == (2 if name == "default" else 1)
    rest = survivors[0].member.config.rest
    assert {elapsed for _, _, elapsed in fed} <= {1, rest}
    counted = Counter(name for _, name, _ in fed)
    assert rested_while_electing == set(OTHERS), rested_while_electing  # they rested before the default settled
    assert all(counted[name] < counted["default"] for name in OTHERS), counted
    net.run_until(net.now_ns + 2 * SECOND)  # all resting: those that came to rest off the grid come onto it
    for node in survivors:
        assert len(set(node.elections._next.values())) == 1, node.elections._next  # one round for all of them
