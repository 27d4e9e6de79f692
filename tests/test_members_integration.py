"""Real member processes talking ZeroMQ on 127.0.0.1, driven and queried through the real CLI."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from leader_elect.core.protocol import TAG, StatusRequest
from leader_elect.node import client
from leader_elect.ops.local import LocalCluster, WatchProcess, send_and_count, wait_steady, wait_until, watching

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


IDS = [3, 6, 4, 8, 5]  # around a ring of five: multi-hop, leader 3


def cli(*args: str, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "leader_elect", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_five_members_elect_the_minimum_and_exactly_one_claims(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        result = cli("leader", "--connect", members[1].endpoint, "--json")
        assert result.returncode == 0, result.stderr
        view = json.loads(result.stdout)
        assert {"member", "leader", "state", "estimate", "is_leader"} <= set(view)
        assert view["member"] == 6 and view["leader"] == 3 and view["state"] == "stable" and not view["is_leader"]
        leader_view = json.loads(cli("leader", "--connect", members[0].endpoint, "--json").stdout)
        assert leader_view["is_leader"] and leader_view["estimate"] == 3.0
        status = json.loads(cli("status", "--connect", members[2].endpoint, "--json").stdout)
        assert sorted(n["id"] for n in status["neighbours"]) == [6, 8]
        assert status["counters"]["messages_in"] > 0 and status["counters"]["rejects_total"] == 0
        assert all(n["age_ms"] >= 0 for n in status["neighbours"])


def test_kill_9_of_the_leader_elects_the_next_minimum(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        members[0].signal(signal.SIGKILL)
        cluster.wait_for_leader(4)
        neighbours = client.request(members[1].endpoint, StatusRequest()).data["neighbours"]
        assert members[0].endpoint not in [n["endpoint"] for n in neighbours]


def test_a_joiner_with_a_lower_id_takes_over_and_a_restart_rejoins(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        joiner = cluster.add(2, [members[3]])
        cluster.wait_for_leader(2)
        recorded = tmp_path / "run" / f"m{joiner.port}.0000.mcap"

        def flushed_an_estimate() -> bool:
            """Its file (still being written) holds an ESTIMATE it sent: a first flush alone may come before
            its quiet join ended, when a loaded machine stretches the join (two busy cores did)."""
            from leader_elect.record.reader import read_file

            return recorded.exists() and any(e.topic == "/sent" and e.data["type"] == "ESTIMATE"
                                             for e in read_file(recorded).entries)

        wait_until(flushed_an_estimate, timeout=60, what="a flush with its estimates")
        joiner.signal(signal.SIGKILL)
        cluster.wait_for_leader(3)
        joiner.start()  # same ID, same endpoint, same peer: it rejoins and leads again
        cluster.wait_for_leader(2)
        joiner.signal(signal.SIGTERM)  # its recording closed, not cut
    # Its new process's ticks on the wire go on above its old one's (MemberConfig.tick_epoch), so what
    # it says now is not taken for older than what it said before.
    from leader_elect.record.reader import read_file

    ticks: dict[str, list[int]] = {}
    process = ""
    for file in sorted((tmp_path / "run").glob(f"m{joiner.port}.*.mcap")):
        for entry in read_file(file).entries:
            if entry.topic == "/config":
                process = entry.data["process"]
            elif entry.topic == "/sent" and entry.data["type"] == "ESTIMATE":
                body = entry.data["body"]
                ticks.setdefault(process, []).append((json.loads(body) if isinstance(body, str) else body)["tick"])
    assert len(ticks) == 2, list(ticks)
    first, second = ticks.values()
    assert min(second) > max(first)


def test_set_id_up_and_down_moves_the_leadership(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        result = cli("set-id", "--connect", members[0].endpoint, "9")
        assert result.returncode == 0, result.stderr
        cluster.wait_for_leader(4)
        assert cli("set-id", "--connect", members[3].endpoint, "1").returncode == 0
        cluster.wait_for_leader(1)
        refused = cli("set-id", "--connect", members[3].endpoint, "0")
        assert refused.returncode == 2 and "integer >= 1" in refused.stderr


def test_graceful_leave_sends_bye_and_exits_0(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        assert members[0].signal(signal.SIGTERM) == 0
        # BYE: the neighbours drop it at once, long before the staleness timeout would.
        wait_until(lambda: all(members[0].endpoint not in [n["endpoint"] for n in
                                                            client.request(m.endpoint, StatusRequest()).data[
                                                                "neighbours"]] for m in (members[1], members[4])),
                   timeout=5, what="neighbours to drop the leaver")
        cluster.wait_for_leader(4)
        log = (tmp_path / f"member-{members[0].port}.log").read_text()
        assert "leaving: BYE to 2 neighbour(s)" in log
        # Dropped because of the BYE, not because the leaver went silent.
        for neighbour in (members[1], members[4]):
            lines = [line for line in (tmp_path / f"member-{neighbour.port}.log").read_text().splitlines()
                     if members[0].endpoint in line and "neighbour-" in line]
            assert any("neighbour-left" in line for line in lines), lines
            assert not any("neighbour-expired" in line for line in lines), lines


def test_a_member_stopped_for_longer_than_staleness_rests_again_soon_after_it_resumes(tmp_path: Path) -> None:
    """SIGSTOP for 1 s: its neighbour drops it and sends it nothing until it hears from it again. The gap in
    the neighbour's ticks that the resumed member then sees is not lost messages (which would keep it awake
    for REST_AFTER_LOSS_TICKS, 60 s, and, under load, more of the same): the neighbour greets it anew first."""
    with LocalCluster(tmp_path) as cluster:
        first = cluster.add(3)
        second = cluster.add(6, [first])
        cluster.wait_for_leader(3)
        wait_until(lambda: first.status()["pace_ticks"] > 1 and second.status()["pace_ticks"] > 1, timeout=120,
                   what="both members at rest")
        second.process.send_signal(signal.SIGSTOP)
        try:
            wait_until(lambda: not first.status()["neighbours"], timeout=60, what="the stopped member dropped")
        finally:
            second.process.send_signal(signal.SIGCONT)
        wait_until(lambda: len(first.status()["neighbours"]) == 1, timeout=60, what="the member heard again")
        wait_until(lambda: first.status()["pace_ticks"] > 1 and second.status()["pace_ticks"] > 1, timeout=45,
                   what="both at rest again, well before REST_AFTER_LOSS_TICKS")
        assert second.status()["lost_messages_ticks_left"] == 0 and first.status()["lost_messages_ticks_left"] == 0


def test_a_member_whose_ticks_ran_late_is_overloaded_for_a_while_and_then_not(tmp_path: Path) -> None:
    """A tick that ran late (here: the process stopped, as a CPU it waits for would hold it) makes the daemon
    overloaded for OVERLOAD_HOLD_S (its elections only following moving estimates run at their rest meanwhile:
    Elections.overloaded); status says so and counts the rounds; then it is not."""
    with LocalCluster(tmp_path) as cluster:
        first = cluster.add(3)
        second = cluster.add(6, [first])
        cluster.wait_for_leader(3)
        assert second.status()["counters"]["overloaded_rounds"] == 0
        second.process.send_signal(signal.SIGSTOP)
        try:
            wait_until(lambda: all(n["age_ticks"] >= 10 for n in first.status()["neighbours"]), timeout=60,
                       what="the stopped member silent for 10 ticks")  # its next tick is at least that late
        finally:
            second.process.send_signal(signal.SIGCONT)
        wait_until(lambda: second.status()["counters"]["overloaded_rounds"] > 0, timeout=60,
                   what="rounds run while overloaded")
        wait_until(lambda: not second.status()["overloaded"], timeout=60, what="no longer overloaded")


def test_a_killed_member_is_dropped_by_its_lost_links_and_the_run_replays(tmp_path: Path) -> None:
    """kill -9 closes the process's sockets: its neighbours' DEALERs see the link close and drop it at
    once (neighbour-lost), not after the staleness timeout, and, resting, run their next round one tick
    after their last instead of a rest after it; the input is recorded and replays."""
    from leader_elect.core.inputs import elapsed_of
    from leader_elect.record.reader import inputs, read_file
    from leader_elect.record.replay import replay

    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        neighbours = (members[1], members[4])
        wait_until(lambda: all(m.status()["pace_ticks"] > 1 for m in neighbours), timeout=120, what="rest")
        members[0].signal(signal.SIGKILL)
        cluster.wait_for_leader(4)
        for neighbour in neighbours:
            lines = [line for line in (tmp_path / f"member-{neighbour.port}.log").read_text().splitlines()
                     if members[0].endpoint in line and "neighbour-" in line]
            assert any("neighbour-lost" in line for line in lines), lines
            assert not any("neighbour-expired" in line for line in lines), lines
            neighbour.signal(signal.SIGTERM)  # its recording closed, not cut before the lost link reached disk
    for neighbour in neighbours:
        recorded = [item for file in sorted((tmp_path / "run").glob(f"m{neighbour.port}.*.mcap"))
                    for entry in read_file(file).entries if entry.topic == "/input" for item in inputs(entry.data)]
        lost = next(i for i, item in enumerate(recorded) if item["kind"] == "link-lost")
        woken = next(item for item in recorded[lost:] if item["kind"] == "tick")
        assert elapsed_of(woken) == 1, woken
    result = replay(tmp_path / "run")
    assert result["match"], result


def test_garbage_is_counted_and_changes_nothing(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        target = members[2]
        wait_steady(target)
        rng = random.Random(7)
        garbage = [
            [b"hello"], [TAG, b"ESTIMATE"], [b"LE/0", b"ESTIMATE", b"{}"], [TAG, b"NOPE", b"{}"],
            [TAG, b"ESTIMATE", b"not json"], [TAG, b"ESTIMATE", b'{"id": 1, "endpoint": "tcp://x:1", "tick": 1,'
                                                                 b' "x": NaN}'],
            [TAG, b"ESTIMATE", b'{"id": 0, "endpoint": "tcp://x:1", "tick": 1, "x": 1.0}'],
            [TAG, b"ESTIMATE", b'{"id": 1, "endpoint": "tcp://x:1", "tick": 1, "x": 1.0, "extra": 1}'],
            [TAG, b"HELLO", b'{"id": 1.5, "endpoint": "tcp://x:1", "reply": true}'],
            [TAG, b"BYE", b"[1, 2]"], [TAG, b"ESTIMATE", b"\xff\xfe"], [TAG, b"ESTIMATE", b"{" * 5000],
        ]
        garbage += [[bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 40)))
                     for _ in range(rng.randint(1, 4))] for _ in range(200)]
        before, after = send_and_count(target, garbage)
        expected = before["counters"]["rejects_total"] + len(garbage)
        assert after["counters"]["rejects_total"] == expected
        assert sorted(n["id"] for n in after["neighbours"]) == sorted(n["id"] for n in before["neighbours"])
        assert after["leader"] == 3 and after["state"] == "stable"
        assert abs(after["estimate"] - before["estimate"]) < 1e-9


def test_unreachable_member_is_a_clear_error_with_exit_1(tmp_path: Path) -> None:
    from leader_elect.ops.ports import free_port

    result = cli("leader", "--connect", f"tcp://127.0.0.1:{free_port()}", "--timeout", "0.5")
    assert result.returncode == 1
    assert result.stderr.startswith("error: no reply from") and "Traceback" not in result.stderr


def test_bad_ids_are_refused_at_start(tmp_path: Path) -> None:
    from leader_elect.ops.ports import free_port

    for bad in ("0", "-3", "2.5", "abc"):
        result = cli("member", "--id", bad, "--bind", f"tcp://127.0.0.1:{free_port()}")
        assert result.returncode == 2 and "integer >= 1" in result.stderr, (bad, result.stderr)


def changes_until(watcher: WatchProcess, leader: int, timeout: float = 90.0) -> list[dict]:
    """Records from a watcher up to the first that names ``leader`` as stable (fails at the deadline)."""
    seen: list[dict] = []
    deadline = time.monotonic() + timeout
    while not seen or not (seen[-1]["leader"] == leader and seen[-1]["state"] == "stable"):
        record = watcher.next_record(max(0.1, deadline - time.monotonic()))
        assert record is not None, f"watch exited early after {seen}"
        seen.append(record)
    return seen


def test_watch_streams_each_leader_change_until_its_count(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        with watching(members[2].endpoint) as watcher:
            assert cli("set-id", "--connect", members[0].endpoint, "9").returncode == 0
            changes = changes_until(watcher, 4)
            assert all(c["kind"] == "leader-changed" and c["member"] == 4 for c in changes)
            assert changes[0]["old_leader"] == 3 and changes[-1]["is_leader"]
            assert all(a["leader"] == b["old_leader"] for a, b in zip(changes, changes[1:], strict=False))
        # --count N: the watcher exits 0 by itself after N changes. The first change starts from what
        # the subscription showed (not necessarily 4: a readout may step back to electing meanwhile).
        with watching(members[2].endpoint, "--count", "1") as watcher:
            assert cli("set-id", "--connect", members[0].endpoint, "2").returncode == 0
            record = watcher.next_record()
            assert watcher.subscribed is not None and record is not None and record["kind"] == "leader-changed"
            assert record["old_leader"] == watcher.subscribed["leader"]
            assert watcher.next_record() is None and watcher.process.wait(timeout=30) == 0


def test_watch_goes_on_through_a_restart_of_the_member_it_watches(tmp_path: Path) -> None:
    """The client dials again when its connection breaks (as a ZeroMQ DEALER would) and subscribes anew, so
    the changes after the watched member's restart still reach the watcher."""
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3)
        watched = members[2]  # ID 4
        with watching(watched.endpoint) as watcher:
            watched.signal(signal.SIGKILL)
            watched.start()
            cluster.wait_for_leader(3)
            wait_until(lambda: watched.status()["watchers"] >= 1, timeout=60, what="the watcher to subscribe again")
            assert cli("set-id", "--connect", members[0].endpoint, "9").returncode == 0
            changes = changes_until(watcher, 4)
            assert changes[-1]["member"] == 4 and changes[-1]["is_leader"]


def test_a_restarted_member_joins_quietly_from_what_it_hears(tmp_path: Path) -> None:
    """Its first estimate on the wire is the cluster's level, not its own ID.

    Were it to start at its ID, even its first law step (pulled by at most kappa towards its
    neighbours) would put some 90 on the wire, lifting its neighbours by tens of IDs.
    """
    from leader_elect.record.reader import member_files, read_file

    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring([3, 600, 4, 900, 5])
        cluster.wait_for_leader(3)
        highest = members[3]
        highest.signal(signal.SIGKILL)
        cluster.wait_for_leader(3)
        highest.start()
        cluster.wait_for_leader(3)
        assert highest.status()["joining"] is False
        highest.signal(signal.SIGTERM)
    newest = member_files(tmp_path / "run")[f"m{highest.port}"][-1]
    sent = [e.data["body"]["x"] for e in read_file(newest).topic("/sent") if e.data["type"] == "ESTIMATE"]
    assert sent and sent[0] < 4.0, sent[:3]  # the cluster sits just above 3


def test_status_says_when_a_member_is_still_joining(tmp_path: Path) -> None:
    from leader_elect.ops.ports import free_port

    with LocalCluster(tmp_path) as cluster:
        waiting = cluster.add(5, start=False, extra={"listen_ticks": 10**6})
        waiting.peers.append(f"tcp://127.0.0.1:{free_port()}")  # a seed that never answers: nothing to hear
        waiting.start()
        wait_until(lambda: waiting.status()["tick"] > 50, timeout=60, what="50 ticks")
        shown = cli("status", "--connect", waiting.endpoint)
        assert shown.returncode == 0 and "joining quietly" in shown.stdout, shown.stdout
        assert waiting.status()["joining"] is True and waiting.view()["state"] == "electing"


def test_a_session_keeps_its_connection_and_a_missed_reply_never_answers_the_next_request(tmp_path: Path) -> None:
    """``client.Session`` asks on one connection; a request that timed out (the member stopped) closes it, so
    the late reply cannot pass for the next request's; a restart of the member is dialled again."""
    from leader_elect.core.protocol import LeaderRequest

    with LocalCluster(tmp_path) as cluster:
        first = cluster.add(3)
        cluster.add(6, [first])
        cluster.wait_for_leader(3)
        session = client.Session(first.endpoint)
        try:
            assert session.request(LeaderRequest(), 5.0).data["leader"] == 3
            kept = session._link
            assert session.request(StatusRequest(), 5.0).data["member"] == 3 and session._link is kept
            first.process.send_signal(signal.SIGSTOP)
            try:
                with pytest.raises(client.Unreachable):
                    session.request(LeaderRequest(), 0.3)
                assert session._link is None
            finally:
                first.process.send_signal(signal.SIGCONT)
            assert "neighbours" in session.request(StatusRequest(), 5.0).data  # STATUS?'s reply, not the late one
            first.signal(signal.SIGKILL)
            first.start()
            wait_until(lambda: _answers(session), timeout=60, what="the session to dial the restarted member")
        finally:
            session.close()


def test_a_session_left_idle_until_the_member_hung_up_dials_again_before_its_next_request(tmp_path: Path) -> None:
    """A kept connection that nobody uses answers no heartbeat PING, so the member closes it after its heartbeat
    timeout. The next request must not fail for it: the session finds the connection closed before it sends,
    and dials again (a monitor that asks every few seconds got no answer to every request, each after a wait)."""
    from leader_elect.core.protocol import LeaderRequest

    with LocalCluster(tmp_path) as cluster:
        member = cluster.add(3)
        cluster.wait_for_leader(3)
        session = client.Session(member.endpoint)
        try:
            assert session.request(LeaderRequest(), 5.0).data["leader"] == 3
            kept = session._link
            wait_until(lambda: _hung_up(kept), timeout=60, what="the member to close the idle connection")
            assert session.request(LeaderRequest(), 5.0).data["leader"] == 3
            assert session._link is not kept
        finally:
            session.close()


def _hung_up(link: object) -> bool:
    """The member closed this connection: its TCP state is CLOSE_WAIT (Linux's TCP_INFO, first byte), read
    without taking anything from the socket (reading would answer the PINGs, which keeps it open)."""
    import socket as sockets

    connection = link.send.__self__  # type: ignore[attr-defined] # the plain ZMTP link's Connection
    return connection._socket.getsockopt(sockets.IPPROTO_TCP, sockets.TCP_INFO, 8)[0] == 8  # TCP_CLOSE_WAIT


def _answers(session: client.Session) -> bool:
    from leader_elect.core.protocol import LeaderRequest

    try:
        return session.request(LeaderRequest(), 1.0).data["member"] == 3
    except client.Unreachable:
        return False
