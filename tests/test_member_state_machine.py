"""Unit tests of the pure member state machine and of the wire codec."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from leader_elect.core.config import MemberConfig
from leader_elect.core.excitation import Constant
from leader_elect.core.member import Member
from leader_elect.core.outputs import ELECTING, STABLE
from leader_elect.core.protocol import (
    TAG,
    TAG_V2,
    Advert,
    Bye,
    Estimate,
    EstimateV1,
    Hello,
    LeaderRequest,
    ProtocolError,
    Reply,
    SetIdRequest,
    body_json,
    decode,
    encode,
    member_messages,
)
from leader_elect.sim.members import MemoryNet as Net

A, B, C = "tcp://127.0.0.1:1001", "tcp://127.0.0.1:1002", "tcp://127.0.0.1:1003"


def config(member_id: int, endpoint: str, **overrides) -> MemberConfig:  # noqa: ANN003
    values = {"excitation": Constant(5e-3), "staleness_ticks": 5, "window": 10, "hello_every": 4}
    values.update(overrides)
    return MemberConfig(member_id, endpoint, **values)


def run_pair(ticks: int) -> tuple[list, Member, Member]:
    """Two members wired back to back: every send is delivered before the next tick."""
    a, b = Member(config(4, A), (B,)), Member(config(9, B))
    by_endpoint = {A: a, B: b}
    trace = []
    pending = a.start().sends + b.start().sends
    for _ in range(ticks):
        while pending:
            endpoint, message = pending.pop(0)
            step = by_endpoint[endpoint].receive(message)
            trace.append(("recv", endpoint, message, [e.kind for e in step.events]))
            pending.extend(step.sends)
        for member in (a, b):
            step = member.tick()
            trace.append(("tick", member.config.endpoint, member.x, [e.kind for e in step.events]))
            pending.extend(step.sends)
    return trace, a, b


def test_two_members_elect_the_lower_and_the_run_is_deterministic() -> None:
    first, a, b = run_pair(400)
    second, _, _ = run_pair(400)
    assert first == second  # bit for bit, event for event
    assert a.readout.state == STABLE and a.readout.leader == 4 and a.readout.is_leader
    assert b.readout.state == STABLE and b.readout.leader == 4 and not b.readout.is_leader
    assert 4 <= b.x < 5 and a.x == 4.0


def test_neighbours_join_leave_and_expire() -> None:
    member = Member(config(7, A))
    step = member.receive(Hello(3, B, reply=True))
    assert [e.kind for e in step.events] == ["neighbour-joined"]
    assert step.sends == [(B, Hello(7, A, reply=False))]
    assert member.receive(Estimate(5, C, 1, 6.5)).events[0].kind == "neighbour-joined"
    assert [e.kind for e in member.receive(Bye(3, B)).events] == ["neighbour-left"]
    kinds = []
    for _ in range(7):
        kinds += [e.kind for e in member.tick().events]
    assert "neighbour-expired" in kinds and member.neighbours == {}
    assert member.receive(Estimate(7, A, 1, 1.0)).events == []  # our own echo is ignored


def test_set_id_clips_the_estimate_and_reports() -> None:
    member = Member(config(9, A), ())
    for _ in range(20):
        member.tick()
    step = member.set_id(3)
    assert member.x == 3.0 and member.member_id == 3
    assert step.events[0].kind == "id-changed" and step.events[0].data == {"old": 9, "new": 3}
    with pytest.raises(ValueError, match="integer >= 1"):
        member.set_id(0)


def _ticks_until_stable(member: Member, limit: int = 500) -> int:
    for _ in range(limit):
        member.tick()
        if member.readout.state == STABLE:
            return member.ticks
    raise AssertionError(f"not stable after {limit} ticks")


@pytest.mark.parametrize("initial", [None, 2.0], ids=["quiet-join", "initial-estimate"])
def test_a_member_that_hears_nobody_leads_itself_by_one_rule_seeded_or_not(initial: float | None) -> None:
    seeded = Member(config(2, A, initial_estimate=initial, listen_ticks=8), (B,))
    unseeded = Member(config(2, A, initial_estimate=initial, listen_ticks=8), ())
    waited = _ticks_until_stable(seeded)
    assert waited == _ticks_until_stable(unseeded)
    assert waited >= seeded.config.isolation_ticks >= seeded.config.staleness_ticks + seeded.config.window
    assert seeded.readout == unseeded.readout and seeded.readout.is_leader and seeded.readout.leader == 2


def test_a_leader_whose_neighbours_all_go_stays_the_leader_without_a_gap() -> None:
    leader = Member(config(2, A), (B,))
    for tick in range(1, 400):
        if tick < 100:
            leader.receive(Estimate(9, B, tick, 2.5))
        assert tick < 80 or (leader.tick().readout.is_leader and leader.readout.leader == 2), tick
        if tick < 80:
            leader.tick()
    assert leader.neighbours == {}


def test_isolation_ticks_is_checked() -> None:
    with pytest.raises(ValueError, match="isolation_ticks"):
        config(2, A, isolation_ticks=14)  # below staleness 5 + window 10


def test_a_member_whose_neighbours_fall_silent_leads_itself_after_they_expire() -> None:
    cfg = config(9, A)
    member = Member(cfg, (B,))
    for tick in range(1, 60):
        member.receive(Estimate(4, B, tick, 4.0))
        member.tick()
    assert member.readout.leader == 4 and member.readout.state == STABLE
    silent_from = member.neighbours[B].last_heard  # the tick of the last message heard
    events = []
    while member.readout.leader != 9:
        events += [e.kind for e in member.tick().events]
        assert member.ticks < 5000, "never led itself"
    assert "neighbour-expired" in events and member.readout.is_leader
    assert member.ticks - silent_from >= cfg.isolation_ticks


def test_rules_1_recordings_keep_the_old_isolation_readout() -> None:
    old = MemberConfig.from_dict({**config(2, A).to_dict(), "rules": 1})
    lonely = Member(old, (B,))
    for _ in range(80):
        lonely.tick()
    assert lonely.readout.state == ELECTING and lonely.readout.leader is None
    legacy = {k: v for k, v in config(2, A).to_dict().items() if k != "rules"}
    assert MemberConfig.from_dict(legacy).rules == 1


def test_the_last_estimate_to_arrive_counts_whatever_its_tick() -> None:
    """A late or forged tick (here one from the far future) is replaced by the next estimate."""
    member = Member(config(9, A))
    member.receive(Estimate(4, B, 10, 4.5))
    member.receive(Estimate(4, B, 2**53, 1.0))
    assert member.neighbours[B].x == 1.0
    member.receive(Estimate(4, B, 11, 4.4))
    assert member.neighbours[B].x == 4.4 and member.neighbours[B].last_heard == 0


def test_a_listening_member_keeps_its_neighbours_from_expiring_it() -> None:
    quiet = Member(config(9, A, listen_ticks=30), (B,))
    other = Member(config(4, B, listen_ticks=30), (A,))
    joined = {A: 0, B: 0}
    pending = quiet.start().sends + other.start().sends
    by_endpoint = {A: quiet, B: other}
    for _ in range(60):
        while pending:
            endpoint, message = pending.pop(0)
            step = by_endpoint[endpoint].receive(message)
            joined[endpoint] += sum(e.kind == "neighbour-joined" for e in step.events)
            pending.extend(step.sends)
        for member in (quiet, other):
            step = member.tick()
            assert not [e for e in step.events if e.kind == "neighbour-expired"]
            pending.extend(step.sends)
    assert joined == {A: 1, B: 1}


def test_estimates_are_always_floats() -> None:
    member = Member(config(3, A, initial_estimate=3.0))
    member.receive(Estimate(8, B, 1, 8.0))
    member.tick()
    assert type(member.x) is float and json.dumps(member.leader_view()["estimate"]) == "3.0"


def test_readout_stays_electing_while_the_estimate_climbs() -> None:
    """After the leader is gone the estimate climbs through values that are nobody's ID."""
    member = Member(config(50, A, excitation=Constant(1e-3), window=40, initial_estimate=2.0), ())
    states = []
    for _ in range(5000):
        member.receive(Estimate(60, B, 1, member.x))  # a neighbour that just follows us up
        member.tick()
        states.append((member.readout.state, member.readout.leader, member.x))
    climbing = [s for s in states if s[2] < 49]
    assert len(climbing) > 3000 and all(state == ELECTING for state, _, _ in climbing)
    assert states[-1][:2] == (STABLE, 50)


def test_config_refuses_bad_values() -> None:
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError):
            MemberConfig(bad, A)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="kappa"):
        MemberConfig(3, A, kappa=1.5)
    with pytest.raises(ValueError, match="mu"):
        MemberConfig(3, A, mu=0)


def test_codec_round_trip() -> None:
    for message in (LeaderRequest(), LeaderRequest("backups"), SetIdRequest(8), SetIdRequest(8, "db.shard-2"),
                    Reply("leader", {"leader": 3, "nested": {"a": [1, 2]}})):
        frames = encode(message)
        assert frames[0].startswith(TAG) and decode(frames) == message
    # a member's own peer messages go on the wire in the default election, and come back as they were
    for message in (Hello(3, A, True), Estimate(3, A, 17, 3.25), Bye(3, A), Advert(3, A, 3, "http://a")):
        frames = encode(message)
        assert frames[0].startswith(TAG) and member_messages(decode(frames)) == [("default", message)]


NEWS = b'"low": null, "low_from": 0, "low_tick": 0, "low_hops": 0, "ceiling": 0, "ceiling_tick": 0, "ceiling_hops": 0'


def estimate_body(head: bytes, news: bytes = NEWS) -> bytes:
    return b"{" + head + b", " + news + b"}"


@pytest.mark.parametrize(("frames", "reason"), [
    ([TAG, b"ESTIMATE"], "frame-count"),
    ([b"LE/1", b"ESTIMATE", b'{"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": 1.0}'], "version"),
    ([b"LE/6", b"HELLO", b"{}"], "version"),
    ([b"LE/4", b"HELLO", b'{"id": 1, "endpoint": "tcp://a:1", "reply": false}'], "version"),  # one election each
    ([b"LE/3", b"HELLO", b"{}"], "version"),  # protocol v3: before claims were fenced
    ([TAG_V2, b"HELLO", b'{"id": 1, "endpoint": "tcp://a:1", "reply": false}'], "version"),
    ([TAG, b"ESTIMATE", b"{}"], "frame-count"),
    ([TAG, b"WHAT", b"{}"], "type"),
    ([TAG_V2, b"ESTIMATE", b"x" * 20000], "size"),
    ([TAG_V2, b"ESTIMATE", estimate_body(b'"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": Infinity')], "non-finite"),
    ([TAG_V2, b"ESTIMATE", estimate_body(b'"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": 1e999')], "x"),
    ([TAG_V2, b"ESTIMATE", estimate_body(b'"id": true, "endpoint": "tcp://a:1", "tick": 1, "x": 1')], "id"),
    # an integer too large for a float: once an OverflowError that took the member down
    ([TAG_V2, b"ESTIMATE", estimate_body(b'"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": 1' + b"0" * 400)], "x"),
    ([TAG_V2, b"ESTIMATE", estimate_body(b'"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": 1',
                                      NEWS.replace(b'"low": null', b'"low": 1' + b"0" * 400))], "low"),
    ([TAG_V2, b"ESTIMATE", b'{"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": 1.0}'], "fields"),  # a v1 body
    ([TAG_V2, b"ESTIMATE", estimate_body(b'"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": 1',
                                      NEWS.replace(b'"low_hops": 0', b'"low_hops": -1'))], "low_hops"),
    ([TAG_V2, b"ESTIMATE", estimate_body(b'"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": 1',
                                      NEWS.replace(b'"ceiling": 0', b'"ceiling": 2.5'))], "ceiling"),
    ([TAG_V2, b"ESTIMATE", estimate_body(b'"id": 1, "endpoint": "tcp://a:1", "tick": 1, "x": 1',
                                      NEWS.replace(b'"low": null', b'"low": "1"'))], "low"),
    ([TAG, b"HELLO", b'{"endpoint": "udp://a:1", "reply": false, "elections": {"default": 1}}'], "endpoint"),
    ([TAG, b"HELLO", b'{"id": 1, "endpoint": "tcp://a:1", "reply": false}'], "fields"),  # a v4 body
    ([TAG, b"HELLO", b'{"endpoint": "tcp://a:1", "reply": false, "elections": {}}'], "elections"),
    ([TAG, b"HELLO", b'{"endpoint": "tcp://a:1", "reply": false, "elections": {"-x": 1}}'], "election"),
    ([TAG, b"HELLO", b'{"endpoint": "tcp://a:1", "reply": false, "elections": {"a": 0}}'], "id"),
    ([TAG, b"LEADER?", b'{"election": ""}'], "election"),
    ([TAG, b"LEADER?", b'{"election": "a", "id": 1}'], "fields"),
    ([TAG, b"BYE", b'{"id": 1}'], "fields"),
    ([TAG, b"BYE", b"[]"], "json"),
    ([TAG, b"BYE", b"\xff"], "json"),
])
def test_strict_decoding(frames: list[bytes], reason: str) -> None:
    """Protocol v2's JSON ESTIMATE (TAG_V2) is decoded only from recordings of raw frames, as strictly."""
    with pytest.raises(ProtocolError) as error:
        decode(frames, legacy=frames[0] == TAG_V2 and frames[1:2] == [b"ESTIMATE"])
    assert error.value.reason == reason


def test_replay_of_old_recordings_still_decodes_protocol_v1() -> None:
    v1 = [b"LE/1", b"ESTIMATE", b'{"id": 4, "endpoint": "tcp://a:1", "tick": 9, "x": 4.5}']
    assert decode(v1, legacy=True) == EstimateV1(4, "tcp://a:1", 9, 4.5)
    assert decode([b"LE/1", b"HELLO", b'{"id": 4, "endpoint": "tcp://a:1", "reply": true}'], legacy=True) == \
        Hello(4, "tcp://a:1", True)


def test_replay_of_old_recordings_still_decodes_protocol_v2_and_members_refuse_it() -> None:
    estimate = Estimate(4, A, 9, 4.5, 4.25, 2, 8, 1, 3, 7, 2)
    v2 = [TAG_V2, b"ESTIMATE", body_json(estimate)]
    assert decode(v2, legacy=True) == estimate
    with pytest.raises(ProtocolError) as error:
        decode(v2)
    assert error.value.reason == "version"


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=64), min_size=0, max_size=5))
def test_decoder_never_raises_anything_but_protocol_error(frames: list[bytes]) -> None:
    try:
        message = decode(frames)
    except ProtocolError:
        return
    body = json.loads(body_json(message))
    assert all(not isinstance(v, float) or math.isfinite(v) for v in body.values())


@pytest.mark.parametrize("listen_ticks", [40, 0])
def test_a_joiner_starts_from_what_it_hears_and_does_not_lift_a_converged_cluster(listen_ticks: int) -> None:
    net = Net()
    net.add(Member(config(2, A, excitation=Constant(1e-3)), ()))
    b = net.add(Member(config(5, B, excitation=Constant(1e-3)), (A,)))
    for _ in range(300):
        net.round()
    assert b.readout.state == STABLE and b.readout.leader == 2
    settled = b.x
    joiner = net.add(Member(config(90, C, excitation=Constant(1e-3), listen_ticks=listen_ticks), (B,)))
    highest = settled
    for _ in range(300):
        net.round()
        highest = max(highest, b.x)
    estimates = [m.x for m in net.sent_by[C] if isinstance(m, Estimate)]
    if listen_ticks:
        # Its first estimate is already near the cluster's (no 90 on the wire); the cluster barely moves.
        assert estimates[0] <= settled * math.exp(1e-3) + 1e-9
        assert highest - settled < 0.05
    else:
        assert estimates[0] == 90.0 and highest - settled > 1  # the jolt that listening avoids
    assert joiner.readout.leader == b.readout.leader == 2 and not joiner.listening


def test_a_joiner_that_hears_nobody_starts_at_its_own_id_and_explicit_estimates_are_honoured() -> None:
    alone = Member(config(7, A, listen_ticks=30), (B,))
    sends = []
    for _ in range(30):
        step = alone.tick()
        sends += step.sends
        assert alone.listening and alone.x == 7.0 and step.tick is None
    assert all(isinstance(m, Hello) for _, m in sends) and len(sends) == 30 // 4
    step = alone.tick()
    assert not alone.listening and step.tick is not None and step.tick.x_before == 7.0
    given_state = Member(config(7, A, initial_estimate=3.5), (B,))
    assert not given_state.listening
    step = given_state.tick()
    assert step.tick is not None and step.tick.x_before == 3.5
    # Recordings from before listening existed replay without it.
    legacy = {k: v for k, v in config(7, A).to_dict().items() if k != "listen_ticks"}
    assert MemberConfig.from_dict(legacy).listen_ticks == 0
    with pytest.raises(ValueError, match="listen_ticks"):
        config(7, A, listen_ticks=-1)


def test_every_step_is_the_whole_output_of_its_input() -> None:
    """The readout after the input and, for a tick that ran the law, its record: nothing else to read."""
    a, b = Member(config(4, A, listen_ticks=3), (B,)), Member(config(9, B, listen_ticks=3))
    by_endpoint = {A: a, B: b}
    pending = a.start().sends + b.start().sends
    for _ in range(120):
        while pending:
            endpoint, message = pending.pop(0)
            step = by_endpoint[endpoint].receive(message)
            assert step.readout == by_endpoint[endpoint].readout and step.tick is None
            pending.extend(step.sends)
        for member in (a, b):
            before = member.x
            step = member.tick()
            assert step.readout == member.readout
            assert (step.tick is None) == member.listening or step.tick.x_before == before
            pending.extend(step.sends)
    assert a.set_id(2).readout == a.readout and a.leave().readout == a.readout


def test_a_neighbour_that_expires_while_we_listen_is_reported() -> None:
    """The daemon forgets a neighbour's connection on this event, joining quietly or not."""
    member = Member(config(5, A, listen_ticks=40))
    member.receive(Hello(7, B, False))
    events = [e.kind for _ in range(10) for e in member.tick().events]
    assert member.listening and "neighbour-expired" in events and not member.neighbours


_FIELD_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-3, 2**53 + 3), st.integers(4090, 4100),
                          st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                          st.sampled_from(["tcp://a:1", "udp://a:1", "tcp://" + "x" * 300]))


_ESTIMATE_FIELDS = ("id", "endpoint", "tick", "x", "low", "low_from", "low_tick", "low_hops", "ceiling",
                    "ceiling_tick", "ceiling_hops")


@settings(max_examples=800, deadline=None)
@given(st.fixed_dictionaries({name: _FIELD_VALUES for name in _ESTIMATE_FIELDS}), st.sampled_from(_ESTIMATE_FIELDS),
       _FIELD_VALUES, st.booleans())
def test_the_fast_estimate_check_accepts_only_what_the_field_checks_accept_as_the_same(body, name, value,
                                                                                      typical) -> None:
    """protocol._plain_estimate is a shortcut: whatever it takes, wire.from_fields takes as the same message."""
    from leader_elect.core import protocol, wire

    if typical:  # a well-formed body with one field drawn at random
        good = {"id": 3, "endpoint": "tcp://a:1", "tick": 9, "x": 3.5, "low": None, "low_from": 0, "low_tick": 0,
                "low_hops": 0, "ceiling": 2, "ceiling_tick": 8, "ceiling_hops": 1}
        body = {**good, name: value}
    fast = protocol._plain_estimate(body)
    if fast is not None:
        slow = wire.from_fields(Estimate, body)
        assert slow == fast and all(type(getattr(fast, n)) is type(getattr(slow, n)) for n in body)


@pytest.mark.parametrize("rules", [3, 4])
def test_news_older_than_what_a_neighbour_said_itself_is_refused_from_rules_4(rules: int) -> None:
    """A leader at its ID hears neighbour 6 directly (risen above 4), then, by a slower path, old news
    that 6 was below 3. Rules 3 believed the hearsay for staleness ticks and the readout fell to
    electing (a watcher saw 4, none, 4 under load); rules 4 knows 6's later tick and refuses it.
    Hearsay from after 6's last word still counts, and is taken."""
    member = Member(config(4, A, initial_estimate=4.0, rules=rules), ())
    for tick in range(1, 30):
        member.receive(Estimate(6, B, tick, 4.05))
        member.receive(Estimate(8, C, tick, 4.06))
        member.tick()
    assert (member.readout.leader, member.readout.state, member.readout.is_leader) == (4, STABLE, True)
    stale_relay = Estimate(8, C, 30, 4.06, low=2.97, low_from=6, low_tick=20, low_hops=1)
    member.receive(stale_relay)
    member.tick()
    assert member.readout.state == (ELECTING if rules == 3 else STABLE)
    fresher_relay = Estimate(8, C, 31, 4.06, low=2.97, low_from=6, low_tick=40, low_hops=1)
    for _ in range(2):
        member.receive(fresher_relay)
        member.tick()
    assert member.readout.state == ELECTING


def _relayed_low(step) -> tuple[float | None, int]:  # noqa: ANN001
    estimate = next(message for _, message in step.sends if isinstance(message, Estimate))
    return estimate.low, estimate.low_from


@pytest.mark.parametrize("rules", [3, 4])
def test_news_is_relayed_the_round_after_it_arrived_not_when_lower_news_dies_from_rules_4(rules: int) -> None:
    """Member 6's news arrives while member 5's lower news is believed, so it is not the lowest. Rules 3
    relayed 6's news once 5's died, as if it were fresh: down a grid, news of a member that had long
    risen then lived staleness ticks more at every hop. Rules 4 relays news the round after it arrived
    (the lowest of what arrived), and never later."""
    member = Member(config(10, A, initial_estimate=9.0, rules=rules), ())
    member.receive(Estimate(20, B, 1, 9.0, low=1.0, low_from=5, low_tick=100, low_hops=1))
    assert _relayed_low(member.tick()) == (1.0, 5)
    member.receive(Estimate(20, B, 2, 9.0, low=2.0, low_from=6, low_tick=100, low_hops=1))
    assert _relayed_low(member.tick()) == ((1.0, 5) if rules == 3 else (2.0, 6))
    relayed = []
    for tick in range(3, 12):
        member.receive(Estimate(20, B, tick, 9.0))
        relayed.append(_relayed_low(member.tick()))
    origins = [origin for _, origin in relayed]
    if rules == 3:
        assert origins.index(6) > origins.index(5)  # 6's news, relayed after 5's died
    else:
        assert 5 not in origins and 6 not in origins


def test_a_lost_link_drops_the_neighbour_at_once_and_only_a_neighbour() -> None:
    member = Member(config(4, A), (B,))
    member.receive(Hello(9, B, reply=False))
    member.tick()
    step = member.link_lost(B)
    assert [(e.kind, e.data) for e in step.events] == [("neighbour-lost", {"endpoint": B, "id": 9})]
    assert B not in member.neighbours and member.pace == 1
    assert member.link_lost(B).events == [] and member.link_lost(C).events == []
    member.receive(Hello(9, B, reply=False))  # alive after all: its next message adds it again
    assert B in member.neighbours


def test_the_ceiling_is_named_only_while_no_estimate_is_at_or_below_the_id_under_it() -> None:
    """Member 5 sits at its ID, but member 3, still climbing after a leader left, is at 2.5: the
    lowest ID at its ID is not the minimum, and the readout must not name it (docs/SAFETY.md). An
    estimate above 4, the ID under 5, holds nothing back: the others may still be on their way."""
    def readouts(other_id: int, other_x: float) -> set[tuple[int | None, str]]:
        member = Member(config(8, A, initial_estimate=6.0), ())
        seen = set()
        for tick in range(1, 60):
            member.receive(Estimate(5, B, tick, 5.0))
            member.receive(Estimate(other_id, C, tick, other_x))
            member.tick()
            seen.add((member.readout.leader, member.readout.state))
        return seen

    assert readouts(3, 2.5) == {(None, ELECTING)}
    assert readouts(7, 4.0) == {(None, ELECTING)}  # 4.0 is what a member with ID 4 at its ID would say
    assert readouts(7, 4.2) == {(None, ELECTING), (5, STABLE)}


@pytest.mark.parametrize("rules", [4, 5])
def test_news_that_stopped_advancing_is_believed_a_few_of_its_periods_from_rules_5(rules: int) -> None:
    """Member 30, climbing after a leader left, was the lowest while it was below 4, and news of it came
    every round; then it rose, and lower news (5, at its ID) went in its place. Rules 4 believed the
    last news of 30 for staleness ticks and held the readout back that long; rules 5 believes news
    that came every round for NEWS_BELIEF_MIN_TICKS after it stopped, and names 5 then. News that
    keeps coming is believed as long as it comes, at any period up to staleness."""
    from leader_elect.core.news import CONFIRM_TICKS, NEWS_BELIEF_MIN_TICKS

    member = Member(config(20, A, initial_estimate=6.0, rules=rules, staleness_ticks=25), ())
    for tick in range(1, 50):
        member.receive(Estimate(5, B, tick, 5.0, low=3.0 + tick / 100, low_from=30, low_tick=tick, low_hops=1))
        member.tick()
    assert member.readout.state == ELECTING  # 30 at 3.5 is at or below 4, the ID under 5
    stopped = member.ticks
    while member.readout.state == ELECTING and member.ticks < stopped + 100:
        member.receive(Estimate(5, B, member.ticks + 1, 5.0))  # its ticks step by 1: nothing lost
        member.tick()
    waited = member.ticks - stopped
    assert member.readout.leader == 5 and member.readout.state == STABLE
    staleness = member.config.staleness_ticks
    if rules == 4:
        assert waited > staleness
    else:
        assert NEWS_BELIEF_MIN_TICKS < waited <= NEWS_BELIEF_MIN_TICKS + CONFIRM_TICKS + 1 < staleness

    slow = Member(config(20, A, initial_estimate=6.0, rules=rules, staleness_ticks=25), ())
    for tick in range(1, 200):  # news every 20 ticks, twice the minimum apart: believed once its pace is seen
        if tick % 20 == 0:
            slow.receive(Estimate(5, B, tick, 5.0, low=3.5, low_from=30, low_tick=tick, low_hops=1))
        else:
            slow.receive(Estimate(5, B, tick, 5.0))
        slow.tick()
        if tick > 45:
            assert slow.readout.state == ELECTING, tick



@pytest.mark.parametrize("rules", [8, 9])
def test_news_that_came_early_keeps_the_belief_it_had_from_rules_9(rules: int) -> None:
    """Member 2 sits at its ID two hops away, and both our neighbours relay its news at rest, every 5
    ticks: B first, C 3 ticks later. Once, two of B's messages arrive in one of our rounds (a starved
    process bunches them), then B dies. Rules 5-8 took the ticks between those two advances, 0, for
    the news's period and believed it NEWS_BELIEF_MIN_TICKS, less than the advance before had promised:
    C's next advance came after that, and the readout flickered to electing with the leader alive
    (seen in a real run with four workers on two cores). Rules 9 keeps what was promised."""
    member = Member(config(20, A, initial_estimate=6.0, rules=rules, staleness_ticks=25), ())

    def relay(endpoint: str, relay_id: int, their_tick: int, news_tick: int) -> None:
        member.receive(Estimate(relay_id, endpoint, their_tick, 2.05, ceiling=2, ceiling_tick=news_tick,
                                ceiling_hops=1))

    states = []
    for t in range(1, 90):
        if t <= 60 and t % 5 == 0:
            relay(B, 9, t, 100 + t)
        if t == 60:
            relay(B, 9, 65, 165)  # B's next message, in the same round
        if t == 61:
            member.link_lost(B)
        if t % 5 == 3:
            relay(C, 7, t, 100 + t - 3)
        member.tick()
        states.append((t, member.readout.leader, member.readout.state))
    assert states[59] == (60, 2, STABLE)
    after = {state for _, _, state in states[60:]}
    assert after == ({STABLE} if rules == 9 else {STABLE, ELECTING}), states[60:]


@pytest.mark.parametrize("rules", [6, 7])
def test_a_relay_sends_the_rise_of_a_member_it_told_was_low_from_rules_7(rules: int) -> None:
    """Member 30, climbing after a leader left, was the lowest news we had, and we relayed it. Then 30
    rose past 4, the ID under the ceiling 5 that we know: our low slot now holds only what the message
    says anyway (our own estimate, or 5's news, which is also the ceiling's), so rules 7 sends 30's
    rise in it, once, and the members we told 30 was low replace that news instead of believing it
    a few periods more. Rules 6 never sent it: relays forward only the lowest news that arrived."""
    member = Member(config(20, A, initial_estimate=6.0, rules=rules, staleness_ticks=25), ())
    for tick in range(1, 20):
        member.receive(Estimate(5, B, tick, 5.0))
        member.receive(Estimate(30, C, tick, 3.0 + tick / 100))
        low, origin = _relayed_low(member.tick())
    assert origin == 30 and low == pytest.approx(3.19)
    relayed = []
    for tick in range(20, 30):
        member.receive(Estimate(5, B, tick, 5.0))
        member.receive(Estimate(30, C, tick, 6.0 + tick / 100))
        relayed.append(_relayed_low(member.tick()))
    origins = [origin for _, origin in relayed]
    if rules == 7:
        assert origins[0] == 30 and relayed[0][0] == pytest.approx(6.2) and 30 not in origins[1:]
    else:
        assert 30 not in origins
    assert member.readout.leader == 5 and member.readout.state == STABLE


@pytest.mark.parametrize("rules", [6, 7])
def test_news_of_a_member_at_its_id_replaces_its_lower_news_from_rules_7(rules: int) -> None:
    """We heard member 5 at 3.9, relayed, then only that it sits at its ID (a ceiling, at later ticks of
    its own). That is news of its estimate too: rules 7 replaces 3.9 with 5.0 and names 5 at once;
    rules 6 kept 3.9, at or below 4, the ID under 5, and held the readout back until it ran out."""
    from leader_elect.core.news import CONFIRM_TICKS, NEWS_BELIEF_MIN_TICKS

    member = Member(config(20, A, initial_estimate=6.0, rules=rules, staleness_ticks=25), ())
    for tick in range(1, 15):
        member.receive(Estimate(8, B, tick, 6.0, low=3.9, low_from=5, low_tick=100 + tick, low_hops=1))
        member.tick()
    assert member.readout.state == ELECTING
    at_id = member.ticks
    while member.readout.state == ELECTING and member.ticks < at_id + 100:
        tick = member.ticks + 1
        member.receive(Estimate(8, B, tick, 6.0, ceiling=5, ceiling_tick=100 + tick, ceiling_hops=1))
        member.tick()
    assert member.readout.leader == 5 and member.readout.state == STABLE
    waited = member.ticks - at_id
    assert waited == CONFIRM_TICKS if rules == 7 else waited > NEWS_BELIEF_MIN_TICKS

def test_ticks_on_the_wire_count_from_the_epoch_and_the_epoch_is_checked() -> None:
    member = Member(config(4, A, tick_epoch=1_000, listen_ticks=0), (B,))
    member.receive(Hello(9, B, reply=False))
    estimate = next(m for _, m in member.tick().sends if isinstance(m, Estimate))
    assert estimate.tick == 1_000 + member.ticks and member.ticks == 1  # the member's own timers are untouched
    for bad in (-1, 1.5, True, 2**53):
        with pytest.raises(ValueError, match="tick_epoch"):
            config(4, A, tick_epoch=bad)
    recorded = config(4, A).to_dict()
    del recorded["tick_epoch"]  # a recording made before epochs
    assert MemberConfig.from_dict(recorded).tick_epoch == 0
    assert MemberConfig.from_dict(config(4, A, tick_epoch=7).to_dict()).tick_epoch == 7


def test_news_is_believed_for_staleness_while_links_lose_messages() -> None:
    """On links that lose messages relayed news misses rounds at every lossy hop, so a member that has
    seen loss lately (a neighbour's ticks stepping by neither 1 nor its rest) believes news for
    staleness, not for a few of its periods: the readout does not flicker to electing."""
    member = Member(config(20, A, initial_estimate=6.0, staleness_ticks=25), ())
    for tick in range(1, 50):  # at tick 40 two of its messages were lost: its ticks jump by 3
        member.receive(Estimate(5, B, tick + (2 if tick >= 40 else 0), 5.0, low=3.5, low_from=30, low_tick=tick,
                                low_hops=1))
        member.tick()
    assert member.readout.state == ELECTING
    stopped = member.ticks
    while member.readout.state == ELECTING and member.ticks < stopped + 100:
        member.receive(Estimate(5, B, member.ticks + 3, 5.0))
        member.tick()
    assert member.readout.leader == 5 and member.ticks - stopped > member.config.staleness_ticks


@pytest.mark.parametrize("rules", [5, 6])
def test_a_restarted_member_and_an_id_change_wait_staleness_not_the_window_from_rules_6(rules: int) -> None:
    """A member that restarts (its quiet join ends) or changes its ID reads the news, which nobody believes
    for longer than staleness: from rules 6 it may say stable once it has run staleness_ticks rounds, and
    then names the right leader; rules 3-5 waited the whole window."""
    from leader_elect.core.news import CONFIRM_TICKS
    from leader_elect.sim.virtual import Network, VirtualNet

    net = VirtualNet(7, Network(delay_min_ms=0.1, delay_max_ms=0.5))
    ends = [f"tcp://127.0.0.1:{2001 + i}" for i in range(6)]
    for i, end in enumerate(ends):  # a ring, IDs 3, 6, ..., 18
        net.add(MemberConfig(3 * (i + 1), end, rules=rules), (ends[i - 1],))
    net.run_until(20_000_000_000)
    joiner = ends[3]

    def rounds_until_stable(leader: int) -> int:
        """The joiner's rounds since its quiet join or its ID change (its readout's history) when it first
        reads ``leader`` as stable."""
        node = net.nodes[joiner]
        for _ in range(200):
            net.run_until(net.now_ns + node.tick_ns)
            if node.readout.state == STABLE:
                assert node.readout.leader == leader
                return len(node.member._history)
        raise AssertionError("the joiner never read a stable leader")

    net.crash(joiner, closes_links=True)
    net.run_until(net.now_ns + 1_000_000_000)
    net.add(MemberConfig(12, joiner, rules=rules), (ends[2],))
    restarted = rounds_until_stable(3)
    net.set_id(joiner, 20)  # not the leader: the leader stays 3
    changed = rounds_until_stable(3)
    staleness, window = MemberConfig(1, A).staleness_ticks, MemberConfig(1, A).window
    for rounds in (restarted, changed):
        if rules >= 6:
            assert staleness <= rounds <= staleness + CONFIRM_TICKS < window
        else:
            assert rounds == window  # the history holds a window: the readout waited for it whole
    assert all(node.readout.leader == 3 and node.readout.state == STABLE for node in net.live().values())


def _failovers_ms(rules: int, trials: int) -> list[float]:
    """Kill -9 of the leader from rest on the virtual network (FIFO links, as TCP's), 16 members on a random
    connected graph with IDs scattered over 1..1000; virtual ms until every survivor is stable on the next."""
    import numpy as np

    from leader_elect.core import topology
    from leader_elect.sim import graphs
    from leader_elect.sim.virtual import Network, VirtualNet

    rng = np.random.default_rng(1)
    edges = graphs.random_connected(16, 8, rng)
    assert topology.is_connected_from(topology.from_edges(graphs.names(16)[1:], [e for e in edges if "1" not in e]),
                                      ["2"])
    ids = sorted(int(v) for v in rng.choice(np.arange(1, 1001), size=16, replace=False))
    net = VirtualNet(1, Network(delay_min_ms=0.3, delay_max_ms=0.3))
    ends = {name: f"tcp://m{name}:7000" for name in graphs.names(16)}
    seeds = {name: tuple(ends[a] for a, b in edges if b == name) for name in ends}
    ms = 1_000_000

    def start(name: str) -> None:
        net.add(MemberConfig(ids[int(name) - 1], ends[name], rules=rules), seeds[name])

    def run_until_all(leader: int, resting: bool) -> None:
        for _ in range(60_000):
            nodes = net.live().values()
            if all(n.readout.state == STABLE and n.readout.leader == leader and (n.member.pace > 1 or not resting)
                   for n in nodes):
                return
            net.run_until(net.now_ns + ms)
        raise AssertionError(f"no agreement on {leader}")

    for name in ends:
        start(name)
    times = []
    for _ in range(trials):
        run_until_all(ids[0], resting=True)
        killed = net.now_ns
        net.crash(ends["1"], closes_links=True)
        run_until_all(ids[1], resting=False)
        times.append((net.now_ns - killed) / ms)
        start("1")
    return times


def test_after_a_failover_the_rises_clear_the_climbers_old_news_sooner_from_rules_7() -> None:
    """The next leader's climb to its ID takes the same time under both rules; what rules 7 cuts is
    the time after it, when members still believed news of climbers from below its ID (rules 6: up
    to 150 ms more on this graph, benchmarks/virtual_failover.py). Deterministic: virtual time."""
    before, after = _failovers_ms(6, 3), _failovers_ms(7, 3)
    assert max(after) < min(before), (before, after)


def test_new_seeds_get_a_hello_at_once_and_old_ones_none_more() -> None:
    """SetSeeds (what --peers-dns found): HELLO now to seeds that are new and not neighbours, never to
    ourselves; a seed no longer listed is no longer greeted every hello_every ticks."""
    from leader_elect.core.inputs import SetSeeds, read_input

    own = "tcp://127.0.0.1:7001"
    member = Member(MemberConfig(3, own, hello_every=5), ("tcp://127.0.0.1:7002",))
    member.step(SetSeeds(("tcp://127.0.0.1:7002",)))
    step = member.step(SetSeeds((own, "tcp://127.0.0.1:7003", "tcp://127.0.0.1:7002", "tcp://127.0.0.1:7003")))
    assert [(to, type(m).__name__) for to, m in step.sends] == [("tcp://127.0.0.1:7003", "Hello")]
    assert member.seeds == ("tcp://127.0.0.1:7003", "tcp://127.0.0.1:7002")
    member.step(SetSeeds(("tcp://127.0.0.1:7003",)))
    greeted = {to for _ in range(12) for to, m in member.tick().sends if type(m).__name__ == "Hello"}
    assert greeted == {"tcp://127.0.0.1:7003"}
    value = SetSeeds(("tcp://a:1", "tcp://b:2"))
    assert read_input({"kind": value.kind, **value.details()}) == value  # as recorded, as replayed
