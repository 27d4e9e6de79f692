"""Faults with real member processes: lossy and slow links, absurd estimates, duplicate IDs."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from leader_elect.core.protocol import TAG, StatusRequest
from leader_elect.node import client
from leader_elect.node.faults import FaultInjector
from leader_elect.ops.local import FAST_SETTINGS, LocalCluster, send_and_count, wait_steady, wait_until

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


IDS = [3, 6, 4, 8, 5]


def test_injector_drops_and_delays_deterministically() -> None:
    faults = FaultInjector(0.25, 30.0, seed=1)
    sent = [faults.submit(0.0, "tcp://a:1", [i.to_bytes(2, "big")]) for i in range(1000)]
    assert all(batch == [] for batch in sent)  # everything not dropped is delayed
    assert faults.due(0.029) == []
    ready = faults.due(0.031)
    assert 650 < len(ready) < 850 and faults.dropped == 1000 - len(ready)
    assert [frames[0] for _, frames in ready] == sorted(frames[0] for _, frames in ready)  # order kept


def test_lossy_and_slow_links_still_elect_and_fail_over(tmp_path: Path) -> None:
    lossy = {**FAST_SETTINGS, "drop_probability": 0.2, "delay_ms": 20, "fault_seed": 7}
    with LocalCluster(tmp_path, lossy) as cluster:
        members = cluster.ring(IDS)
        cluster.wait_for_leader(3, timeout=90)
        status = client.request(members[2].endpoint, StatusRequest()).data
        assert status["counters"]["injected_drops"] > 0
        members[0].signal(signal.SIGKILL)
        cluster.wait_for_leader(4, timeout=90)


def test_an_absurd_initial_estimate_is_forgotten(tmp_path: Path) -> None:
    """Global attractiveness for real: one member starts at 10^9, another at mu."""
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring([3, 6, 4])
        cluster.wait_for_leader(3)
        cluster.add(8, [members[1]], extra={"initial_estimate": 1e9})
        cluster.add(7, [members[2]], extra={"initial_estimate": 0.5})
        cluster.wait_for_leader(3, timeout=90)


def test_duplicate_ids_are_reported_loudly(tmp_path: Path) -> None:
    with LocalCluster(tmp_path) as cluster:
        first = cluster.add(5)
        second = cluster.add(5, [first])
        wait_until(lambda: client.request(second.endpoint, StatusRequest()).data["duplicate_ids"] == [first.endpoint],
                   timeout=30, what="the duplicate to be reported")
        wait_until(lambda: client.request(first.endpoint, StatusRequest()).data["duplicate_ids"] == [second.endpoint],
                   timeout=30, what="the duplicate to be reported back")
        log = (tmp_path / f"member-{second.port}.log").read_text()
        assert "WARNING" in log and "has our id 5" in log


def _fuzz_frames(count: int, seed: int) -> list[list[bytes]]:
    """Random frames and mutations of valid messages, every one refused by the decoder.

    A mutation that still decodes is a valid message (an estimate from some endpoint is
    accepted influence without keys, docs/SECURITY.md), so it is left out.
    """
    import random

    from leader_elect.core.protocol import Estimate, Hello, ProtocolError, decode, encode

    rng = random.Random(seed)
    valid = [encode(Estimate(4, "tcp://127.0.0.1:9", 12, 4.5)), encode(Hello(4, "tcp://127.0.0.1:9", True))]
    frames: list[list[bytes]] = []
    while len(frames) < count:
        if rng.random() < 0.5:
            candidate = [rng.randbytes(rng.randint(0, 24)) for _ in range(rng.randint(0, 4))]
        else:
            candidate = [bytearray(f) for f in rng.choice(valid)]
            for _ in range(rng.randint(1, 3)):
                frame = rng.choice(candidate)
                if frame:
                    frame[rng.randrange(len(frame))] = rng.randrange(256)
            if rng.random() < 0.2:
                candidate = candidate[: rng.randint(0, 2)]
            candidate = [bytes(f) for f in candidate]
        if not candidate:
            continue  # ZeroMQ has no message of zero frames
        # The member strips a leading empty frame (a REQ envelope): what follows must be invalid too.
        payloads = [candidate, candidate[1:]] if candidate[0] == b"" else [candidate]
        if all(_rejected(p, decode, ProtocolError) for p in payloads):
            frames.append(candidate)
    return frames


def _rejected(frames: list[bytes], decode, error) -> bool:  # noqa: ANN001
    try:
        decode(frames)
    except error:
        return True
    return False


@pytest.mark.parametrize("count", [25_000, pytest.param(100_000, marks=pytest.mark.slow)])
def test_a_hundred_thousand_bad_frames_change_nothing(tmp_path: Path, count: int) -> None:
    """The target ends where its twin (same ring, same settings, no bad frames) ends. CI sends a quarter of
    the hundred thousand (``--run-slow``: all of them)."""
    with LocalCluster(tmp_path) as cluster:
        target = cluster.ring([3, 6, 4])[1]
        twin = cluster.ring([3, 6, 4])[1]  # a second, separate ring: two members lead, one in each
        wait_until(lambda: all(m.view()["leader"] == 3 and m.view()["state"] == "stable" for m in cluster.members),
                   timeout=60, what="both rings to elect 3")
        wait_steady(target)
        wait_steady(twin)
        frames = _fuzz_frames(count, seed=11)
        assert sum(1 for f in frames if len(f) == 3 and f[0] == TAG) > count // 100  # many are near-valid
        before, after = send_and_count(target, frames, timeout=180)
        expected = before["counters"]["rejects_total"] + len(frames)
        assert target.alive
        assert after["counters"]["rejects_total"] == expected
        # Decoding them all in one drain can keep the loop from its rounds for longer than the staleness (two
        # busy cores did): it then resumes (docs/SAFETY.md, "Never two at once") and is stable again a
        # staleness of rounds later. What the frames must not change is where it ends.
        # Its neighbours may have dropped it meanwhile (silent for a staleness), which moves their estimates for
        # a while: the target is stable again before every estimate is back within 1e-9, so wait for where it
        # ends, not for its first stable round (under two busy loops that once came before the estimates).
        def where_it_ends() -> tuple[dict, dict] | None:
            view, twin_view = target.status(), twin.status()
            ends = all(view[key] == twin_view[key] for key in ("leader", "state", "is_leader")) and \
                view["state"] == "stable" and abs(view["estimate"] - twin_view["estimate"]) < 1e-9 and \
                abs(view["estimate"] - before["estimate"]) < 1e-9
            return (view, twin_view) if ends else None

        after, twin_view = wait_until(where_it_ends, timeout=120, what="the target to end where its twin ends")
        assert after["leader"] == 3 and after["state"] == "stable"
        assert sorted(n["id"] for n in after["neighbours"]) == sorted(n["id"] for n in twin_view["neighbours"])


def test_partition_elects_per_side_and_healing_restores_the_global_minimum(tmp_path: Path) -> None:
    """Two rings joined by one bridge member: kill the bridge (a partition), restart it (healing)."""
    with LocalCluster(tmp_path) as cluster:
        side_a = cluster.ring([3, 6, 4])
        side_b = cluster.ring([5, 8, 9])
        bridge = cluster.add(20, [side_a[1], side_b[1]])
        cluster.wait_for_leader(3)

        def side_agrees(side: list, leader: int) -> bool:
            views = [m.view() for m in side]
            return all(v["state"] == "stable" and v["leader"] == leader for v in views) and \
                sum(v["is_leader"] for v in views) == 1

        bridge.signal(signal.SIGKILL)
        wait_until(lambda: side_agrees(side_a, 3) and side_agrees(side_b, 5), timeout=90,
                   what="each side to elect its own minimum")
        bridge.start()
        cluster.wait_for_leader(3, timeout=90)


def _churn(tmp_path: Path, events: int, seed: int) -> None:
    """Kill -9 a random member, wait for the right minimum, restart it, wait again; ``events`` times."""
    import random

    rng = random.Random(seed)
    ids = [3, 6, 4, 8, 5, 7]
    with LocalCluster(tmp_path) as cluster:
        members = cluster.ring(ids)  # a ring stays connected with any one member down
        cluster.wait_for_leader(3)
        for _ in range(events):
            victim = rng.choice(members)
            victim.signal(signal.SIGKILL)
            cluster.wait_for_leader(min(m.member_id for m in members if m is not victim), timeout=90)
            victim.start()
            cluster.wait_for_leader(3, timeout=90)


def test_churn_short(tmp_path: Path) -> None:
    _churn(tmp_path, events=4, seed=5)


@pytest.mark.slow
def test_churn_long(tmp_path: Path) -> None:
    _churn(tmp_path, events=60, seed=6)


def test_a_wall_clock_jump_changes_neither_ticks_nor_the_election(tmp_path: Path) -> None:
    """The leader's wall clock jumps back an hour, then forward a day; its ticks run on as before."""
    import sys

    from leader_elect.record.reader import member_files, read_file

    offset = tmp_path / "clock-offset"
    offset.write_text("0")
    wrapper = {"__launcher__": [sys.executable, str(Path(__file__).with_name("clock_jump_member.py"))],
               "__env__": {"LE_CLOCK_OFFSET_FILE": str(offset)}}
    with LocalCluster(tmp_path) as cluster:
        leader = cluster.add(3, extra=wrapper)
        others = [cluster.add(6, [leader]), cluster.add(4, [leader])]
        cluster.wait_for_leader(3)
        for jump in ("-3600", "86400"):
            before, started = leader.status(), time.monotonic()
            offset.write_text(jump)
            # A timer on the wall clock would stall for an hour after the jump back, or fire a day's
            # ticks in a burst after the jump forward. Neither: ticks go on, never faster than real
            # time allows (the bound is 100 times the tick rate, so a loaded machine cannot trip it).
            wait_until(lambda b=before: leader.status()["tick"] >= b["tick"] + 200, timeout=60,
                       what="200 more ticks after the jump")
            after = leader.status()
            nominal = (time.monotonic() - started) * 1000 / FAST_SETTINGS["tick_ms"]
            assert after["tick"] - before["tick"] <= 100 * nominal + 1000
            assert after["leader"] == 3 and after["state"] == "stable" and after["is_leader"]
            assert all(m.view()["leader"] == 3 for m in others)
        leader.signal(signal.SIGTERM)
    # The recording's log times kept going forward through both jumps.
    (path,) = member_files(tmp_path / "run")[f"m{leader.port}"]
    ticks = read_file(path, topics={"/tick"}).topic("/tick")
    times = [entry.log_time for entry in ticks]
    assert ticks[-1].data["tick"] - ticks[0].data["tick"] > 400  # rounds of a resting member count several
    assert all(b >= a for a, b in zip(times, times[1:], strict=False))
    assert times[-1] - times[0] < 600e9  # no hour or day was added
