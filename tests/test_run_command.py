"""`leader-elect run`: exactly one command runs across a cluster, through failures and changes.

Five real `run` members in a full mesh; each command is a small Python process that writes a pid file while
it lives. The test counts live commands from those files, every few milliseconds, through a
kill -9 of the leader, a lower joiner, an ID change and a graceful leave.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest

from leader_elect.core.protocol import SetIdRequest
from leader_elect.node import client
from leader_elect.ops.commands import CHILD, Children, alive
from leader_elect.ops.local import LocalCluster, LocalMember

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes

def test_exactly_one_command_runs_through_kill_join_id_change_and_leave(tmp_path: Path) -> None:
    pids = tmp_path / "pids"
    pids.mkdir()
    settings = {"tick_ms": 10, "__run__": [sys.executable, "-c", CHILD, str(pids)], "__grace_s__": 2.0,
                "__no_record__": True}
    children = Children(pids)
    with LocalCluster(tmp_path, dict(settings)) as cluster:
        # A full mesh: no kill or leave below splits it (a split would rightly give each part a leader).
        members: list[LocalMember] = []
        for member_id in (3, 6, 4, 8, 5):
            members.append(cluster.add(member_id, list(members)))
        cluster.wait_for_leader(3, timeout=90)
        children.wait_for(3)
        three = members[0]
        three_child = children.live()[0][0]
        three.signal(signal.SIGKILL)  # the member dies: its command must die with it
        children.wait_for(4)
        assert not alive(three_child)
        joiner = cluster.add(2, [members[1], members[3]])
        children.wait_for(2)
        client.request(joiner.endpoint, SetIdRequest(9), 5.0)
        children.wait_for(4)
        four = members[2]
        code = four.signal(signal.SIGTERM)  # graceful: BYE, and the command gets SIGTERM
        children.wait_for(5)
        assert children.most == 1
        log = (tmp_path / f"member-{four.port}.log").read_text()
        assert "started" in log and "SIGTERM to command" in log
        ended = [line for line in log.splitlines() if ": command pid " in line and " ended (" in line]
        assert ended and ended[-1].endswith("ended (exit 0, stopped)"), ended  # the last one, on leaving
        # It exits 0, or 1 if one of its commands had to be killed (docs/OPERATIONS.md): a member starved
        # past its lease on a loaded machine lost a command that way, and says so.
        assert code == (1 if (", lease)" in log or ", grace)" in log) else 0), log
    print("live commands over time (s, owners):", children.timeline)
