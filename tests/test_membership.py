"""``--expect`` (docs/SAFETY.md, "Partition-safe when asked"): the membership count, the member's quorum
rules, and a partitioned run on the virtual network, recorded by the daemon's sink and replayed."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from leader_elect.core.config import MemberConfig
from leader_elect.core.driver import Driver
from leader_elect.core.elections import Elections
from leader_elect.core.inputs import Quorum, Start, Tick, read_input
from leader_elect.core.member import Member
from leader_elect.core.membership import Membership, member_key
from leader_elect.core.protocol import MAX_MEMBER_ENTRIES, Digest, Estimate, Estimates, decode, encode
from leader_elect.record.replay import replay
from leader_elect.record.sink import RecordingSink
from leader_elect.record.writer import Recorder
from leader_elect.sim.virtual import Network, VirtualNet

A, B, C = "tcp://10.0.0.1:7700", "tcp://10.0.0.2:7700", "tcp://10.0.0.3:7700"


def counting(fresh: int = 10, announce_after: int = 5, memory: int = 30, expect: int = 3) -> Membership:
    return Membership(A, expect, fresh, announce_after, memory)


def test_a_member_counts_itself_only_once_it_has_run_long_enough_to_be_forgotten_elsewhere() -> None:
    membership = counting(announce_after=5)
    assert membership.tick(1) == 0 and membership.digest().entries == ()
    for _ in range(4):
        membership.tick(1)
    assert membership.count() == 1
    assert membership.digest().entries == ((member_key(A), 5, 0),)


def test_news_of_a_member_counts_while_fresh_only_a_later_tick_advances_it_and_old_news_is_not_taken_again() -> None:
    membership = counting(fresh=10, announce_after=0, memory=30)
    key = member_key(B)
    membership.hear(Digest(3, ((key, 100, 0),)))
    assert membership.tick(1) == 2
    for _ in range(9):
        membership.tick(1)
    assert membership.count() == 2  # heard at tick 0, fresh through tick 10
    membership.hear(Digest(3, ((key, 99, 0),)))  # older: a slower path
    assert membership.tick(1) == 1  # tick 11: no longer fresh
    membership.hear(Digest(3, ((key, 100, 2),)))  # the same tick again, round a cycle: not taken
    assert membership.tick(1) == 1
    membership.hear(Digest(3, ((key, 101, 0),)))
    assert membership.tick(1) == 2
    membership.tick(31)
    assert key not in membership.entries  # past memory: forgotten


def test_only_news_that_advanced_since_the_last_round_is_relayed_nearest_first() -> None:
    membership = counting(announce_after=0)
    membership.tick(1)
    membership.hear(Digest(3, ((member_key(B), 7, 0), (member_key(C), 9, 3))))
    membership.tick(1)
    assert membership.digest().entries == ((member_key(A), 2, 0), (member_key(B), 7, 1), (member_key(C), 9, 4))
    membership.tick(1)
    assert membership.digest().entries == ((member_key(A), 3, 0),)  # nothing advanced: only ourselves
    assert membership.count() == 3


def test_a_digest_of_another_expect_is_refused_and_counted() -> None:
    membership = counting(announce_after=0, expect=3)
    membership.hear(Digest(4, ((member_key(B), 7, 0),)))
    assert membership.tick(1) == 1 and membership.refused == 1


def test_a_digest_never_holds_more_than_the_wire_takes() -> None:
    membership = Membership(A, 1024, 10, 0, 30)
    membership.tick(1)
    membership.hear(Digest(1024, tuple((key, 1, 0) for key in range(2, 2 + MAX_MEMBER_ENTRIES + 10))))
    membership.tick(1)
    digest = membership.digest()
    assert len(digest.entries) == MAX_MEMBER_ENTRIES
    assert decode(encode(Estimates(A, (), digest))).members == digest


def test_ticks_a_stalled_loop_skipped_age_what_it_heard_before() -> None:
    membership = counting(fresh=10, announce_after=0)
    membership.hear(Digest(3, ((member_key(B), 7, 0),)))
    assert membership.tick(1) == 2
    membership.lagged(20)
    assert membership.tick(1) == 1


def test_expect_is_checked_and_recorded_only_when_set() -> None:
    for bad in (0, -1, 1025, True, 2.5):
        with pytest.raises(ValueError, match="expect"):
            MemberConfig(1, A, expect=bad)
    assert "expect" not in MemberConfig(1, A).to_dict()
    config = MemberConfig(1, A, expect=5)
    assert MemberConfig.from_dict(config.to_dict()) == config
    assert read_input({"kind": "quorum", "members": 3}) == Quorum(3)
    with pytest.raises(ValueError, match="without expect"):
        Member(MemberConfig(1, A)).step(Quorum(3))


def alone_leader(expect: int = 3, **settings: object) -> Member:
    """A member that reads itself as the stable leader, alone (isolation short), under ``expect``."""
    member = Member(MemberConfig(1, A, expect=expect, listen_ticks=0, isolation_ticks=70, **settings))  # type: ignore[arg-type]
    member.step(Start())
    return member


def test_a_minority_names_no_leader_and_says_why_and_a_majority_waits_before_it_claims() -> None:
    member = alone_leader(expect=3)
    for _ in range(100):
        member.step(Tick())
    assert member.readout.leader is None and member.quorum_reason == "minority: 0 of 3"
    step = member.step(Quorum(2))
    assert [e.kind for e in step.events] == ["quorum"] and step.events[0].data["reason"] is None
    member.step(Tick())
    assert member.readout.leader == 1 and member.readout.state == "stable" and not member.readout.is_leader
    waited = 1
    while not member.step(Tick()).readout.is_leader:
        waited += 1
        assert waited < 1000
    assert waited == member.config.quorum_wait_ticks
    assert member.holding
    step = member.step(Quorum(4))  # more than expected: a second majority could form
    assert member.quorum_reason == "over: 4 of 3"
    step = member.step(Tick())
    assert not step.readout.is_leader and not member.holding  # no work outside: the claim ends with the lead
    assert member.leader_view()["quorum"] == {"members": 4, "expect": 3, "reason": "over: 4 of 3"}


def test_the_wait_is_longer_than_a_stale_count_and_the_minority_holders_lease_can_last() -> None:
    config = MemberConfig(1, A, expect=5, work_lease_ticks=10)
    hops = 5 // 2 + 1
    assert config.quorum_wait_ticks > config.staleness_ticks + hops * config.membership_hop_ticks + 10
    assert config.announce_after_ticks >= config.staleness_ticks + 5 * config.membership_hop_ticks


def test_the_elections_of_a_daemon_share_its_count_and_every_frame_carries_the_digest() -> None:
    config = MemberConfig(1, A, expect=3, listen_ticks=0)
    elections = Elections(A, Membership.of(config))
    elections.add("default", Driver(Member(config, (B,))), start=False)
    elections.add("other", Driver(Member(replace(config, member_id=5), (B,))), start=False)
    with pytest.raises(ValueError, match="expects"):
        elections.add("third", Driver(Member(replace(config, expect=4))), start=False)
    elections.each(Start())
    theirs = Estimate(2, B, 1, 2.0)
    elections.receive(Estimates(B, (("default", theirs), ("other", theirs)), Digest(3, ((member_key(B), 1, 0),))))
    step = elections.each(Tick())
    assert elections.counted == 1  # B; we are not announced yet
    assert all(member.members_counted == 1 for _, member in elections.members())
    frames = [message for _, message in step.sends if type(message) is Estimates]
    assert frames and all(message.members is not None and message.members.expect == 3 for message in frames)
    fed = [name for name, s in step.steps]
    assert fed == ["default", "other", "default", "other"]  # the count, then the tick
    assert [name for name, _ in elections.each(Tick()).steps] == ["default", "other"]  # unchanged: not given again
    elections.receive(Estimates(C, ()))  # a member without --expect: not counted
    assert elections.membership is not None and elections.membership.refused == 1


def test_a_partitioned_run_under_expect_replays_bit_for_bit(tmp_path: Path) -> None:
    """Five members, --expect 5, the leader cut off with one other and healed, each recorded by the daemon's
    own sink on the virtual clock: the quorum inputs replay exactly, and never two claim."""
    net = VirtualNet(3, Network(delay_min_ms=0.1, delay_max_ms=5.0, loss=0.05))
    endpoints = [f"tcp://sim-{i}:7000" for i in range(5)]
    for i, endpoint in enumerate(endpoints):
        def sink_for(config: MemberConfig, seeds: list[str] = endpoints[:i], e: str = endpoint) -> RecordingSink:
            header = {"config": config.to_dict(), "seeds": seeds, "tick_ms": 10.0, "bind": e, "process": e}
            return RecordingSink(lambda extra: Recorder(tmp_path, e[6:11], "run", {**header, **extra},
                                                        clock_ns=net.clock_ns), log=print)
        net.add(MemberConfig(i + 1, endpoint, expect=5), tuple(endpoints[:i]), tick_ms=9.0 + i, sink_for=sink_for)
    claims: list[int] = []

    def observe(_: int) -> None:
        claims.append(sum(1 for node in net.live().values() if node.member.readout.is_leader))

    net.run_until(3_000_000_000, observe)
    net.partition(set(endpoints[:2]), set(endpoints[2:]))
    net.run_until(6_000_000_000, observe)
    minority = [net.nodes[e].member for e in endpoints[:2]]
    majority = [net.nodes[e].member for e in endpoints[2:]]
    assert all(m.readout.leader is None and m.quorum_reason == "minority: 2 of 5" for m in minority)
    assert all(m.readout.leader == 3 for m in majority) and majority[0].readout.is_leader
    net.heal()
    net.run_until(9_000_000_000, observe)
    assert all(node.member.readout.leader == 1 for node in net.live().values())
    assert max(claims) == 1
    for node in net.live().values():
        node.sink.close()
    result = replay(tmp_path)
    assert result["match"], result


#: The virtual network's seed of the far-minority schedule: the holder's release after the cut takes 277 to
#: 442 ms over seeds 1-8 (rules 9), and without the quorum wait the next leader's work starts before it in
#: seeds 2, 4, 6 and 7; in seed 4 the two overlap longest (118 ms).
FAR_MINORITY_SEED = 4


def _far_minority_holder(monkeypatch: pytest.MonkeyPatch, wait_ticks: int | None) -> tuple[int, int, int]:
    """A line of eleven `run` members under --expect 11, the leader (1) at one end, cut five hops from it
    next to 2: (ms of two works alive at once, ms to the leader's release, ms to 2's work)."""
    if wait_ticks is not None:
        monkeypatch.setattr(MemberConfig, "quorum_wait_ticks", property(lambda self: wait_ticks))
    ids = [1, 6, 7, 8, 9, 2, 10, 11, 3, 4, 5]
    net = VirtualNet(FAR_MINORITY_SEED, Network(0.1, 1.0))
    endpoints = [f"tcp://10.0.0.{i + 1}:7700" for i in range(len(ids))]
    for i, endpoint in enumerate(endpoints):
        net.add(MemberConfig(ids[i], endpoint, expect=len(ids), work_lease_ticks=10), tuple(endpoints[i - 1:i]))
    net.run_until(5_000_000_000)
    assert [w.endpoint for w in net.works if w.alive(net.now_ns)] == [endpoints[0]]
    net.partition(set(endpoints[:5]), set(endpoints[5:]))
    cut_ms = net.now_ns // 1_000_000
    two_ms, released_ms, started_ms = 0, None, None
    for t_ms in range(cut_ms + 1, cut_ms + 3000):
        net.run_until(t_ms * 1_000_000)
        alive = [w.endpoint for w in net.works if w.alive(net.now_ns)]
        two_ms += len(alive) > 1
        if released_ms is None and not net.nodes[endpoints[0]].member.holding:
            released_ms = t_ms - cut_ms
        if started_ms is None and endpoints[5] in alive:
            started_ms = t_ms - cut_ms
    assert released_ms is not None and started_ms is not None
    return two_ms, released_ms, started_ms


def test_the_quorum_wait_is_what_keeps_a_far_minority_holder_and_the_next_leader_apart(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Five hops from the cut, the minority's holder counts the majority from stale news for longer than
    the majority's next leader needs to be elected: without the wait, both works run (the check can fail)."""
    two_ms, released_ms, started_ms = _far_minority_holder(monkeypatch, None)
    assert two_ms == 0 and released_ms < started_ms
    two_ms, released_ms, started_ms = _far_minority_holder(monkeypatch, 0)
    assert two_ms > 0 and started_ms < released_ms
