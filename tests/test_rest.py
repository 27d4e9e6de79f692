"""Rest: a settled member runs a round only every few ticks (member.py ``pace``), every timer still
counts ticks, anything that moves wakes it, and a lossy link never rests."""

from __future__ import annotations

import pytest

from leader_elect.core import defaults
from leader_elect.core.config import MemberConfig
from leader_elect.core.inputs import SetId, Tick
from leader_elect.core.member import Member, woken_elapsed
from leader_elect.core.outputs import STABLE
from leader_elect.core.protocol import DEFAULT_ELECTION, Estimate, Hello
from leader_elect.node.settings import SettingsError, build_settings
from leader_elect.sim.virtual import Network, VirtualNet

A, B, C, D = "tcp://127.0.0.1:1001", "tcp://127.0.0.1:1002", "tcp://127.0.0.1:1003", "tcp://127.0.0.1:1004"
REST = defaults.REST_TICKS


def settled_pair() -> tuple[Member, Member]:
    """Two members with the defaults, on clean links, run until both rest."""
    net = VirtualNet(3, Network(delay_min_ms=0.1, delay_max_ms=0.5))
    net.add(MemberConfig(4, A))
    net.add(MemberConfig(9, B), (A,))
    net.run_until(30_000_000_000)
    a, b = net.nodes[A].member, net.nodes[B].member
    assert a.pace == b.pace == REST, (a.pace, b.pace)
    assert a.readout.state == b.readout.state == STABLE and b.readout.leader == 4
    return a, b


def echo(member: Member, x: float, tick: int) -> Estimate:
    """The ESTIMATE ``member`` would send at ``tick`` with estimate ``x`` (its news as it is)."""
    return Estimate(member.member_id, member.config.endpoint, tick, x, *member._news())


def test_a_settled_member_rests_and_whatever_moves_wakes_it() -> None:
    a, b = settled_pair()
    last = b.neighbours[A]
    b.receive(echo(a, last.x, last.tick + REST))  # the same estimate, one rest later: still at rest
    assert b.pace == REST and b.awake_for is None
    b.receive(echo(a, last.x + 2 * defaults.REST_WAKE_MOVE, last.tick + REST))  # the estimate moved
    assert b.pace == 1 and b.awake_for == "settling"
    a2, b2 = settled_pair()
    b2.receive(Hello(2, C, True))  # a new neighbour
    assert b2.pace == 1
    _, b3 = settled_pair()
    b3.set_id(12)
    assert b3.pace == 1


def test_a_gap_in_a_neighbours_ticks_keeps_a_member_awake_for_long() -> None:
    a, b = settled_pair()
    last = b.neighbours[A]
    b.receive(echo(a, last.x, last.tick + 2 * REST))  # one message of a resting neighbour lost
    for _ in range(defaults.REST_CALM_ROUNDS * 3):
        b.receive(echo(a, last.x, b.neighbours[A].tick + 1))
        b.tick()
    assert b.pace == 1 and b.awake_for == "lost-messages"  # what status shows, with the ticks left
    left = b.status_view()["lost_messages_ticks_left"]
    assert defaults.REST_AFTER_LOSS_TICKS - defaults.REST_CALM_ROUNDS * 3 - 1 <= left < defaults.REST_AFTER_LOSS_TICKS
    b.ticks += defaults.REST_AFTER_LOSS_TICKS  # long after: it may rest again
    assert b.pace == REST and b.awake_for is None and b.status_view()["lost_messages_ticks_left"] == 0


def test_a_neighbour_that_greets_us_anew_may_skip_ticks_without_keeping_us_awake() -> None:
    """A neighbour that dropped us (we were silent: stalled, or too slow under load) sends us nothing until it
    hears from us again; it greets us then, and the ticks it sent us none of are not lost messages."""
    a, b = settled_pair()
    last = b.neighbours[A]
    b.receive(Hello(a.member_id, A, False))  # what a sends once it hears from b again
    b.receive(echo(a, last.x, last.tick + 17))
    assert b.awake_for is None and b.status_view()["lost_messages_ticks_left"] == 0
    _, b2 = settled_pair()
    last = b2.neighbours[A]
    b2.receive(echo(a, last.x, last.tick + 17))  # no greeting: messages were lost
    assert b2.awake_for == "lost-messages"


def test_a_member_that_hears_an_estimate_from_a_stranger_greets_it() -> None:
    """How the greeting above comes about: a neighbour added on its ESTIMATE (not on its HELLO) is sent a HELLO."""
    a, _ = settled_pair()
    stranger = Member(MemberConfig(7, C))
    step = a.receive(Estimate(7, C, 40, 7.0, *stranger._news()))
    assert [(to, type(message), message.reply) for to, message in step.sends] == [(C, Hello, False)]
    assert a.receive(Estimate(7, C, 41, 7.0, *stranger._news())).sends == []  # once


def test_timers_count_ticks_not_rounds() -> None:
    """Expiry after staleness ticks and HELLOs every hello_every ticks, whatever the steps."""
    member = Member(MemberConfig(5, A, hello_every=20, listen_ticks=0), (B,))
    member.start()
    member.receive(Hello(7, C, False))
    expired_at, hellos = None, 0
    for _ in range(20):  # 100 ticks in steps of 5
        step = member.tick(REST)
        hellos += sum(1 for endpoint, message in step.sends if endpoint == B and isinstance(message, Hello))
        if any(e.kind == "neighbour-expired" for e in step.events):
            expired_at = member.ticks
    assert hellos == 100 // 20
    staleness = member.config.staleness_ticks
    assert staleness < expired_at - 1 <= staleness + REST  # dropped at the first round past staleness


def test_elapsed_and_rest_are_checked() -> None:
    member = Member(MemberConfig(5, A))
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="elapsed"):
            member.tick(bad)  # type: ignore[arg-type]
    assert MemberConfig(5, A).rest == REST
    assert MemberConfig(5, A, staleness_ticks=10).rest == 2  # heard often enough before expiry
    assert MemberConfig(5, A, staleness_ticks=4).rest == 1
    with pytest.raises(ValueError, match="too long for staleness"):
        MemberConfig(5, A, rest_ticks=6)
    with pytest.raises(ValueError, match="rest_ticks must be"):
        MemberConfig(5, A, rest_ticks=0)


def test_rest_is_given_in_milliseconds() -> None:
    base = {"id": 3, "bind": "tcp://127.0.0.1:7703", "tick_ms": 10}
    assert build_settings(base).config.rest == REST
    assert build_settings({**base, "rest_ms": 30}).config.rest == 3
    assert build_settings({**base, "rest_ms": 0}).config.rest == 1  # never rest
    for bad, message in (({"rest_ms": -5}, ">= 0"), ({"rest_ms": "50ms"}, ">= 0"),
                         ({"rest_ms": 100}, "too long for staleness")):
        with pytest.raises(SettingsError, match=message):
            build_settings({**base, **bad})


def test_what_a_new_neighbour_had_queued_is_not_taken_for_loss() -> None:
    """A restarted member first receives what its neighbours queued for its old process (older ticks,
    then a jump): no sign of a lossy link while the neighbour is new."""
    a, b = settled_pair()
    b.receive(Hello(2, C, False))
    for tick in (900, 880, 1500):  # old queued estimates, then the live ones
        b.receive(Estimate(2, C, tick, b.x, *b._news()))
    for round_ in range(defaults.REST_CALM_ROUNDS + 15):
        b.receive(echo(a, b.neighbours[A].x, b.neighbours[A].tick + 1))
        b.receive(Estimate(2, C, 1501 + round_, b.x, *b._news()))
        b.tick()
    assert b.pace == REST


def test_an_input_that_ends_a_rest_brings_the_next_round_one_tick_after_the_last() -> None:
    assert woken_elapsed(pace=1, scheduled=REST) == 1  # the rest ended: the ticks due run at once
    assert woken_elapsed(pace=REST, scheduled=REST) == REST  # still resting
    assert woken_elapsed(pace=1, scheduled=1) == 1


def test_a_lost_link_ends_a_rest_at_once_and_the_ticks_still_step_by_one() -> None:
    """A resting member whose neighbour's process dies runs its next round within a tick of hearing
    of the lost link, not up to a rest later; the ticks it skipped run at once, so what its
    neighbours hear steps by 1 (a step of 2 to 4 would read as lost messages and keep them awake).
    The links keep order, as a member's TCP connection does: the ticks due leave at one instant, and
    links with random delays reorder them (which the schedules' explorer wants, and TCP never does),
    so a neighbour would read ..., 3000, 2999, ... as lost messages."""
    net = VirtualNet(5, Network(delay_min_ms=0.3, delay_max_ms=0.3))
    ends = [f"tcp://127.0.0.1:{1001 + i}" for i in range(6)]
    for i, end in enumerate(ends):  # a ring
        net.add(MemberConfig(i + 1, end), (ends[i - 1],))
    net.run_until(30_000_000_000)
    survivors = [net.nodes[end] for end in ends[1:]]
    holders = [node for node in survivors if ends[0] in node.member.neighbours]
    assert len(holders) == 2 and all(node.member.pace == REST for node in survivors)
    before = {node.member.member_id: node.member.ticks for node in holders}
    net.crash(ends[0], closes_links=True)
    tick_ns = holders[0].tick_ns
    net.run_until(net.now_ns + int(net.network.delay_max_ms * 1e6) + tick_ns)
    assert all(node.member.ticks > before[node.member.member_id] for node in holders), \
        {node.member.member_id: (before[node.member.member_id], node.member.ticks) for node in holders}
    assert all(node.member.pace == 1 and node.last_tick_ns <= net.now_ns < node.last_tick_ns + tick_ns
               for node in holders)
    net.run_until(net.now_ns + 100 * tick_ns)
    assert all(node.member._awake_until == 0 for node in survivors)  # nobody read a step as lost messages


def test_a_copy_of_a_rested_network_runs_on_as_the_original_does_and_apart_from_it() -> None:
    """``VirtualNet.copy`` (a benchmark crashes the leader of one rested network twice, once per kind of
    crash): the copy and the original, crashed alike, go through the same readouts at the same instants,
    and what happens to the copy does not reach the original."""
    net = VirtualNet(7, Network(delay_min_ms=0.1, delay_max_ms=0.5), count_bytes=True)
    for member_id, endpoint, seeds in ((4, A, ()), (9, B, (A,)), (6, C, (B,))):
        net.add(MemberConfig(member_id, endpoint), seeds)
    net.run_until(20_000_000_000)
    assert all(node.member.pace == REST for node in net.nodes.values())
    twin = net.copy()
    twin.crash(A, closes_links=True)
    assert A in net.live() and A not in twin.live()
    net.crash(A, closes_links=True)
    for step in range(1, 200):
        at = net.now_ns + 5_000_000
        net.run_until(at)
        twin.run_until(at)
        views = [{e: (n.readout.leader, n.readout.state) for e, n in each.live().items()} for each in (net, twin)]
        assert views[0] == views[1], step
    assert views[0] == {B: (6, STABLE), C: (6, STABLE)}
    assert (net.sent, net.bytes_sent, net.rounds) == (twin.sent, twin.bytes_sent, twin.rounds)


def settled_line() -> VirtualNet:
    """A (4) - B (9) - C (6) on clean links, run until every member rests: C hears its leader A through B."""
    net = VirtualNet(11, Network(delay_min_ms=0.1, delay_max_ms=0.5))
    for member_id, endpoint, seeds in ((4, A, ()), (9, B, (A,)), (6, C, (B,))):
        net.add(MemberConfig(member_id, endpoint), seeds)
    net.run_until(30_000_000_000)
    assert all(node.member.pace == REST and node.member.readout.leader == 4 for node in net.nodes.values())
    return net


def moved(relay: Member, member: Member, dx: float) -> Estimate:
    """What ``relay`` sends ``member`` one rest after its last message, its estimate moved by ``dx``, with the
    leader's news advanced a rest (as every round of a live leader advances it)."""
    last, leader = member.neighbours[relay.config.endpoint], member._ceilings[4]
    return Estimate(relay.member_id, relay.config.endpoint, last.tick + REST, last.x + dx, None, 0, 0, 0,
                    4, leader.tick + REST, leader.hops - 1)


def test_a_member_awake_only_for_moving_estimates_is_following_while_its_leaders_news_advances() -> None:
    """``following``: what an overloaded daemon lets rest (the elections a member's loss only moves)."""
    net = settled_line()
    b, c = net.nodes[B].member, net.nodes[C].member
    assert not c.following  # at rest: nothing to follow
    c.receive(moved(b, c, 2 * defaults.REST_WAKE_MOVE))
    assert c.awake_for == "settling" and c.following
    c.tick()
    assert c.pace == 1 and c.following  # still settling, the leader's news a tick old
    c.ticks += REST  # and then no news of the leader for more than a rest: it may have to elect again
    assert c.awake_for == "settling" and not c.following
    c2 = settled_line().nodes[C].member
    c2.receive(Hello(2, "tcp://127.0.0.1:1004", True))  # something happened, not just a move
    assert c2.awake_for == "settling" and not c2.following
    for _ in range(defaults.REST_CALM_ROUNDS - 1):
        c2.tick()
    assert not c2.following  # for REST_CALM_ROUNDS ticks after it


def test_an_overloaded_daemon_runs_the_elections_that_only_follow_at_their_rest() -> None:
    net = settled_line()
    node = net.nodes[C]
    b, c = net.nodes[B].member, node.member
    c.receive(moved(b, c, 2 * defaults.REST_WAKE_MOVE))
    elections = node.elections
    elections.overloaded = True
    elections.each(Tick(elections.pace))
    assert c.following and elections.pace == REST
    c.receive(moved(b, c, 2 * defaults.REST_WAKE_MOVE))
    elections.overloaded = False
    elections.each(Tick(elections.pace))
    assert c.following and elections.pace == 1  # not overloaded: it follows at once
    c.receive(Hello(2, "tcp://127.0.0.1:1004", True))
    elections.overloaded = True
    elections.each(Tick(elections.pace))
    assert not c.following and elections.pace == 1  # a neighbour joined: never put off


def test_of_several_elections_those_that_only_follow_run_at_their_rest() -> None:
    """A member's loss moves the estimates of every election it was in, and the rounds of those that only
    re-settle took the CPU from the one that elects, before any tick ran late: their members' jittery rounds
    slowed its climb (benchmarks/failover.py, 10 elections). So in a daemon of several elections one that is
    ``following`` ticks at its rest, whether another elects or not (on 16 members of 10 elections, also
    where none elected yet, their re-settling kept the cores busy); once it is not following (its leader's
    news stopped), it is at full pace again."""
    net = VirtualNet(11, Network(delay_min_ms=0.1, delay_max_ms=0.5))
    for member_id, other_id, endpoint, seeds in ((4, 7, A, ()), (9, 5, B, (A,)), (6, 8, C, (B,)), (12, 11, D, (C,))):
        net.add(MemberConfig(member_id, endpoint), seeds, elections={"other": MemberConfig(other_id, endpoint)})
    net.run_until(30_000_000_000)
    elections = net.nodes[D].elections
    default, other = elections.member("default"), elections.member("other")
    relay = net.nodes[C].elections.member("other")
    assert default.readout.leader == 4 and other.readout.leader == 5 and other.pace == REST

    def follow() -> None:
        """What the relay sends one rest after its last message: its estimate moved, the leader's news advanced."""
        last, leader = other.neighbours[C], other._ceilings[5]
        other.receive(Estimate(relay.member_id, C, last.tick + REST, last.x + 2 * defaults.REST_WAKE_MOVE, None, 0,
                               0, 0, 5, leader.tick + REST, leader.hops - 1))
        assert other.following and other.pace == 1

    def rounds(count: int) -> list[int]:
        """The ticks each of ``count`` rounds gave the other election (0: it did not run)."""
        steps = []
        for _ in range(count):
            before = other.ticks
            elections.each(Tick(elections.pace))
            steps.append(other.ticks - before)
        return steps

    follow()
    rounds(1)  # the round its rest had planned
    for _ in range(2):  # every election stable: it follows at its rest all the same
        follow()
        assert rounds(1) == [REST]
    elections.one(DEFAULT_ELECTION, SetId(2))  # the default election elects (our ID is now the lowest)
    assert default.readout.state != STABLE
    follow()
    elections.woken()  # claim news in the election that elects, as a handover brings every round
    start, steps = elections.clock, []
    while elections.clock < start + REST:  # the rounds of its rest (the default election's next is on its grid)
        steps += rounds(1)
    assert [step for step in steps if step] == [REST]  # once, at its rest: that news does not wake it
    assert [step for step in rounds(REST) if step] == [REST]  # the rest it had planned then
    assert default.readout.state != STABLE and not other.following  # no news of its leader for over a rest
    assert rounds(2) == [1, 1]
