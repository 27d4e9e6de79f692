"""`leader-elect run`: exactly one command runs across a cluster, through failures and changes.

Five real `run` members in a full mesh; each command is a small Python process that writes a pid file while
it lives. The test counts live commands from those files, every few milliseconds, through a
kill -9 of the leader, a lower joiner, an ID change and a graceful leave.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from leader_elect.core.protocol import SetIdRequest
from leader_elect.node import client
from leader_elect.ops.local import LocalCluster, LocalMember

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes

CHILD = r"""
import os, signal, sys, time
path = os.path.join(sys.argv[1], f"{os.getpid()}-{os.environ['LEADER_ELECT_MEMBER']}.pid")
open(path, "w").close()
def stop(*_):
    os.unlink(path)
    sys.exit(0)
signal.signal(signal.SIGTERM, stop)
while True:
    time.sleep(1)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


class Children:
    """Live commands, from their pid files (a file whose process is gone does not count)."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.most = 0
        self.timeline: list[tuple[float, list[int]]] = []
        self.started = time.monotonic()

    def live(self) -> list[tuple[int, int]]:
        result = []
        for path in self.directory.glob("*.pid"):
            pid, member = (int(part) for part in path.stem.split("-"))
            if _alive(pid):
                result.append((pid, member))
        owners = sorted(member for _, member in result)
        if not self.timeline or self.timeline[-1][1] != owners:
            self.timeline.append((round(time.monotonic() - self.started, 2), owners))
        self.most = max(self.most, len(result))
        return result

    def wait_for(self, member_id: int, timeout: float = 90.0) -> None:
        """Until exactly one command runs, and it is ``member_id``'s; never two meanwhile."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            live = self.live()
            assert len(live) <= 1, f"two commands at once: {live} ({self.timeline})"
            if [member for _, member in live] == [member_id]:
                return
            time.sleep(0.005)
        raise AssertionError(f"no single command of member {member_id} within {timeout} s: {self.timeline}")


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
        assert not _alive(three_child)
        joiner = cluster.add(2, [members[1], members[3]])
        children.wait_for(2)
        client.request(joiner.endpoint, SetIdRequest(9), 5.0)
        children.wait_for(4)
        four = members[2]
        assert four.signal(signal.SIGTERM) == 0  # graceful: BYE, and the command gets SIGTERM
        children.wait_for(5)
        assert children.most == 1
        log = (tmp_path / f"member-{four.port}.log").read_text()
        assert "started" in log and "SIGTERM to command" in log and "ended (exit 0, stopped)" in log
    print("live commands over time (s, owners):", children.timeline)
