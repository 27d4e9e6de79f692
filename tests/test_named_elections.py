"""Named elections on real member processes (docs/OPERATIONS.md, "Elections"): several elections over the
same members and links, each electing its own minimum; a kill moves only the elections its member led;
elections joined and left at run time; a relay that carries an election it never leads."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from leader_elect.core.protocol import LeaderRequest
from leader_elect.core.safety import one_stable_leader
from leader_elect.core.wire import MAX_BODY_BYTES
from leader_elect.node import client
from leader_elect.ops.commands import CHILD, Children
from leader_elect.ops.local import LocalCluster, LocalMember, wait_until
from leader_elect.ops.ports import free_port

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


def cli(*args: str, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "leader_elect", *args], capture_output=True, text=True,
                          timeout=timeout)


def view(member: LocalMember, election: str) -> dict | None:
    try:
        return client.leader(member.endpoint, 1.0, None, election)
    except client.Unreachable:
        return None


def agreed(members: list[LocalMember], election: str) -> int | None:
    """The leader every member names as stable in ``election``, if exactly one of them claims it."""
    views = [view(m, election) for m in members]
    return views[0]["leader"] if one_stable_leader(views) else None  # type: ignore[index]


def wait_for(members: list[LocalMember], election: str, leader: int, timeout: float = 60.0) -> None:
    wait_until(lambda: agreed(members, election) == leader, timeout, what=f"{election}: all agree on {leader}")


def http_status(url: str) -> int:
    try:
        return urllib.request.urlopen(url, timeout=5).status
    except urllib.error.HTTPError as error:
        return error.code


#: A ring of four, ranked one way in the default election and another in "backups": 3 leads the default
#: election, 2 (the second member) leads backups.
DEFAULT_IDS = [3, 6, 4, 8]
BACKUP_IDS = [9, 2, 7, 5]


def test_two_elections_elect_their_own_minimum_and_a_kill_moves_only_the_one_its_member_led(tmp_path: Path) -> None:
    port = free_port()
    with LocalCluster(tmp_path) as cluster:
        members: list[LocalMember] = []
        for index, (default_id, backup_id) in enumerate(zip(DEFAULT_IDS, BACKUP_IDS, strict=True)):
            extra = {"elections": f"{{ backups = {backup_id} }}"}
            if index == 1:
                extra["metrics_port"] = str(port)
            members.append(cluster.add(default_id, members[-1:], start=False, extra=extra))
        members[0].peers.append(members[-1].endpoint)
        for member in members:
            member.start()
        wait_for(members, "default", 3)
        wait_for(members, "backups", 2)
        # the real CLI, per election
        shown = cli("leader", "--connect", members[0].endpoint, "--election", "backups", "--json")
        assert shown.returncode == 0, shown.stderr
        seen = json.loads(shown.stdout)
        assert seen["election"] == "backups" and seen["member"] == 9 and seen["leader"] == 2
        assert cli("is-leader", "--connect", members[1].endpoint, "--election", "backups", "--quiet").returncode == 0
        assert cli("is-leader", "--connect", members[1].endpoint, "--quiet").returncode == 1
        missing = cli("leader", "--connect", members[0].endpoint, "--election", "nope")
        assert missing.returncode == 1 and "not in election 'nope'" in missing.stderr
        status = json.loads(cli("status", "--connect", members[2].endpoint, "--json").stdout)
        assert sorted(status["elections"]) == ["backups", "default"]
        assert status["elections"]["backups"]["member"] == 7 and status["member"] == 4
        assert wait_until(lambda: http_status(f"http://127.0.0.1:{port}/leader?election=backups") == 200, 30)
        assert http_status(f"http://127.0.0.1:{port}/leader") == 503
        assert http_status(f"http://127.0.0.1:{port}/leader?election=nope") == 404
        # one wire: a member of two elections keeps one link per neighbour, and one ESTIMATES carries both
        assert {n["id"] for n in status["elections"]["backups"]["neighbours"]} == {2, 5}
        members[0].signal(signal.SIGKILL)  # led the default election, not backups
        survivors = members[1:]
        moved: list[dict] = []
        unsettled = 0

        def default_moved() -> bool:
            """Meanwhile backups never names another leader and nobody else claims it. A moment of `electing`
            is not a move: a member reads it when its news of the leader is older than a few of its periods,
            as on this loaded machine when the leader's process was starved for 130 ms (replayed from CI)."""
            nonlocal unsettled
            views = [view(m, "backups") for m in survivors]
            moved.extend(v for v in views if v is not None and ((v["state"] == "stable" and v["leader"] != 2) or
                                                                (v["is_leader"] and v["member"] != 2)))
            unsettled += not one_stable_leader(views)
            return agreed(survivors, "default") == 4

        wait_until(default_moved, 60, interval=0.02, what="the default election moving to 4")
        assert moved == [], f"backups moved while the default election did: {moved[:3]}"
        wait_for(survivors, "backups", 2)
        log = (members[1].workdir / f"member-{members[1].port}.log").read_text()
        assert "[backups] claim-released" not in log, log[-2000:]  # its leader kept its claim throughout
        print(f"samples of backups not all stable on 2 while the default election moved: {unsettled}")
    # every election recorded on its own, and each replays bit for bit
    run = next(tmp_path.glob("run"))
    assert len(list(run.glob("*.backups.0000.mcap"))) == 4 and len(list(run.glob("m*[0-9].0000.mcap"))) == 4
    replayed = cli("replay", str(run), "--json", timeout=300)
    assert replayed.returncode == 0, replayed.stdout[-2000:] + replayed.stderr[-2000:]
    report = json.loads(replayed.stdout)
    assert report["match"] and len(report["members"]) == 8
    # analysis per election: the default one by default, with every other election's leader timeline
    analysed = cli("analyze", str(run), "--json", timeout=300)
    assert analysed.returncode == 0, analysed.stderr[-2000:]
    result = json.loads(analysed.stdout)
    assert result["election"] == "default" and sorted(result["elections"]) == ["backups", "default"]
    # each election's own leader (what follows depends on how long the run went on after the kill). The members
    # start one by one: those up before 3's process may elect their own minimum, 4, for a moment first (seen
    # under load, with the analysis's first change on 4 at 0.43 s and 3's at 1.15 s).
    leaders = [c["leader"] for c in result["changes"]]
    assert 3 in leaders[:2], leaders
    assert result["safety"]["two_claims_s"] == 0
    assert 2 in [c["leader"] for c in result["other_elections"]["backups"]][:2]
    backups = json.loads(cli("analyze", str(run), "--election", "backups", "--json", timeout=300).stdout)
    assert backups["election"] == "backups" and len(backups["members"]) == 4 and backups["other_elections"] == {}
    assert cli("analyze", str(run), "--election", "nope").returncode == 2


def test_an_election_joined_and_left_at_run_time(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring([3, 6, 4])
        cluster.wait_for_leader(3)
        for member, cron_id in zip(members, (8, 5, 7), strict=True):
            joined = cli("join-election", "cron", str(cron_id), "--connect", member.endpoint, "--json")
            assert joined.returncode == 0, joined.stderr
            assert json.loads(joined.stdout) == {"election": "cron", "id": cron_id, "relay": False}
        wait_for(members, "cron", 5)
        again = cli("join-election", "cron", "9", "--connect", members[0].endpoint)
        assert again.returncode == 1 and "already in election 'cron'" in again.stderr
        left = cli("leave-election", "cron", "--connect", members[1].endpoint)  # cron's leader leaves it
        assert left.returncode == 0, left.stderr
        wait_for([members[0], members[2]], "cron", 7)
        assert sorted(members[1].status()["elections"]) == ["default"]
        refused = client.request(members[1].endpoint, LeaderRequest("cron"), 2.0)
        assert refused.kind == "error" and refused.data["reason"] == "election"
        last = cli("leave-election", "default", "--connect", members[1].endpoint)
        assert last.returncode == 1 and "last election" in last.stderr
        assert agreed(members, "default") == 3  # the default election never moved


def test_a_relay_carries_an_election_it_never_leads(tmp_path: Path) -> None:
    """A line 5 - relay - 7 in election x: the news crosses the relay, the relay names the leader and never
    leads, also once it is alone in x."""
    with LocalCluster(tmp_path) as cluster:
        left = cluster.add(3, extra={"elections": "{ x = 5 }"})
        relay = cluster.add(1, [left], extra={"relays": "{ x = 1 }"})  # the lowest ID there is: still never leads
        right = cluster.add(4, [relay], extra={"elections": "{ x = 7 }"})
        line = [left, relay, right]
        wait_for(line, "default", 1)  # the relay stands in the default election: it leads that one
        claims: list[dict] = []

        def settled_on(leader: int) -> bool:
            views = [view(m, "x") for m in line if m.alive]
            claims.extend(v for v in views if v is not None and v["relay"] and v["is_leader"])
            return one_stable_leader(views) and views[0]["leader"] == leader  # type: ignore[index]

        wait_until(lambda: settled_on(5), 60, what="x: all three on 5, through the relay")
        relayed = view(relay, "x")
        assert relayed is not None and relayed["relay"] and relayed["member"] == 1 and not relayed["is_leader"]
        assert relayed["estimate"] < 5.5  # it runs the law: its estimate follows the leader's, not its own ID
        left.signal(signal.SIGKILL)
        wait_until(lambda: settled_on(7), 60, what="x: 7 leads once 5 is gone")
        right.signal(signal.SIGKILL)
        wait_until(lambda: not relay.status()["elections"]["x"]["neighbours"], 60, what="the relay alone in x")

        def names_none() -> bool:
            alone = view(relay, "x")
            claims.extend([alone] if alone is not None and alone["is_leader"] else [])
            return alone is not None and alone["leader"] is None

        # What it last heard of 7 is believed for at most staleness_ticks after (docs/SAFETY.md): then it names none.
        wait_until(names_none, 60, what="the relay's news of 7 to run out")
        isolation_s = 2 * relay.status()["elections"]["x"]["parameters"]["isolation_ticks"] * 0.01
        until = time.monotonic() + isolation_s
        while time.monotonic() < until:  # a bounded watch over twice the isolation time: it never leads
            alone = view(relay, "x")
            assert alone is not None and not alone["is_leader"] and alone["leader"] is None, alone
            time.sleep(0.05)
        assert claims == []
        refused = cli("set-id", "3", "--connect", relay.endpoint, "--election", "x")
        assert refused.returncode == 1 and "only relays" in refused.stderr


def _run_in_backups(tmp_path: Path) -> tuple[dict, Children]:
    """`run --run-election backups` members' settings, whose commands write pid files that ``Children`` counts."""
    pids = tmp_path / "pids"
    pids.mkdir()
    settings = {"tick_ms": 10, "__run__": [sys.executable, "-c", CHILD, str(pids)], "__grace_s__": 2.0,
                "__no_record__": True, "run_election": '"backups"'}
    return settings, Children(pids)


def test_run_follows_its_own_election_and_a_kill_of_another_election_s_leader_leaves_it_alone(
        tmp_path: Path) -> None:
    """`run --run-election backups`: the command runs on backups' leader (its LEADER_ELECT_MEMBER is the ID in
    backups), keeps running when the default election's leader is killed, and moves when its own is."""
    settings, children = _run_in_backups(tmp_path)
    with LocalCluster(tmp_path, settings) as cluster:
        members: list[LocalMember] = []
        for default_id, backup_id in ((3, 9), (6, 2), (4, 7)):  # a full mesh
            members.append(cluster.add(default_id, list(members), extra={"elections": f"{{ backups = {backup_id} }}"}))
        wait_for(members, "default", 3)
        children.wait_for(2)
        ((pid, _),) = children.live()
        members[0].signal(signal.SIGKILL)  # the default election's leader: backups' command stays
        wait_for(members[1:], "default", 4)
        if children.wait_for(2) != pid:  # only its lease may have ended it: a member starved past 100 ms (CI)
            log = (members[1].workdir / f"member-{members[1].port}.log").read_text()
            assert f"command pid {pid} ended (signal 9, lease)" in log, log[-2000:]
        members[1].signal(signal.SIGKILL)  # backups' leader: its command dies with it, 7's starts
        children.wait_for(7)
        assert children.most == 1


def test_a_run_member_that_led_another_election_alone_lets_its_next_leader_claim(tmp_path: Path) -> None:
    """`run --run-election backups`, started alone: it leads the default election too (isolation), with a claim.
    When a lower default ID joins, that claim must be released as any claim is, without a command to end: it
    was held under `run`'s lease, which only backups' command renews and ends, and the default election's
    next leader waited for it for good (seen in CI as a cluster whose default election never agreed)."""
    settings, children = _run_in_backups(tmp_path)
    with LocalCluster(tmp_path, settings) as cluster:
        alone = cluster.add(6, extra={"elections": "{ backups = 2 }"})
        wait_until(lambda: (view(alone, "default") or {}).get("is_leader"), 60, what="6 leads the default election")
        children.wait_for(2)  # backups' command (its pid file names its LEADER_ELECT_MEMBER, the ID in backups)
        joiner = cluster.add(3, [alone], extra={"elections": "{ backups = 9 }"})
        wait_for([alone, joiner], "default", 3)
        wait_for([alone, joiner], "backups", 2)
        children.wait_for(2)  # a sample, not an instant's: a command its lease ended is started again
        assert children.most == 1


def test_status_of_a_member_of_many_elections_is_one_reply_the_cli_reads(tmp_path: Path) -> None:
    """A member's status grows with its elections and their neighbours, past the 16 KiB a request's body may
    take: it is still one reply, which the CLI reads whole (it was refused as over that bound, and `status`
    said no member was running there)."""
    names = [f"shard-{j}" for j in range(1, 40)]
    table = ", ".join(f'"{name}" = {j}' for j, name in enumerate(names, start=2))
    with LocalCluster(tmp_path) as cluster:
        first = cluster.add(1, extra={"elections": f"{{ {table} }}"})
        cluster.add(50, [first], extra={"elections": f"{{ {table} }}"})
        wait_until(lambda: (view(first, names[-1]) or {}).get("state") == "stable", 60, what="the last election")
        shown = cli("status", "--connect", first.endpoint, "--json")
        assert shown.returncode == 0, shown.stderr
        status = json.loads(shown.stdout)
        assert sorted(status["elections"]) == sorted(["default", *names])
        assert all(len(election["neighbours"]) == 1 for election in status["elections"].values())
        assert len(shown.stdout.encode()) > MAX_BODY_BYTES  # the case this is about
