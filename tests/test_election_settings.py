"""Named elections without processes: the settings that declare them, the daemon's merge of their sends, and a
relay's member (docs/OPERATIONS.md, "Elections"; docs/ALGORITHM.md, "Elections and relays")."""

from __future__ import annotations

import pytest

from leader_elect.cli.member import settings_of
from leader_elect.core.config import RELAY_CEILING, MemberConfig
from leader_elect.core.driver import Driver
from leader_elect.core.elections import Elections
from leader_elect.core.inputs import Receive, Start, Tick
from leader_elect.core.member import Member
from leader_elect.core.protocol import Estimate, Estimates, Farewell, Greeting, Hello
from leader_elect.node.endpoints import SettingsError
from leader_elect.node.settings import ElectionSpec, build_settings

A, B = "tcp://127.0.0.1:7701", "tcp://127.0.0.1:7702"
BASE = {"bind": A}


def specs(**values: object) -> tuple[ElectionSpec, ...]:
    return build_settings({**BASE, **values}).election_specs()


def test_elections_and_relays_are_declared_next_to_the_default_one() -> None:
    assert specs(id=3) == (ElectionSpec("default", 3),)
    assert specs(id=3, elections={"backups": 8}, relays={"cron": 40}, advertise="http://a") == (
        ElectionSpec("default", 3, False, "http://a"), ElectionSpec("backups", 8, False, "http://a"),
        ElectionSpec("cron", 40, True, None))
    # from the command line's NAME=ID items, and without --id: no default election
    only = specs(elections=["backups=8", "db.shard-2=4"], advertise_in=["backups=tcp://x:1"])
    assert only == (ElectionSpec("backups", 8, False, "tcp://x:1"), ElectionSpec("db.shard-2", 4))
    assert build_settings({**BASE, "elections": ["backups=8"]}).config.member_id == 8


@pytest.mark.parametrize(("values", "message"), [
    ({}, "needs --id, --id-from-hostname or --election"),
    ({"id": 3, "elections": ["default=4"]}, "given twice"),
    ({"id": 3, "elections": ["a=4"], "relays": ["a=5"]}, "given twice"),
    ({"id": 3, "elections": ["a"]}, "NAME=VALUE"),
    ({"id": 3, "elections": ["-a=4"]}, "not an election name"),
    ({"id": 3, "elections": ["a=0"]}, "member id must be"),
    ({"id": 3, "elections": {f"e{i}": i + 1 for i in range(128)}}, "at most 128"),
    ({"id": 3, "advertise_in": ["b=x"]}, "not in election 'b'"),
    ({"id": 3, "run_election": "b"}, "not in election 'b'"),
])
def test_bad_election_settings_are_refused_with_a_clear_line(values: dict, message: str) -> None:
    with pytest.raises(SettingsError, match=message):
        build_settings({**BASE, **values})


def test_the_command_line_and_the_environment_give_elections(monkeypatch: pytest.MonkeyPatch) -> None:
    from leader_elect.cli.commands import find
    from leader_elect.cli.parse import values

    monkeypatch.setenv("LEADER_ELECT_ELECTION", "backups=8 cron=9")
    given = values(find(["member"]), ["--id", "3", "--bind", A, "--relay", "reports=20"])  # type: ignore[arg-type]
    assert given is not None
    settings = settings_of(given)
    assert [(s.name, s.member_id, s.relay) for s in settings.election_specs()] == [
        ("default", 3, False), ("backups", 8, False), ("cron", 9, False), ("reports", 20, True)]


def _elections(endpoint: str, ids: dict[str, int], seeds: tuple[str, ...] = ()) -> Elections:
    node = Elections(endpoint)
    for name, member_id in ids.items():
        node.add(name, Driver(Member(MemberConfig(member_id, endpoint, listen_ticks=0), seeds)), start=False)
    return node


def test_one_greeting_names_every_election_and_unknown_elections_are_dropped_and_counted() -> None:
    node = _elections(A, {"default": 3, "backups": 9}, (B,))
    start = node.each(Start())
    assert start.sends == [(B, Greeting(A, True, {"default": 3, "backups": 9}))]
    other = _elections(B, {"backups": 4, "cron": 7})
    replied = other.receive(start.sends[0][1])
    assert replied.sends == [(A, Greeting(B, False, {"backups": 4}))]  # it is in backups only, of those
    assert other.unknown == 1 and set(other.neighbours()) == {A}
    assert not other.member("cron").neighbours
    node.receive(replied.sends[0][1])
    assert B in node.member("backups").neighbours and B not in node.member("default").neighbours
    tick = other.each(Tick())
    ((to, wire),) = tick.sends
    assert to == A and type(wire) is Estimates and [name for name, _ in wire.elections] == ["backups"]
    gone = node.remove("backups")
    assert gone.sends == [(B, Farewell(A, {"backups": 9}))] and "backups" not in node


def test_an_election_joined_later_greets_the_neighbours_of_the_others() -> None:
    node = _elections(A, {"default": 3})
    node.receive(Greeting(B, False, {"default": 5}))
    joined = node.add("cron", Driver(Member(MemberConfig(8, A), ())))
    assert joined.sends == [(B, Greeting(A, True, {"cron": 8}))]


def test_a_relay_runs_the_law_without_a_ceiling_and_never_reads_itself_at_its_id() -> None:
    relay = Member(MemberConfig(2, A, relay=True, listen_ticks=0))
    assert relay.x == RELAY_CEILING and MemberConfig(2, A, relay=True).to_dict()["relay"] is True
    assert "relay" not in MemberConfig(2, A).to_dict()  # recordings of candidates are as before
    relay.step(Receive(Hello(5, B, False)))
    for tick in range(1, 200):
        relay.step(Receive(Estimate(5, B, tick, 5.0)))
        step = relay.step(Tick())
        (_, sent), = [send for send in step.sends if type(send[1]) is Estimate]
        assert sent.relay and not step.readout.is_leader
    assert step.readout.leader == 5 and step.readout.state == "stable"
    assert 5.0 < relay.x < 5.5  # it follows the candidate's estimate, not its own ID (2, below it)
    relay.step(Receive(Estimate(5, B, 200, 2.0)))  # a neighbour's estimate at the relay's ID
    relay.step(Tick())
    assert relay.x != 2.0 or not relay.readout.is_leader
