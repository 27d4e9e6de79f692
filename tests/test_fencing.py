"""Rules 8, fencing (docs/SAFETY.md, "Never two at once"): the claims in a recording, the claim
gate, generations, a resume after a stall, and work that must stop before the next leader's starts,
on real Member state machines over the virtual-time network (sim/virtual.py)."""

from __future__ import annotations

import json

import pytest

from leader_elect.core.config import MemberConfig
from leader_elect.core.member import Member
from leader_elect.core.protocol import (
    MAX_CLAIMS,
    Claim,
    Estimate,
    ProtocolError,
    body_json,
    from_body,
)
from leader_elect.core.rules import CURRENT_RULES, rules_of
from leader_elect.node.state import GenerationFile
from leader_elect.sim.virtual import VirtualNet

A = "tcp://127.0.0.1:7701"
MS = 1_000_000


def _estimate(generation: int = 0, claims: tuple[Claim, ...] = ()) -> Estimate:
    return Estimate.of(3, A, 9, 3.0, None, 0, 0, 0, 0, 0, 0).fenced(generation, claims)


# --- the wire ------------------------------------------------------------------------

def test_the_claims_round_trip_in_a_recording() -> None:
    """On the wire: tests/test_protocol_v5.py."""
    claims = (Claim(3, 9, 0, 7, 18), Claim(5, 2**40, 3, 6, 0))
    message = _estimate(7, claims)
    rebuilt = from_body(Estimate, json.loads(body_json(message)))
    assert rebuilt == message and vars(rebuilt) == vars(message)
    plain = _estimate()
    assert "claims" not in vars(plain) and plain != message


def test_too_many_claims_are_refused_from_a_recording_too() -> None:
    body = json.loads(body_json(_estimate(1, (Claim(3, 9, 0, 1, 1),))))
    body["claims"] = [[i + 1, 1, 0, 1, 1] for i in range(MAX_CLAIMS + 1)]
    with pytest.raises(ProtocolError) as error:
        from_body(Estimate, body)
    assert error.value.reason == "claims"


def test_earlier_rules_send_no_claims_section() -> None:
    member = Member(MemberConfig(3, A, rules=7, listen_ticks=0))
    member.start()
    for _ in range(3):
        member.receive(Estimate.of(5, "tcp://127.0.0.1:7705", 1, 5.0, None, 0, 0, 0, 0, 0, 0))
        sends = member.tick().sends
    assert sends and all("claims" not in vars(message) for _, message in sends)


# --- members on the virtual network -------------------------------------------------------

def _line(net: VirtualNet, ids: list[int], lease: int | None = 10) -> list[str]:
    endpoints = [f"tcp://sim-{i}:7000" for i in range(len(ids))]
    for i, member_id in enumerate(ids):
        net.add(MemberConfig(member_id, endpoints[i], work_lease_ticks=lease), tuple(endpoints[max(0, i - 1):i]))
    return endpoints


def _run(net: VirtualNet, until_ms: float) -> None:
    net.run_until(int(until_ms * MS))


def test_the_leader_claims_once_under_a_generation_and_relays_it() -> None:
    net = VirtualNet(1)
    endpoints = _line(net, [3, 5, 7], lease=None)
    _run(net, 3000)
    leader = net.nodes[endpoints[0]].member
    assert leader.readout.is_leader and leader.holding and leader.generation == 1
    for endpoint in endpoints[1:]:
        member = net.nodes[endpoint].member
        assert member.generation_seen == 1 and member.leader_view()["generation"] == 1
        assert member.status_view()["claim"]["holding"] is False
    assert rules_of(CURRENT_RULES).fencing


def test_the_next_leader_waits_for_the_old_work_to_stop_and_takes_a_greater_generation() -> None:
    net = VirtualNet(2, work_stop_ms=1500.0)
    endpoints = _line(net, [3, 5, 7])
    _run(net, 3000)
    assert len(net.works) == 1 and net.works[0].generation == 1
    net.set_id(endpoints[0], 9)  # 5 is the minimum now; 3's work takes 1.5 s to stop
    _run(net, 3800)
    five = net.nodes[endpoints[1]].member
    assert five.readout.leader == 5 and five.readout.state == "stable" and not five.readout.is_leader
    assert five.waiting_for == (9,) and five.status_view()["claim"]["waiting_for"] == [9]
    _run(net, 6000)
    assert [w.endpoint for w in net.works] == [endpoints[0], endpoints[1]]
    old, new = net.works
    assert new.started_ns >= old.gone_ns and new.generation == 2
    assert five.readout.is_leader and five.waiting_for == ()


def test_a_stalled_leader_loses_its_work_by_its_lease_and_claims_only_after_fresh_rounds() -> None:
    net = VirtualNet(3)
    endpoints = _line(net, [3, 5, 7])
    _run(net, 3000)
    three = net.nodes[endpoints[0]]
    net.stall(endpoints[0], 2000.0)
    _run(net, 5000)
    first, second = net.works[:2]
    assert first.gone_ns <= 3000 * MS + first.lease_ns + 20 * MS  # its lease, not its member, ended it
    assert second.endpoint == endpoints[1] and second.started_ns > first.gone_ns
    _run(net, 5001)  # it has resumed: it claims nothing now
    assert not three.member.readout.is_leader and three.member.readout.leader is None
    _run(net, 8000)
    assert net.works[-1].endpoint == endpoints[0] and net.works[-1].generation == 3
    starts = sorted(net.works, key=lambda w: w.started_ns)
    assert all(a.gone_ns <= b.started_ns for a, b in zip(starts, starts[1:], strict=False))


def test_resume_drops_the_readout_at_once() -> None:
    net = VirtualNet(4)
    endpoints = _line(net, [3, 5], lease=None)
    _run(net, 3000)
    member = net.nodes[endpoints[0]].member
    assert member.readout.is_leader
    step = member.resume(100)
    assert not step.readout.is_leader and not member.holding
    assert [e.kind for e in step.events] == ["resumed", "claim-released", "leader-changed"]
    with pytest.raises(ValueError):
        member.resume(0)


def test_a_leaving_leader_releases_its_claim_in_a_last_estimate() -> None:
    net = VirtualNet(5)
    endpoints = _line(net, [3, 5, 7], lease=None)
    _run(net, 3000)
    step = net.nodes[endpoints[0]].member.leave()
    last = [m for _, m in step.sends if type(m) is Estimate]
    assert last and last[0].claims[0].origin == 3 and last[0].claims[0].hold == 0
    assert [type(m).__name__ for _, m in step.sends][-1] == "Bye"


def test_the_generation_kept_on_disk_only_grows(tmp_path) -> None:
    kept = GenerationFile(tmp_path, "tcp://127.0.0.1:7701")
    assert kept.load() == 0
    kept.save(7)
    kept.save(3)
    kept.close()
    assert kept.durable == 7
    assert GenerationFile(tmp_path, "tcp://127.0.0.1:7701").load() == 7
    kept.path.write_text("seven\n")
    with pytest.raises(ValueError, match="not a generation"):
        GenerationFile(tmp_path, "tcp://127.0.0.1:7701").load()
    member = Member(MemberConfig(3, A, generation_floor=7))
    assert member.generation_seen == 7
