"""``--expect``: growing and shrinking a cluster by one member with a rolling change of the config
(docs/SAFETY.md, "Changing N"), real `run` members on 127.0.0.1 whose commands are counted from their pid
files every few milliseconds throughout: never two commands, at every step of the change."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from leader_elect.ops.commands import CHILD, Children
from leader_elect.ops.local import LocalCluster, LocalMember, wait_until

pytestmark = pytest.mark.processes  # real member processes

DEADLINE_S = 60.0


def quorum_of(member: LocalMember) -> dict | None:
    view = member.view_or_none()
    return None if view is None else {**view["quorum"], "leader": view["leader"], "is_leader": view["is_leader"]}


class Sampler:
    """``Children`` counted every few milliseconds in a thread of its own, while the block runs."""

    def __init__(self, pids: Path) -> None:
        self.children = Children(pids, strict=False)  # a sample of two is kept for the assertion at the end
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self) -> None:
        while not self._done.is_set():
            self.children.live()
            time.sleep(0.004)

    def __enter__(self) -> Children:
        self._thread.start()
        return self.children

    def __exit__(self, *_: object) -> None:
        self._done.set()
        self._thread.join(5)


def restart_with(members: list[LocalMember], member: LocalMember, expect: int) -> None:
    """A rolling step: ``member`` stopped (SIGTERM), then started again with ``expect`` and every other live
    member as a seed, and back up."""
    member.settings = {**member.settings, "expect": expect}
    member.signal(signal.SIGTERM)
    member.peers = [m.endpoint for m in members if m is not member]
    member.start()
    wait_until(lambda: (quorum_of(member) or {}).get("expect") == expect, DEADLINE_S,
               what=f"member {member.member_id} back with expect {expect}")


def settled_on_one_expect(members: list[LocalMember], expect: int, children: Children) -> None:
    """Every member counts all of them, 1 leads and runs the one command, and nothing more is refused."""
    wait_until(lambda: all((q := quorum_of(m)) is not None and q["members"] == len(members) and
                           q["expect"] == expect and q["reason"] is None for m in members), DEADLINE_S,
               what=f"all {len(members)} counting {len(members)} of {expect}")
    wait_until(lambda: all((v := m.view_or_none()) is not None and v["state"] == "stable" and v["leader"] == 1
                           for m in members), DEADLINE_S, what="all on 1")
    children.wait_for(1, DEADLINE_S)
    refused = [m.status()["membership"]["refused"] for m in members]
    tick = members[0].status()["tick"]  # a settled cluster of one expect refuses nothing more:
    wait_until(lambda: members[0].status()["tick"] > tick + 50, DEADLINE_S, what="50 more ticks")
    assert [m.status()["membership"]["refused"] for m in members] == refused


@contextlib.contextmanager
def a_change(tmp_path: Path, ids: tuple[int, ...], expect: int) \
        -> Iterator[tuple[LocalCluster, list[LocalMember], Children]]:
    """`run` members ``ids`` on a full mesh with ``expect``, 1 leading and running the one command, their commands
    counted throughout; after the block (the change), never two were alive at once."""
    pids = tmp_path / "pids"
    pids.mkdir()
    with LocalCluster(tmp_path) as cluster, Sampler(pids) as children:
        cluster.settings.update({"__run__": [sys.executable, "-c", CHILD, str(pids)], "__grace_s__": 2.0,
                                 "__no_record__": True, "expect": expect})
        members: list[LocalMember] = []
        for member_id in ids:
            members.append(cluster.add(member_id, members))
        children.wait_for(1, DEADLINE_S)
        yield cluster, members, children
        settled_on_one_expect(members, members[0].settings["expect"], children)
    children.live()
    assert children.most == 1, f"two commands at once: {children.timeline}"
    print(f"commands over the change: {children.timeline}")


def commands_of(children: Children) -> list[int]:
    return sorted(member for _, member in children.live())


def still_leads(leader: LocalMember, children: Children) -> None:
    """``leader`` kept its majority: it never released its claim (a member that finds itself in a minority
    does), and it runs the one command. Not an instant's sample of the commands: a member starved past its
    100 ms lease on a loaded machine has its command killed and started again under the same claim (seen in
    CI), which is the lease doing its work, not a lost majority."""
    wait_until(lambda: commands_of(children) == [leader.member_id], DEADLINE_S,
               what=f"{leader.member_id} running the one command")
    log = (leader.workdir / f"member-{leader.port}.log").read_text()
    assert "claim-released" not in log, log[-2000:]


def test_growing_from_three_to_four_one_member_at_a_time_never_runs_two_commands(tmp_path: Path) -> None:
    with a_change(tmp_path, (1, 2, 3), 3) as (cluster, members, children):
        # The new member first, with the new N: it counts only members of its own expect (itself).
        members.append(cluster.add(4, members, extra={"expect": 4}))
        wait_until(lambda: (quorum_of(members[3]) or {}).get("reason") == "minority: 1 of 4", DEADLINE_S,
                   what="the new member to count itself alone")
        still_leads(members[0], children)  # the old three still hold their majority
        for member in members[:3]:  # then each old member in turn, with the new N
            restart_with(members, member, 4)


def test_shrinking_from_four_to_three_one_member_at_a_time_never_runs_two_commands(tmp_path: Path) -> None:
    with a_change(tmp_path, (1, 2, 3, 4), 4) as (_, members, children):
        # The member that goes stops first: the other three are still a majority of four.
        gone = members.pop()
        gone.signal(signal.SIGTERM)
        wait_until(lambda: all((quorum_of(m) or {}).get("members") == 3 for m in members), DEADLINE_S,
                   what="three counting three of four")
        still_leads(members[0], children)
        for member in (members[1], members[2], members[0]):  # then the others, with the new N (the leader last)
            restart_with(members, member, 3)
