"""Faults with real member processes: lossy and slow links, absurd estimates, duplicate IDs."""

from __future__ import annotations

import signal
from pathlib import Path

from local_cluster import FAST_SETTINGS, LocalCluster, wait_until

from leader_elect import client
from leader_elect.faults import FaultInjector
from leader_elect.protocol import StatusRequest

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
