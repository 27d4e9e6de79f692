"""``--expect``: real partitions of five `run` members, each on a host of its own (tests/netns_lab.py).

A full mesh of five members run with ``--expect 5``, each a `run` member whose command writes a pid file
while it lives (leader_elect/ops/commands.py), sampled every few milliseconds from the first leader to
the end: never two commands alive at once, whatever is cut. Each cut is an nftables drop, so that the
TCP connections hang as on a real network. Root only (skipped with the reason otherwise; CI requires it).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from netns_lab import Lab, require_lab

from leader_elect.ops.commands import CHILD, Children
from leader_elect.ops.local import FAST_SETTINGS, LocalMember, wait_until
from leader_elect.ops.processes import stop_all

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes

IDS = {1: 4, 2: 2, 3: 7, 4: 5, 5: 9}  # host -> member ID; 2 (host 2) leads the whole
EXPECT = len(IDS)
#: Generous: a partition is seen within the failure detection (0.25 s), the new majority's leader then
#: waits its quorum wait (about 0.6 s here); a loaded machine may take many times that.
DEADLINE_S = 60.0
#: How long a cut is held once the minority names none: past the isolation time (1 s here) and the
#: failure detection, so that a minority member that would lead itself alone had every chance to.
HOLD_S = 1.5


class Sampler(threading.Thread):
    """Counts the live commands every few milliseconds until stopped (``Children``, not strict: a sample of
    two is kept, with its timeline, for the assertion at the end rather than lost in this thread)."""

    def __init__(self, children: Children) -> None:
        super().__init__(daemon=True)
        self.children = children
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            self.children.live()
            time.sleep(0.004)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[tuple[Lab, dict[int, LocalMember], Children]]:
    require_lab()
    pids = tmp_path / "pids"
    pids.mkdir()
    children = Children(pids, strict=False)
    sampler = Sampler(children)
    with Lab(len(IDS)) as lab:
        members: dict[int, LocalMember] = {}
        try:
            for host, member_id in IDS.items():
                # isolation_ticks 100: a member cut off alone would lead itself after 1 s without --expect,
                # which the held cuts below (HOLD_S) outlast.
                settings = {**FAST_SETTINGS, "__launcher__": lab.launcher(host), "__no_record__": True,
                            "__grace_s__": 2.0, "expect": EXPECT, "isolation_ticks": 100,
                            "__run__": [sys.executable, "-c", CHILD, str(pids)]}
                peers = [members[other].endpoint for other in members]
                members[host] = LocalMember(member_id, 7300 + host, peers, tmp_path, settings,
                                            host=lab.address(host))
                members[host].start()
            sampler.start()
            yield lab, members, children
        finally:
            sampler.done.set()
            stop_all([m.process for m in members.values() if m.process is not None], graceful=False)
            if sampler.is_alive():
                sampler.join(5)


def views(lab: Lab, members: dict[int, LocalMember], hosts: list[int]) -> dict[int, dict | None]:
    return {host: lab.ask(host, members[host].endpoint) for host in hosts}


def leads(found: dict[int, dict | None], leader: int) -> bool:
    """Every member asked names ``leader`` as stable, and exactly one of them claims it."""
    return all(v is not None and v["state"] == "stable" and v["leader"] == leader for v in found.values()) and \
        sum(1 for v in found.values() if v is not None and v["is_leader"]) == 1


def names_none(found: dict[int, dict | None], counted: int) -> bool:
    """Every member asked names no leader, claims nothing, and says it is a minority of ``counted``."""
    return all(v is not None and v["state"] == "electing" and v["leader"] is None and not v["is_leader"] and
               v["quorum"]["reason"] == f"minority: {counted} of {EXPECT}" for v in found.values())


def wait_views(lab: Lab, members: dict[int, LocalMember], condition, what: str) -> float:  # noqa: ANN001
    """Poll every member until ``condition(views)``; the seconds it took."""
    began = time.monotonic()
    found: dict = {}
    while time.monotonic() - began < DEADLINE_S:
        found = views(lab, members, list(members))
        if condition(found):
            return time.monotonic() - began
        time.sleep(0.02)
    raise AssertionError(f"timed out after {DEADLINE_S:g} s waiting for {what}: {found}")


def commands_of(children: Children) -> list[int]:
    return sorted(member for _, member in children.live())


def cut_and_heal(lab: Lab, members: dict[int, LocalMember], children: Children, minority: list[int],
                 majority_leader: int) -> None:
    """Cut ``minority`` off the rest: only the rest leads (``majority_leader``, its minimum), the minority
    names no leader and runs no command; healed, the global minimum leads again."""
    majority = [h for h in IDS if h not in minority]
    lab.cut(minority, majority)
    cut_at = time.monotonic()
    took = wait_views(lab, members, lambda v: leads({h: v[h] for h in majority}, majority_leader) and
                      names_none({h: v[h] for h in minority}, len(minority)),
                      f"only the majority {majority} to lead, on {majority_leader}")
    wait_until(lambda: commands_of(children) == [majority_leader], DEADLINE_S, 0.01, f"{majority_leader}'s command")
    # The story of the commands since the cut, from the sampler's timeline: (seconds after the cut, owners).
    since = cut_at - children.started
    story = [(round(t - since, 2), owners) for t, owners in children.timeline if t >= since - 0.01]
    print(f"cut {minority} | {majority}: the majority on {majority_leader} and the minority naming none "
          f"{took:.2f} s after the cut; commands since the cut (s, whose): {story}")
    # Held cut: the minority keeps naming no leader (ZeroMQ queues, heartbeats time out meanwhile).
    deadline = time.monotonic() + HOLD_S
    while time.monotonic() < deadline:
        found = views(lab, members, minority)
        assert names_none(found, len(minority)), found
        time.sleep(0.05)
    lab.heal()
    took = wait_views(lab, members, lambda v: leads(v, 2), "the global minimum 2 everywhere after the heal")
    wait_until(lambda: commands_of(children) == [2], DEADLINE_S, 0.01, "2's command after the heal")
    print(f"healed: 2 leads everywhere {took:.2f} s after the heal")


@pytest.mark.parametrize("lossy_s", [4.0, pytest.param(30.0, marks=pytest.mark.slow)])
def test_only_a_majority_leads_through_cuts_of_two_and_one_and_a_lossy_link(cluster, lossy_s: float) -> None:  # noqa: ANN001
    lab, members, children = cluster
    wait_views(lab, members, lambda v: leads(v, 2), "the five to elect 2")
    wait_until(lambda: commands_of(children) == [2], DEADLINE_S, 0.01, "2's command")
    # 2 | 3 with the leader (2, host 2) on the two-side: it stops claiming, and the three elect 5.
    cut_and_heal(lab, members, children, [1, 2], 5)
    # 1 | 4: the leader's host alone.
    cut_and_heal(lab, members, children, [2], 4)
    # 2 | 3 with the leader on the three-side: the two name none, the leader keeps its claim.
    cut_and_heal(lab, members, children, [4, 5], 2)
    # A link losing 30% both ways, between the leader's host and another: still one leader, never two.
    lab.lose(2, 3, 30)
    lab.lose(3, 2, 30)
    samples, on_two = 0, 0
    deadline = time.monotonic() + lossy_s
    while time.monotonic() < deadline:
        found = views(lab, members, list(members))
        samples += 1
        on_two += leads(found, 2)
        stable = {v["leader"] for v in found.values() if v is not None and v["state"] == "stable"}
        assert stable <= {2}, found  # nobody names anyone else
        time.sleep(0.05)
    print(f"30% loss on one link: all five on 2 in {on_two} of {samples} samples")
    lab.heal()
    wait_views(lab, members, lambda v: leads(v, 2), "2 everywhere at the end")
    children.live()
    assert children.most == 1, f"two commands at once: {children.timeline}"
    statuses = [lab.ask(h, m.endpoint, "status") for h, m in members.items()]
    assert all(s is not None and s["membership"]["refused"] == 0 for s in statuses), statuses
