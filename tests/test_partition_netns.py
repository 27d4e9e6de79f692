"""Real partitions: members on hosts of their own (network namespaces, tests/netns_lab.py).

Four members on a line 3 - 6 | 4 - 8 across four hosts; the cut is between 6 and 4. An
nftables drop makes the TCP connections hang, as a real network does, rather than close
as a killed process's do. Root only (skipped with the reason otherwise; CI requires it).
"""

from __future__ import annotations

import sqlite3
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from netns_lab import Lab, require_lab

from leader_elect.ops.commands import FENCED_WRITER, Children, fenced_store
from leader_elect.ops.local import FAST_SETTINGS, LocalMember, wait_until
from leader_elect.ops.processes import stop_all

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


IDS = {1: 3, 2: 6, 3: 4, 4: 8}  # host -> member ID, linked 1 - 2 - 3 - 4
SIDES = ([1, 2], [3, 4])
#: Seconds within which the global minimum must hold everywhere after a heal. Measured on this
#: 2-core machine: 1.0-1.6 s quiet (connections re-dial within CONNECT_TIMEOUT + RECONNECT_IVL,
#: then a readout window); the deadline leaves room for a loaded machine.
HEAL_DEADLINE_S = 30.0


@pytest.fixture
def lab(tmp_path: Path) -> Iterator[tuple[Lab, dict[int, LocalMember]]]:
    require_lab()
    with Lab(len(IDS)) as built:
        members: dict[int, LocalMember] = {}
        try:
            for host, member_id in IDS.items():
                peers = [members[host - 1].endpoint] if host > 1 else []
                settings = {**FAST_SETTINGS, "__launcher__": built.launcher(host), "__no_record__": True}
                member = LocalMember(member_id, 7000 + host, peers, tmp_path, settings, host=built.address(host))
                member.start()
                members[host] = member
            yield built, members
        finally:
            stop_all([m.process for m in members.values() if m.process is not None], graceful=False)


def _views(lab: Lab, members: dict[int, LocalMember]) -> dict[int, dict | None]:
    return {host: lab.ask(host, m.endpoint) for host, m in members.items()}


def _agree(views: dict[int, dict | None], hosts: list[int], leader: int) -> bool:
    """Every member on ``hosts`` names ``leader`` as stable, and exactly one of them claims it."""
    chosen = [views[h] for h in hosts]
    return all(v is not None and v["state"] == "stable" and v["leader"] == leader for v in chosen) and \
        sum(1 for v in chosen if v is not None and v["is_leader"]) == 1


def _wait(lab: Lab, members: dict[int, LocalMember], condition, timeout: float, what: str,  # noqa: ANN001
          seen: list | None = None) -> float:
    """Poll the members' views until ``condition(views)``; return the seconds it took."""
    began = time.monotonic()
    views: dict = {}
    while time.monotonic() - began < timeout:
        views = _views(lab, members)
        if seen is not None:
            seen.append(views)
        if condition(views):
            return time.monotonic() - began
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}: {views}")


def _watch(lab: Lab, members: dict[int, LocalMember], seconds: float, seen: list) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        seen.append(_views(lab, members))
        time.sleep(0.1)


def _stable_leaders(seen: list[dict[int, dict | None]]) -> set[int]:
    return {v["leader"] for views in seen for v in views.values() if v is not None and v["state"] == "stable"}


def test_a_hanging_partition_elects_per_side_and_heals_to_the_global_minimum(lab) -> None:  # noqa: ANN001
    lab, members = lab
    _wait(lab, members, lambda v: _agree(v, [1, 2, 3, 4], 3), 90, "the line to elect 3")
    seen: list = []
    lab.cut(*SIDES)
    _wait(lab, members, lambda v: _agree(v, SIDES[0], 3) and _agree(v, SIDES[1], 4), 60,
          "each side to elect its own minimum", seen)
    # Stay cut long enough for ZeroMQ to queue estimates and for heartbeats to time out.
    _watch(lab, members, 5.0, seen)
    assert members[2].process is not None and members[2].process.poll() is None
    lab.heal()
    took = _wait(lab, members, lambda v: _agree(v, [1, 2, 3, 4], 3), HEAL_DEADLINE_S,
                 "the global minimum everywhere after healing", seen)
    print(f"healed: one leader 3 everywhere {took:.2f} s after the heal")
    # Late estimates delivered after the heal never made anyone name a value that is not a side's minimum.
    assert _stable_leaders(seen) <= {3, 4}, _stable_leaders(seen)
    statuses = [lab.ask(h, m.endpoint, "status") for h, m in members.items()]
    assert all(s is not None and s["counters"]["rejects_total"] == 0 for s in statuses)


def test_a_host_whose_link_goes_down_leads_itself_and_rejoins(lab) -> None:  # noqa: ANN001
    """The far end of the line, a seeded member, is cut off (cable down): it leads itself."""
    lab, members = lab
    _wait(lab, members, lambda v: _agree(v, [1, 2, 3, 4], 3), 90, "the line to elect 3")
    lab.link(4, up=False)
    _wait(lab, members, lambda v: _agree(v, [1, 2, 3], 3) and _agree(v, [4], 8), 60,
          "member 8 alone to lead itself and the rest to keep 3")
    lab.link(4, up=True)
    took = _wait(lab, members, lambda v: _agree(v, [1, 2, 3, 4], 3), HEAL_DEADLINE_S, "member 8 to rejoin")
    print(f"rejoined {took:.2f} s after the link came up")


@pytest.mark.parametrize("watch_s", [5.0, pytest.param(30.0, marks=pytest.mark.slow)])
def test_thirty_percent_loss_and_delay_on_one_link_still_elect_one_leader(tmp_path: Path, watch_s: float) -> None:
    require_lab()
    with Lab(3) as lab:
        members: dict[int, LocalMember] = {}
        try:
            for host, member_id in ((1, 5), (2, 3), (3, 9)):
                peers = [members[host - 1].endpoint] if host > 1 else []
                settings = {**FAST_SETTINGS, "__launcher__": lab.launcher(host), "__no_record__": True,
                            "delay_ms": 20}
                members[host] = LocalMember(member_id, 7100 + host, peers, tmp_path, settings,
                                            host=lab.address(host))
                members[host].start()
            lab.lose(2, 3, 30)  # 30 % of what 9 sends to 3 is lost
            lab.lose(3, 2, 30)  # and of what 3 sends to 9
            _wait(lab, members, lambda v: _agree(v, [1, 2, 3], 3), 90, "one leader 3 over the lossy link")
            seen: list = []
            _watch(lab, members, watch_s, seen)
            # Members 5 and 3 (a clean link) only ever name 3. Member 9, behind the lossy link, names 3,
            # or itself only if TCP's retransmission backoff silenced 3 for longer than isolation_ticks.
            assert _stable_leaders([{h: v[h] for h in (1, 2)} for v in seen]) == {3}
            assert _stable_leaders([{3: v[3]} for v in seen]) <= {3, 9}
            on_three = sum(1 for v in seen if v[3] is not None and v[3]["state"] == "stable" and v[3]["leader"] == 3)
            print(f"member 9 stable on 3 in {on_three} of {len(seen)} samples over the lossy link")
            _wait(lab, members, lambda v: _agree(v, [1, 2, 3], 3), 60, "one leader 3 again at the end")
        finally:
            stop_all([m.process for m in members.values() if m.process is not None], graceful=False)


def test_a_store_fenced_by_the_token_takes_one_side_at_a_time_across_a_partition(tmp_path: Path) -> None:
    """Every member a `run` member whose command writes to one SQLite database (reachable from both sides)
    through a compare-and-set on its generation. Cut, each side runs its leader's command, and the store
    takes the higher token (the side that claimed after the cut) and refuses the other's; healed, the
    global minimum yields its old claim (it heard a higher generation) and leads under a new one, which
    the store takes: it never accepted a lower token than one it had."""
    require_lab()
    pids = tmp_path / "pids"
    pids.mkdir()
    database = tmp_path / "store.sqlite"
    fenced_store(database)
    children = Children(pids, strict=False)  # one command per side while cut is the promise
    with Lab(len(IDS)) as built:
        members: dict[int, LocalMember] = {}
        try:
            for host, member_id in IDS.items():
                peers = [members[host - 1].endpoint] if host > 1 else []
                settings = {**FAST_SETTINGS, "__launcher__": built.launcher(host), "__no_record__": True,
                            "__grace_s__": 2.0,
                            "__run__": [sys.executable, "-c", FENCED_WRITER, str(database), str(pids)]}
                members[host] = LocalMember(member_id, 7200 + host, peers, tmp_path, settings,
                                            host=built.address(host))
                members[host].start()
            _wait(built, members, lambda v: _agree(v, [1, 2, 3, 4], 3), 90, "the line to elect 3")
            wait_until(lambda: [m for _, m in children.live()] == [3], 30, 0.01, "3's command")
            alone = _count(database, "writes", 3)
            wait_until(lambda: _count(database, "writes", 3) > alone, 30, 0.05, "3's command to write alone")
            story_from = _count(database, "writes", None) - 1  # a write of 3's: nobody else's command is alive
            refused_before = _count(database, "refused", None)
            built.cut(*SIDES)
            wait_until(lambda: sorted(m for _, m in children.live()) == [3, 4], 60, 0.01, "a command on each side")
            wait_until(lambda: _count(database, "refused", 3) > 0, 30, 0.05, "the store to refuse the lower token")
            before_heal = _highest_generation(database, None)
            built.heal()
            _wait(built, members, lambda v: _agree(v, [1, 2, 3, 4], 3), HEAL_DEADLINE_S, "3 everywhere again")
            wait_until(lambda: [m for _, m in children.live()] == [3], 30, 0.01, "only 3's command")
            # 3 yields its old claim and writes under a new token, above every one the store took before the heal.
            # (Counting anyone's writes here once let a starved 3's successor's writes pass for its own.)
            wait_until(lambda: _highest_generation(database, 3) > before_heal, 60, 0.05, "3 to write under a new token")
        finally:
            stop_all([m.process for m in members.values() if m.process is not None], graceful=False)
    with sqlite3.connect(database) as store:
        writes = store.execute("SELECT generation, member FROM writes ORDER BY row").fetchall()
        refused = store.execute("SELECT DISTINCT generation, member FROM refused WHERE rowid > ?",
                                (refused_before,)).fetchall()
    generations = [g for g, _ in writes]
    assert generations == sorted(generations), "the store went back"
    assert {member for _, member in refused} == {3}, refused  # only the side of the lower token was refused
    # The members start at once: before 3's news reaches the far end, the part already up may elect its own
    # minimum, which writes under its own token until 3 supersedes it. The story starts at 3's write once
    # its command was the only one.
    by_member = list(dict.fromkeys((member, g) for g, member in writes[story_from:]))
    # 3, then the other side's leader 4 while cut, then 3 again, each under a higher token. On a loaded machine a
    # member starved past the failure detection is taken for gone, and more handovers may come, each under a token
    # higher still.
    tokens = [g for _, g in by_member]
    assert [m for m, _ in by_member[:2]] == [3, 4] and 3 in [m for m, _ in by_member[2:]], by_member
    assert tokens == sorted(set(tokens)), by_member


def _highest_generation(database: Path, member: int | None) -> int:
    """The highest token the store took a write under (of ``member``, or of anyone); 0 before any."""
    with sqlite3.connect(database, timeout=30) as store:
        if member is None:
            return store.execute("SELECT COALESCE(MAX(generation), 0) FROM writes").fetchone()[0]
        return store.execute("SELECT COALESCE(MAX(generation), 0) FROM writes WHERE member = ?",
                             (member,)).fetchone()[0]


def _count(database: Path, table: str, member: int | None) -> int:
    with sqlite3.connect(database, timeout=30) as store:
        if member is None:
            return store.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
        return store.execute(f"SELECT COUNT(*) FROM {table} WHERE member = ?", (member,)).fetchone()[0]
