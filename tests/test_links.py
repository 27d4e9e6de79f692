"""Links that cannot be stolen or lost: forged routing identities, reconnects, a loaded machine.

Real member processes on 127.0.0.1, three on a line 3 - 5 - 8 without keys (with keys the
forgery is refused outright: tests/test_security.py). A neighbour is whoever its messages
say it is, and routing identities are ZeroMQ's own, one per connection, so nothing a
sender does with identities touches another member's connection (docs/PROTOCOL.md, "Links").
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zmq

from leader_elect.core.protocol import MAX_ID, Estimate, encode
from leader_elect.ops.local import LocalCluster, LocalMember, wait_until

#: The promise under test: after the forger stops, one stable leader everywhere within 2 s,
#: counted in the members' own ticks (10 ms each), so that a slow test process does not count.
pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


HEAL_TICKS = 200


def _line(cluster: LocalCluster) -> tuple[LocalMember, LocalMember, LocalMember]:
    three = cluster.add(3)
    five = cluster.add(5, [three])
    eight = cluster.add(8, [five])
    cluster.wait_for_leader(3, timeout=90)
    return three, five, eight


def _forge(target: LocalMember, impersonated: LocalMember, tick: int, x: float) -> None:
    """One ESTIMATE from a DEALER whose routing identity and ``endpoint`` are another member's; then close."""
    socket = zmq.Context.instance().socket(zmq.DEALER)
    socket.setsockopt(zmq.IDENTITY, impersonated.endpoint.encode())
    socket.setsockopt(zmq.LINGER, 2000)  # deliver it, then go
    socket.connect(target.endpoint)
    try:
        socket.send_multipart(encode(Estimate(impersonated.member_id, impersonated.endpoint, tick, x)))
    finally:
        socket.close()


def _heals_within(cluster: LocalCluster, clock: LocalMember, leader: int) -> int:
    """Watch for 2 x HEAL_TICKS of ``clock``'s ticks from now; return the tick (from now) of the last
    view in which the live members did not all name ``leader`` as stable with one claiming it.

    A split takes a staleness time to show, so the watch is long enough to see one that
    would last, and the result says when the disagreement ended.
    """
    start = clock.view()["tick"]
    last_disagreement = 0
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        now = clock.view()["tick"] - start
        if cluster.agreed_leader() != leader:
            last_disagreement = now
        if now >= 2 * HEAL_TICKS:
            assert cluster.agreed_leader() == leader, f"still no single leader {leader} after {now} ticks"
            return last_disagreement
        time.sleep(0.02)
    raise AssertionError("the members' ticks did not advance")


def _no_rejects(members: list[LocalMember]) -> dict[int, dict]:
    return {m.member_id: r for m in members if (r := m.status()["counters"]["rejects"])}


def test_one_forged_estimate_does_not_split_the_cluster(tmp_path: Path) -> None:
    """The reported case: member 5's identity and endpoint, x = 3.001, sent to member 3."""
    with LocalCluster(tmp_path) as cluster:
        three, five, eight = _line(cluster)
        _forge(three, five, 1, 3.001)
        # The nastiest forgeries of the same kind: a tick from the far future (so the real
        # member 5 looks late for a while) with a low x, at both of member 5's neighbours.
        _forge(three, five, MAX_ID, 0.6)
        _forge(eight, five, MAX_ID, 0.6)
        took = _heals_within(cluster, three, 3)
        assert took <= HEAL_TICKS, f"{took} ticks to one stable leader after the forger stopped"
        # Linked for good: member 3 still hears member 5, and member 5 hears member 3.
        wait_until(lambda: {n["id"] for n in three.status()["neighbours"]} == {5}, timeout=30)
        assert {n["id"] for n in five.status()["neighbours"]} == {3, 8}
        assert _no_rejects([three, five, eight]) == {}


def test_members_that_start_together_join_each_neighbour_once(tmp_path: Path) -> None:
    """Listening members keep saying HELLO, so nobody expires a quiet joiner and joins it again."""
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring([4, 7, 5, 9])  # all start at once, all join quietly
        cluster.wait_for_leader(4, timeout=90)
        for member in members:
            lines = (tmp_path / f"member-{member.port}.log").read_text().splitlines()
            joined = [line for line in lines if "neighbour-joined" in line]
            assert len(joined) == 2 and not any("neighbour-expired" in line for line in lines), joined


@pytest.mark.parametrize("forgeries", [6, pytest.param(30, marks=pytest.mark.slow)])
def test_a_forger_every_second_leaves_one_leader_after_it_stops(tmp_path: Path, forgeries: int) -> None:
    with LocalCluster(tmp_path) as cluster:
        three, five, eight = _line(cluster)
        began = time.monotonic()
        sent = 0
        while sent < forgeries and time.monotonic() - began < 2.0 * forgeries:  # once a second
            _forge(three, five, MAX_ID if sent % 2 else 1, 0.6 if sent % 2 else 3.001)
            _forge(eight, five, MAX_ID, 0.6)
            sent += 1
            time.sleep(max(0.0, began + sent - time.monotonic()))
        took = _heals_within(cluster, three, 3)
        assert took <= HEAL_TICKS, f"{took} ticks to one stable leader after {sent} forgeries"
        wait_until(lambda: {n["id"] for n in three.status()["neighbours"]} == {5}, timeout=30)


def test_reconnects_refuse_no_genuine_message(tmp_path: Path) -> None:
    """A frozen member (SIGSTOP 2 s, SIGCONT: its peers' heartbeats time out and they redial) and a
    restart on the same endpoint: nothing genuine is refused and the line links up again."""
    with LocalCluster(tmp_path) as cluster:
        three, five, eight = _line(cluster)
        assert five.process is not None
        five.process.send_signal(signal.SIGSTOP)
        try:
            wait_until(lambda: {n["id"] for n in three.status()["neighbours"]} == set(), timeout=30,
                       what="member 3 to expire the frozen member 5")
            time.sleep(2.0)  # the freeze itself, the condition under test (heartbeats give up after 100 ms and 1.5 s)
        finally:
            five.process.send_signal(signal.SIGCONT)
        cluster.wait_for_leader(3, timeout=60)
        assert _no_rejects([three, five, eight]) == {}
        # Restart member 3 on the same endpoint: kill -9, start again.
        three.signal(signal.SIGKILL)
        three.start()
        cluster.wait_for_leader(3, timeout=60)
        assert _no_rejects([three, five, eight]) == {}


def test_a_stopped_neighbour_is_lost_by_the_heartbeats_before_it_goes_stale(tmp_path: Path) -> None:
    """SIGSTOP: no FIN, no RST, and nothing more from it. The DEALER's heartbeats give up on it after 0.4 of the
    failure detection (here 480 ms of 1.2 s, within 480 ms more), so its neighbour drops it as a lost link, not
    after the whole staleness; and once it resumes the two link up again."""
    with LocalCluster(tmp_path, {"detect_ms": 1200, "log_format": '"json"'}) as cluster:
        three = cluster.add(3)
        five = cluster.add(5, [three])
        cluster.wait_for_leader(3, timeout=90)
        assert five.process is not None
        before = len(three.log_records())
        five.process.send_signal(signal.SIGSTOP)
        try:
            wait_until(lambda: not three.status()["neighbours"], timeout=30, what="member 3 to drop member 5")
        finally:
            five.process.send_signal(signal.SIGCONT)
        drops = [r["event"] for r in three.log_records()[before:]
                 if r["event"] in ("neighbour-lost", "neighbour-expired")]  # since the stop
        assert drops[:1] == ["neighbour-lost"], drops
        cluster.wait_for_leader(3, timeout=60)


@pytest.mark.parametrize("seconds", [6.0, pytest.param(30.0, marks=pytest.mark.slow)])
def test_two_busy_cores_refuse_no_genuine_message(tmp_path: Path, seconds: float) -> None:
    hogs: list[subprocess.Popen] = []
    with LocalCluster(tmp_path) as cluster:
        members = list(_line(cluster))
        try:
            hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                assert _no_rejects(members) == {}
                time.sleep(1.0)
        finally:
            for hog in hogs:
                hog.kill()
                hog.wait(10)
        cluster.wait_for_leader(3, timeout=60)
        assert _no_rejects(members) == {}
