"""``--expect``: growing a cluster by one member with a rolling change of the config (docs/SAFETY.md,
"Changing N"), real `run` members on 127.0.0.1 whose commands are counted from their pid files every few
milliseconds throughout: never two commands, at every step of the change."""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from leader_elect.ops.commands import CHILD, Children
from leader_elect.ops.local import LocalCluster, LocalMember, wait_until

pytestmark = pytest.mark.processes  # real member processes

DEADLINE_S = 60.0


def quorum_of(member: LocalMember) -> dict | None:
    view = member.view_or_none()
    return None if view is None else {**view["quorum"], "leader": view["leader"], "is_leader": view["is_leader"]}


def test_growing_from_three_to_four_one_member_at_a_time_never_runs_two_commands(tmp_path: Path) -> None:
    pids = tmp_path / "pids"
    pids.mkdir()
    children = Children(pids, strict=False)
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            children.live()
            time.sleep(0.004)

    sampler = threading.Thread(target=sample, daemon=True)
    with LocalCluster(tmp_path) as cluster:
        cluster.settings.update({"__run__": [sys.executable, "-c", CHILD, str(pids)], "__grace_s__": 2.0,
                                 "__no_record__": True, "expect": 3})
        try:
            members: list[LocalMember] = []
            for member_id in (1, 2, 3):
                members.append(cluster.add(member_id, members))
            cluster.wait_for_leader(1, timeout=DEADLINE_S)
            sampler.start()
            children.wait_for(1, DEADLINE_S)
            # The new member first, with the new N: it counts only members of its own expect (itself).
            members.append(cluster.add(4, members, extra={"expect": 4}))
            wait_until(lambda: (quorum_of(members[3]) or {}).get("reason") == "minority: 1 of 4", DEADLINE_S,
                       what="the new member to count itself alone")
            assert [m for _, m in children.live()] == [1]  # the old three still hold their majority
            # Then each old member in turn, restarted with the new N.
            for index in range(3):
                member = members[index]
                member.settings = {**member.settings, "expect": 4}
                member.signal(signal.SIGTERM)
                member.peers = [m.endpoint for m in members if m is not member]
                member.start()
                wait_until(lambda m=member: (quorum_of(m) or {}).get("expect") == 4, DEADLINE_S,
                           what=f"member {member.member_id} back with expect 4")
            wait_until(lambda: all((q := quorum_of(m)) is not None and q["members"] == 4 and q["reason"] is None
                                   for m in members), DEADLINE_S, what="all four counting four")
            cluster.wait_for_leader(1, timeout=DEADLINE_S)
            children.wait_for(1, DEADLINE_S)
            refused = [m.status()["membership"]["refused"] for m in members]
            tick = members[0].status()["tick"]  # a settled cluster of one expect refuses nothing more:
            wait_until(lambda: members[0].status()["tick"] > tick + 50, DEADLINE_S, what="50 more ticks")
            assert [m.status()["membership"]["refused"] for m in members] == refused
        finally:
            done.set()
            if sampler.is_alive():
                sampler.join(5)
    children.live()
    assert children.most == 1, f"two commands at once: {children.timeline}"
    print(f"commands over the change: {children.timeline}")
