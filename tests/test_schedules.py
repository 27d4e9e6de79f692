"""Seeded random schedules of the real members on the virtual-time network (sim/schedules.py):
no schedule breaks a promise, a seed replays exactly, the checker catches a broken readout, and
a recorded virtual run replays bit for bit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import leader_elect.core.member as member_module
from leader_elect.core.config import MemberConfig
from leader_elect.core.driver import Driver
from leader_elect.core.inputs import elapsed_of
from leader_elect.record.reader import inputs as record_inputs
from leader_elect.record.reader import read_file
from leader_elect.record.replay import replay
from leader_elect.record.sink import RecordingSink
from leader_elect.record.writer import Recorder
from leader_elect.sim.schedules import explore
from leader_elect.sim.virtual import Network, VirtualNet

#: The suite's seeds: 12 (about 10 s of one core here), in four blocks so the workers share them; ``--run-slow``
#: adds seeds 12-299. Fewer than the 24 of earlier releases, to keep the pure suite within its minute: the
#: explorer is exercised at scale by benchmarks/schedules.py, which runs other seeds on every core for as long
#: as it is given (about 100 a minute here; it prints how many), and is the place to look for a rare schedule.
SEEDS, SLOW_SEEDS = range(12), range(12, 300)


@pytest.mark.parametrize("block", range(4))
def test_no_schedule_breaks_a_promise(block: int) -> None:
    _no_failing([s for s in SEEDS if s % 4 == block])


@pytest.mark.slow
@pytest.mark.parametrize("block", range(6))
def test_no_schedule_breaks_a_promise_soak(block: int) -> None:
    _no_failing([s for s in SLOW_SEEDS if s % 6 == block])


def _no_failing(seeds: list[int]) -> None:
    failing = [o.to_dict() for o in map(explore, seeds) if not o.ok]
    assert not failing, json.dumps(failing[:2], indent=1)


#: Schedules of three elections a member (the default, e1 and e2, with relays), checked election by election:
#: three short ones in CI (2.3 s of one core here; between them crashes, a join, leaves, a restart, ID changes,
#: a partition and a stall), 40 more with ``--run-slow``.
ELECTION_SEEDS = (307, 312, 316)
SLOW_ELECTION_SEEDS = tuple(seed for seed in range(300, 343) if seed not in ELECTION_SEEDS)


def test_no_schedule_of_several_elections_breaks_a_promise_in_any() -> None:
    failing = [o.to_dict() for o in (explore(seed, elections=3) for seed in ELECTION_SEEDS) if not o.ok]
    assert not failing, json.dumps(failing[:2], indent=1)


@pytest.mark.slow
def test_no_schedule_of_several_elections_breaks_a_promise_in_any_soak() -> None:
    failing = [o.to_dict() for o in (explore(seed, elections=3) for seed in SLOW_ELECTION_SEEDS) if not o.ok]
    assert not failing, json.dumps(failing[:2], indent=1)


#: Schedules under --expect (every member with the number it starts with, no joins), checked with no grace for
#: two claims or works anywhere and a minority leading: four with partitions in CI (about 2 s of one core
#: here; cuts 1 | 3, 2 | 2 and 1 | 1, heals, stalls, a crash and a restart), 122 more (all passed when written,
#: as did 40 of three elections) with ``--run-slow``.
EXPECT_SEEDS, SLOW_EXPECT_SEEDS = (609, 612, 629, 632), (601, 603, *range(30, 150))


def test_no_schedule_under_expect_lets_two_claim_anywhere_or_a_minority_lead() -> None:
    outcomes = [explore(seed, expect=True) for seed in EXPECT_SEEDS]
    assert all(any("partition" in event for event in o.events) for o in outcomes)
    failing = [o.to_dict() for o in outcomes if not o.ok]
    assert not failing, json.dumps(failing[:2], indent=1)


@pytest.mark.slow
def test_no_schedule_under_expect_lets_two_claim_anywhere_or_a_minority_lead_soak() -> None:
    failing = [o.to_dict() for o in (explore(seed, expect=True) for seed in SLOW_EXPECT_SEEDS) if not o.ok]
    failing += [o.to_dict() for o in (explore(seed, elections=3, expect=True) for seed in range(500, 540))
                if not o.ok]
    assert not failing, json.dumps(failing[:2], indent=1)


def test_the_checker_under_expect_catches_members_that_ignore_the_count(monkeypatch: pytest.MonkeyPatch) -> None:
    """Members that always believe they hold a majority: each side of a partition leads, which the checker
    sees (a minority leading, or two claiming or working across the cut)."""
    import leader_elect.core.member as member_module

    monkeypatch.setattr(member_module.Member, "quorum_reason", property(lambda self: None))
    kinds = {v.kind for seed in EXPECT_SEEDS for v in explore(seed, expect=True, stop_after=1).violations}
    assert kinds >= {"minority-leads", "two-claims-anywhere"}, kinds  # 609 shows the second, the others the first


def test_the_checker_catches_a_work_started_past_another_member_s_claim(monkeypatch: pytest.MonkeyPatch) -> None:
    """Members whose claim gate is always open: a leader starts its work while a connected member's lives."""
    monkeypatch.setattr(member_module.Member, "_claim_gate", lambda self: True)
    assert "two-works" in {v.kind for v in explore(0, stop_after=1).violations}


def test_the_checker_catches_a_stalled_leader_s_work_that_outlives_its_lease(monkeypatch: pytest.MonkeyPatch) -> None:
    """Work that its lease does not end: a stalled leader's lives on while the next leader starts its own. A
    stalled member bridges no two sides in the checker (seed 100010), but it is still connected to its own."""
    import leader_elect.sim.virtual as virtual

    monkeypatch.setattr(virtual.Work, "gone_ns", property(lambda self: self.stop_at_ns))
    outcome = explore(2, stop_after=1)
    assert any("stall" in event for event in outcome.events)
    assert "two-works" in {v.kind for v in outcome.violations}


def test_a_stalled_member_that_was_the_only_path_between_two_sides_leaves_them_apart() -> None:
    """Seed 100010: the leader stalls; a member whose links are that leader and a member cut off leads itself
    after the isolation time, while the other side's new leader works. Two sides, two works, as across a cut."""
    outcome = explore(100010)
    assert any("stall" in event for event in outcome.events)
    assert outcome.ok, outcome.to_dict()


def test_the_checker_of_several_elections_catches_a_relay_that_stands(monkeypatch: pytest.MonkeyPatch) -> None:
    """Members the schedule made relays, started as candidates: the checker, which knows them as relays, sees
    one lead (or the others stable on it), in the election where it does."""
    import leader_elect.sim.schedules as schedules

    def standing(member_id: int, endpoint: str, **options: Any) -> MemberConfig:
        return MemberConfig(member_id, endpoint, **{**options, "relay": False})

    monkeypatch.setattr(schedules, "MemberConfig", standing)
    caught = {"relay-claims", "not-minimum", "departed"}
    seen: list[set[str]] = []
    for seed in ELECTION_SEEDS:  # the first that catches it is enough (307, in a tenth of a second)
        seen.append({v.kind for v in explore(seed, elections=3, stop_after=1).violations})
        if seen[-1] & caught:
            break
    assert seen[-1] & caught, seen


def test_members_handed_the_decoded_frames_do_exactly_what_they_do_when_handed_the_objects(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The virtual network hands over the sender's objects; a daemon, what the frames decode to. Every step of
    every member is the same both ways, so the codec loses nothing a member reads (a decoder that once read a
    claim's tick into the estimate's own kept every member awake, and only real processes showed it)."""
    def steps(decoding: bool) -> list[str]:
        seen: list[str] = []
        feed = Driver.feed

        def recorded_feed(self: Driver, value: Any, record: Any = None) -> Any:
            step = feed(self, value, record)
            seen.append(repr((self.member.config.endpoint, value.kind, value.details(), step.sends, step.events,
                              step.tick, step.readout, self.member.pace)))
            return step

        with monkeypatch.context() as patch:
            patch.setattr(Driver, "feed", recorded_feed)
            patch.setattr(VirtualNet, "decode_on_delivery", decoding)
            for seed in (8, 9, 11):  # short, and between them every kind of event a schedule has
                explore(seed)
        return seen

    assert steps(decoding=True) == steps(decoding=False)


def test_a_seed_replays_exactly() -> None:
    first, again = explore(7), explore(7)
    assert first.events and first.events == again.events
    assert (first.checks, first.delivered, first.virtual_ms) == (again.checks, again.delivered, again.virtual_ms)


def test_the_checker_catches_a_readout_that_names_passing_values(monkeypatch: pytest.MonkeyPatch) -> None:
    def sloppy(self: member_module.Member) -> int | None:  # names floor(x), confirmed or not
        candidate = self._candidate(self.x)
        return candidate if candidate >= 1 else None

    monkeypatch.setattr(member_module.Member, "_confirmed", sloppy)
    # The first of 40 seeds whose schedule breaks a readout promise, explored one by one and each only until its
    # first broken promise. Seeds 21 and 29 (a leader crashes) catch it today, so they go first; the others
    # keep the test as strong if the schedules' generator changes.
    caught = next((o for o in (explore(seed, stop_after=1) for seed in (21, 29, *range(40)))
                   if {v.kind for v in o.violations} & {"departed", "not-minimum", "split"}), None)
    assert caught is not None, "a readout this sloppy must be caught"


@pytest.mark.processes  # runs the leader-elect command as a process
def test_the_cli_runs_schedules_and_names_the_replay_command() -> None:
    result = subprocess.run([sys.executable, "-m", "leader_elect", "explore", "--seeds", "3", "--first", "11",
                             "--json", "--verbose"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["schedules"] == 3 and report["failing"] == []
    assert [o["replay"] for o in report["outcomes"]][0] == "leader-elect explore --seed 11 --verbose"


def _recorded_net(tmp_path: Path, network: Network, ids: list[int]) -> tuple[VirtualNet, list[str]]:
    """Members on a line of seeds, each recorded by the daemon's own sink on the virtual clock."""
    net = VirtualNet(5, network)
    endpoints = [f"tcp://sim-{i}:7000" for i in range(len(ids))]
    for i, (endpoint, member_id) in enumerate(zip(endpoints, ids, strict=True)):
        def sink_for(config: MemberConfig, seeds: list[str] = endpoints[:i], e: str = endpoint) -> RecordingSink:
            header = {"config": config.to_dict(), "seeds": seeds, "tick_ms": 10.0, "bind": e, "process": e}
            return RecordingSink(lambda extra: Recorder(tmp_path, e[6:11], "run", {**header, **extra},
                                                        clock_ns=net.clock_ns), log=print)
        net.add(MemberConfig(member_id, endpoint), tuple(endpoints[:i]), tick_ms=9.0 + i, sink_for=sink_for)
    return net, endpoints


def _resting_ticks(path: Path) -> list[dict]:
    return [item for file in sorted(path.rglob("*.mcap")) for entry in read_file(file).entries
            if entry.topic == "/input" for item in record_inputs(entry.data) if elapsed_of(item) > 1]


def test_a_recorded_virtual_run_replays_bit_for_bit(tmp_path: Path) -> None:
    """Loss, duplication and reordering, a crash and an ID change, recorded by the daemon's sink."""
    net, endpoints = _recorded_net(tmp_path, Network(delay_min_ms=0.1, delay_max_ms=15.0, loss=0.1, duplicate=0.05),
                                   [2, 3, 4, 5])
    net.run_until(3_000_000_000)
    net.crash(endpoints[0])
    net.run_until(5_000_000_000)
    net.set_id(endpoints[1], 1)
    net.run_until(8_000_000_000)
    for node in net.live().values():
        node.sink.close()
    assert net.lost and net.duplicated
    assert not _resting_ticks(tmp_path), "a member rested on links that lose messages"
    result = replay(tmp_path)
    assert result["match"], result
    assert all(m["ticks_replayed"] > 250 for m in result["members"])


def test_a_crash_that_closes_links_is_seen_at_once_and_replays(tmp_path: Path) -> None:
    """A killed process's kernel closes its links: its neighbours drop it a network delay later, where
    a silent crash (a dead host) is found only after staleness; the lost-link inputs replay exactly."""
    net, endpoints = _recorded_net(tmp_path, Network(delay_min_ms=0.1, delay_max_ms=1.0), [2, 3, 4, 5])
    net.run_until(20_000_000_000)
    holders = [e for e, n in net.live().items() if endpoints[0] in n.member.neighbours]
    assert holders
    net.crash(endpoints[0], closes_links=True)
    net.run_until(net.now_ns + 5_000_000)
    assert not [e for e in holders if endpoints[0] in net.nodes[e].member.neighbours]
    net.run_until(net.now_ns + 10_000_000_000)
    silent = [e for e, n in net.live().items() if endpoints[1] in n.member.neighbours]
    net.crash(endpoints[1])
    net.run_until(net.now_ns + 5_000_000)
    assert silent and all(endpoints[1] in net.nodes[e].member.neighbours for e in silent)
    net.run_until(net.now_ns + 10_000_000_000)
    readouts = {e: n.readout for e, n in net.live().items()}
    assert all(r.state == "stable" and r.leader == 4 for r in readouts.values()), readouts
    for node in net.live().values():
        node.sink.close()
    lost = [i for f in tmp_path.rglob("*.mcap") for e in read_file(f).topic("/input") for i in record_inputs(e.data)
            if i["kind"] == "link-lost"]
    assert len(lost) == len(holders)
    result = replay(tmp_path)
    assert result["match"], result


def test_members_rest_fail_over_from_rest_and_replay_bit_for_bit(tmp_path: Path) -> None:
    """On links that lose nothing a settled cluster rests (rounds every few ticks); a crash of the
    leader is still seen and a new leader named by all; the resting ticks replay exactly."""
    net, endpoints = _recorded_net(tmp_path, Network(delay_min_ms=0.1, delay_max_ms=1.0), [2, 3, 4, 5])
    net.run_until(20_000_000_000)
    resting = {e: n.member.pace for e, n in net.live().items()}
    assert all(pace > 1 for pace in resting.values()), resting
    net.crash(endpoints[0])
    net.run_until(30_000_000_000)
    readouts = {e: n.readout for e, n in net.live().items()}
    assert all(r.state == "stable" and r.leader == 3 for r in readouts.values()), readouts
    for node in net.live().values():
        node.sink.close()
    assert _resting_ticks(tmp_path)
    result = replay(tmp_path)
    assert result["match"], result


def test_a_leader_restarted_right_after_its_failover_is_believed_beyond_its_neighbours() -> None:
    """A ring of 16 with scattered IDs (the failover benchmark's, seed 16): the leader (14) is killed,
    22 takes over while the others overshoot far above it, and 14 comes back at once. Its new
    process's news must be taken by every member, not refused as older than its old process's: ticks
    on the wire count from each process's start (MemberConfig.tick_epoch). When they restarted at 1,
    members beyond its neighbours stayed stable on 22 past the grace, falling from the overshoot."""
    from leader_elect.core.safety import SafetyLedger, components_of

    ids = [14, 22, 73, 94, 298, 346, 426, 463, 525, 531, 559, 618, 759, 814, 855, 873]
    ends = [f"tcp://ring-{i}:7000" for i in range(len(ids))]
    links = [(ends[i], ends[(i + 1) % len(ends)]) for i in range(len(ends))]
    net = VirtualNet(16, Network(delay_min_ms=0.1, delay_max_ms=0.5))

    def start(i: int) -> None:
        net.add(MemberConfig(ids[i], ends[i]), (ends[i - 1],))

    for i in range(len(ids)):
        start(i)
    config = MemberConfig(1, "tcp://x:1")
    ledger = SafetyLedger((config.staleness_ticks + config.window) * 0.01)

    def run_until(condition: object, limit_s: float = 60.0) -> None:
        deadline = net.now_ns + int(limit_s * 1e9)
        while not condition() and net.now_ns < deadline:  # type: ignore[operator]
            net.run_until(net.now_ns + 10_000_000)
            live = net.live()
            ledger.observe(net.now_ns / 1e9, components_of(list(live), links),
                           {e: n.member.member_id for e, n in live.items()},
                           {e: {"leader": n.readout.leader, "state": n.readout.state, "is_leader": n.readout.is_leader}
                            for e, n in live.items()})
        assert condition(), "not within the limit"  # type: ignore[operator]

    def all_on(leader: int, resting: bool = False) -> bool:
        return all(n.readout.state == "stable" and n.readout.leader == leader and (not resting or n.member.pace > 1)
                   for n in net.live().values())

    def leader_rests() -> bool:
        return all_on(14) and net.live()[ends[0]].member.pace > 1

    # Killed from rest the first time; after that from the leader's rest: a member that saw a neighbour's
    # steps jump stays awake for REST_AFTER_LOSS_TICKS (a minute), which a full rest would wait out.
    for cycle in range(3):
        run_until(lambda: all_on(14, resting=True) if cycle == 0 else leader_rests())  # noqa: B023
        net.crash(ends[0], closes_links=True)
        run_until(lambda: all_on(22))
        start(0)
        run_until(lambda: all_on(14))
    assert ledger.wrong_stable_s == 0.0 and ledger.departed_stable_s == 0.0 and ledger.two_claims_s == 0.0, \
        ledger.to_dict()
