"""Never two at once: `leader-elect run` commands through stalls, slow stops, handovers and resumes.

Real `run` members on 127.0.0.1, each command a small process with a pid file (live_commands.py),
counted every 5 ms: at no sample may two commands live. The cases of docs/SAFETY.md ("Never two at
once"): the leader's member process stopped (SIGSTOP: its command keeps running unless its lease
ends it) for 0.5, 3 and 10 s and then continued; a command that ignores SIGTERM for most of its grace
while a lower ID joins, while the leader steps down, and while the leader's ID is raised; kill -9 of
the supervisor. Each command's fencing token (LEADER_ELECT_GENERATION) must be greater than every
earlier one.
"""

from __future__ import annotations

import itertools
import signal
import sqlite3
from pathlib import Path

import pytest

from leader_elect.core.protocol import SetIdRequest, StepDownRequest
from leader_elect.node import client
from leader_elect.ops.commands import CHILD, FENCED_WRITER, Children, alive, fenced_store, line, run_settings
from leader_elect.ops.local import LocalCluster, LocalMember, wait_until

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


def _tokens_grow(children: Children) -> None:
    """Each command's generation is greater than every earlier command's (the fencing token's promise)."""
    generations = [generation for _, generation in children.generations]
    assert all(g > 0 for g in generations), children.generations
    assert generations == sorted(generations) and len(set(generations)) == len(generations), children.generations


def _supervisor_of(member: LocalMember) -> int:
    assert member.process is not None
    pid = member.process.pid
    children = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        children += [int(c) for c in (task / "children").read_text().split()]
    supervisors = [c for c in children if "supervisor.py" in Path(f"/proc/{c}/cmdline").read_text()]
    assert len(supervisors) == 1, children
    return supervisors[0]


@pytest.mark.parametrize("stall_s", [0.5, 3.0, pytest.param(10.0, marks=pytest.mark.slow)])
def test_a_stalled_leader_loses_its_command_before_another_starts_and_claims_nothing_on_resuming(
        tmp_path: Path, stall_s: float) -> None:
    pids = tmp_path / "pids"
    pids.mkdir()
    children = Children(pids)
    with LocalCluster(tmp_path, run_settings(pids)) as cluster:
        three, five, seven = line(cluster, [3, 5, 7])
        cluster.wait_for_leader(3, timeout=90)
        first = children.wait_for(3)
        assert three.process is not None
        three.process.send_signal(signal.SIGSTOP)  # the member only: its supervisor and command run on
        try:
            children.watch(stall_s)
            assert not alive(first), "the stalled member's command outlived the stall"
        finally:
            three.process.send_signal(signal.SIGCONT)
        children.wait_for(3)  # it leads again once the one who took over has stopped
        children.watch(1.0)
        assert children.most == 1
        _tokens_grow(children)
        records = three.log_records()
        resumed = [r for r in records if r["event"] == "resumed"]
        assert resumed, "the member did not notice its stall"
        lease_ended = [r for r in records if r["event"] == "job-ended" and r.get("reason") == "lease"]
        assert lease_ended, "the stalled member's command was not ended by its lease"
        # After the stall it claims again only after the member that took over (if any) released, which it does
        # once its command has ended. The release itself is logged after its news was sent (a daemon sends a
        # step's messages, then logs its events), so under load the claim it lets through may be logged first:
        # the order the logs can prove is the command's end (logged before the release is even made) first.
        after = records[records.index(resumed[0]):]
        taken = [r["ts"] for r in after if r["event"] == "claim-taken"]
        fives = five.log_records()
        released = [r["ts"] for r in fives if r["event"] == "claim-released"]
        ended = [r["ts"] for r in fives if r["event"] == "job-ended"]
        if [m for m, _ in children.generations].count(5):
            assert taken and released and ended and min(taken) >= max(t for t in ended if t <= min(taken))
    print("stall", stall_s, "s: live commands over time (s, owners):", children.timeline, "gaps", children.gaps())


@pytest.mark.parametrize("change", ["lower-joins", "step-down", "id-raised"])
def test_a_slow_stopping_command_is_gone_before_the_next_leader_starts_its_own(tmp_path: Path, change: str) -> None:
    pids = tmp_path / "pids"
    pids.mkdir()
    children = Children(pids)
    slow_s = 1.5  # ignores SIGTERM for most of its grace
    with LocalCluster(tmp_path, run_settings(pids, CHILD, str(slow_s))) as cluster:
        three, five, seven = line(cluster, [3, 5, 7])
        cluster.wait_for_leader(3, timeout=90)
        children.wait_for(3)
        if change == "lower-joins":
            successor = cluster.add(2, [seven])
        elif change == "step-down":
            client.request(three.endpoint, StepDownRequest(30.0), 5.0)
            successor = five
        else:
            client.request(three.endpoint, SetIdRequest(9), 5.0)
            successor = five
        children.wait_for(successor.member_id, timeout=60)
        children.watch(0.5)
        assert children.most == 1
        _tokens_grow(children)
        gaps = children.gaps()
        assert gaps and gaps[0] > 0
        # The gate is what kept them apart if the successor read itself the stable leader before the old
        # command ended (logged before its release is made, so its claim was still believed then); under load
        # the successor may get there only after the release, with nothing left to wait for.
        records = successor.log_records()
        ready = [r["ts"] for r in records if r["event"] == "leader-changed"
                 and r["leader"] == successor.member_id and r["state"] == "stable"]
        ended = [r["ts"] for r in three.log_records() if r["event"] == "job-ended"]
        assert ready and ended
        if min(ready) < min(ended):
            assert any(r["event"] == "claim-waiting" for r in records), "the successor never waited for the old command"
    print(change, "live commands over time (s, owners):", children.timeline, "gaps", gaps)


def test_a_killed_supervisor_takes_its_command_with_it_and_the_leader_starts_another(tmp_path: Path) -> None:
    pids = tmp_path / "pids"
    pids.mkdir()
    children = Children(pids)
    with LocalCluster(tmp_path, run_settings(pids)) as cluster:
        three, _, _ = line(cluster, [3, 5, 7])
        cluster.wait_for_leader(3, timeout=90)
        first = children.wait_for(3)
        supervisor = _supervisor_of(three)
        import os

        os.kill(supervisor, signal.SIGKILL)
        wait_until(lambda: not alive(first), timeout=10, what="the command to die with its supervisor")
        second = children.wait_for(3, timeout=30)
        assert second != first and children.most == 1
        assert any(r["event"] == "job-ended" and "supervisor-lost" in r.get("reason", "")
                   for r in three.log_records())


def test_a_store_fenced_by_the_token_never_goes_back_through_stalls_and_handovers(tmp_path: Path) -> None:
    """The way a user fences: every command writes to one SQLite database through a compare-and-set on
    its generation. Through a stall of the leader's member, its resume, a slow handover to a lower
    joiner and a kill -9, the store accepts only growing generations and never has to refuse one:
    no command ever wrote after a newer leader's had."""
    pids = tmp_path / "pids"
    pids.mkdir()
    database = tmp_path / "store.sqlite"
    fenced_store(database)
    children = Children(pids)
    settings = run_settings(pids, FENCED_WRITER, str(database))
    def written_by(member_id: int) -> None:
        """Until the store's latest write is ``member_id``'s command's (counting live commands meanwhile)."""
        def last() -> bool:
            children.live()
            with sqlite3.connect(database, timeout=30) as store:
                row = store.execute("SELECT member FROM writes ORDER BY row DESC LIMIT 1").fetchone()
            return row is not None and row[0] == member_id
        wait_until(last, timeout=60, interval=0.01, what=f"a write by member {member_id}'s command")

    with LocalCluster(tmp_path, settings) as cluster:
        three, five, seven = line(cluster, [3, 5, 7])
        cluster.wait_for_leader(3, timeout=90)
        children.wait_for(3)
        written_by(3)
        assert three.process is not None
        three.process.send_signal(signal.SIGSTOP)
        try:
            children.wait_for(5, timeout=30)
            written_by(5)
        finally:
            three.process.send_signal(signal.SIGCONT)
        children.wait_for(3, timeout=30)
        written_by(3)
        cluster.add(2, [seven])
        children.wait_for(2, timeout=60)
        written_by(2)
        cluster.members[-1].signal(signal.SIGKILL)
        children.wait_for(3, timeout=60)
        written_by(3)
    with sqlite3.connect(database) as store:
        writes = store.execute("SELECT generation, member FROM writes ORDER BY row").fetchall()
        refused = store.execute("SELECT generation, member FROM refused").fetchall()
    generations = [g for g, _ in writes]
    assert generations == sorted(generations), "the store went back"
    assert not refused, f"a command wrote after a newer leader's: {refused[:5]}"
    leaders = [member for member, _ in itertools.groupby(member for _, member in writes)]  # runs of writes
    assert leaders == [3, 5, 3, 2, 3] and len(set(generations)) == 5, (leaders, sorted(set(generations)))
    _tokens_grow(children)
