"""Operators' view of a real member: the Prometheus endpoint and JSON logs."""

from __future__ import annotations

import json
import re
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from leader_elect.core.protocol import TAG
from leader_elect.node import client
from leader_elect.node.settings import SettingsError, build_settings, load_config_file
from leader_elect.ops.local import FAST_SETTINGS, LocalCluster, send_and_count, wait_until
from leader_elect.ops.ports import free_port

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


def scrape(port: int) -> dict[str, float]:
    text = urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5).read().decode()
    values: dict[str, float] = {}
    for line in text.splitlines():
        if line.startswith("leader_elect_"):
            name, value = line.rsplit(" ", 1)
            values[name] = float(value)
    return values


def test_metrics_and_json_logs_of_a_real_member(tmp_path: Path) -> None:
    port = free_port()
    with LocalCluster(tmp_path) as cluster:
        first = cluster.add(3, extra={"metrics_port": port, "log_format": '"json"'})
        cluster.add(6, [first])
        cluster.wait_for_leader(3)
        one = '{election="default"}'  # every election's gauges carry its name
        metrics = wait_until(lambda: (m := scrape(port)).get("leader_elect_leader" + one) == 3 and m, timeout=30,
                             what="the leader in the metrics")
        assert metrics["leader_elect_member_id" + one] == 3 and metrics["leader_elect_is_leader" + one] == 1
        assert metrics["leader_elect_stable" + one] == 1 and metrics["leader_elect_neighbours" + one] == 1
        assert metrics["leader_elect_relay" + one] == 0
        # Stable needs its rounds behind it (from rules 6, min(window, staleness_ticks): news is believed no longer,
        # core/news.py ``_rounds_before_stable``), so at least that many have run.
        assert metrics["leader_elect_ticks_total"] >= min(FAST_SETTINGS["window"], FAST_SETTINGS["staleness_ticks"])
        assert metrics["leader_elect_messages_in_total"] > 0
        assert 0 <= metrics["leader_elect_tick_lag_seconds"] < 5
        send_and_count(first, [[TAG, b"NOPE", b"{}"]] * 3)
        wait_until(lambda: scrape(port).get('leader_elect_rejects_total{reason="type"}') == 3, timeout=30,
                   what="the rejects in the metrics")
        records = [json.loads(line) for line in (tmp_path / f"member-{first.port}.log").read_text().splitlines()]
        assert all({"ts", "level", "member", "event", "msg"} <= set(r) for r in records)
        assert any(r["event"] == "leader-changed" and r["leader"] == 3 and r["is_leader"] for r in records)
        assert any(r["event"] == "reject" and r["reason"] == "type" and r["level"] == "warning" for r in records)


def test_the_example_config_is_valid() -> None:
    example = Path(__file__).resolve().parents[1] / "services" / "member.example.toml"
    settings = build_settings(load_config_file(example))
    assert settings.config.member_id == 17 and settings.keys is None and settings.log_format == "text"


def test_failure_detection_is_given_in_milliseconds_or_ticks() -> None:
    base = {"id": 3, "bind": "tcp://127.0.0.1:7703", "tick_ms": 10}
    assert build_settings({**base, "detect_ms": 120}).config.staleness_ticks == 12
    assert build_settings({**base, "detect_ms": 121}).config.staleness_ticks == 13  # whole ticks, rounded up
    assert build_settings({**base, "tick_ms": 4, "detect_ms": 100}).config.staleness_ticks == 25
    assert build_settings(base).config.staleness_ticks == 25
    for bad, message in (({"detect_ms": 0}, "positive"), ({"detect_ms": "1s"}, "positive"),
                         ({"detect_ms": 100, "staleness_ticks": 10}, "not both")):
        with pytest.raises(SettingsError, match=message):
            build_settings({**base, **bad})


def test_a_settled_member_shows_its_rest_and_a_kill_is_seen_from_rest(tmp_path: Path) -> None:
    """Status, its text and the metrics say when a member rests; a resting member still notices its
    neighbour's kill -9 and leads itself (docs/OPERATIONS.md, "Rest")."""
    import signal
    import subprocess
    import sys

    port = free_port()
    with LocalCluster(tmp_path) as cluster:
        first = cluster.add(3)
        second = cluster.add(6, [first], extra={"metrics_port": port})
        cluster.wait_for_leader(3)
        wait_until(lambda: first.status()["pace_ticks"] > 1 and second.status()["pace_ticks"] > 1, timeout=120,
                   what="both members at rest")
        wait_until(lambda: scrape(port).get('leader_elect_pace_ticks{election="default"}', 0) > 1, timeout=60,
                   what="the rest in the metrics (published every few rounds)")
        shown = subprocess.run([sys.executable, "-m", "leader_elect", "status", "--connect", second.endpoint],
                               capture_output=True, text=True, timeout=60)
        assert shown.returncode == 0 and "resting: a round every" in shown.stdout, shown.stdout
        assert second.status()["awake_for"] is None and second.status()["lost_messages_ticks_left"] == 0
        first.signal(signal.SIGKILL)
        wait_until(lambda: (v := second.view())["leader"] == 6 and v["state"] == "stable", timeout=60,
                   what="the survivor leading itself")
        assert second.view()["is_leader"]


def test_a_resting_member_answers_a_new_connection_at_once_not_at_its_next_round(tmp_path: Path) -> None:
    """Every command connects anew, and the handshake ends a member's rest (node/transport.py, ACCEPT_EVENTS):
    it answers then, not at its next round. Here rounds come 4 s apart at rest and each ask gives up after
    2 s, so before, each of the five asks below failed more often than not (a check that can fail)."""
    slow_rest = {"staleness_ticks": 3000, "isolation_ticks": 3100, "rest_ms": 4000}
    with LocalCluster(tmp_path) as cluster:
        first = cluster.add(3, extra=slow_rest)
        second = cluster.add(6, [first], extra=slow_rest)
        wait_until(lambda: first.status()["pace_ticks"] == 400 and second.status()["pace_ticks"] == 400,
                   timeout=180, what="both members resting, a round every 4 s")
        for member in (first, second, first, second, first):
            assert client.leader(member.endpoint, 2.0)["leader"] == 3


def _documented(table_heading: str, expect: bool = False) -> list[str]:
    """The first column's field names of one of docs/PROTOCOL.md's tables; those said to be there "only with
    `--expect`" only if ``expect``."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "PROTOCOL.md").read_text()
    table = doc[doc.index(table_heading):].split("\n\n")[1]
    return [row.split("|")[1].strip().strip("`") for row in table.splitlines()[2:]
            if expect or not row.split("|")[3].strip().startswith("only with `--expect`")]


def test_status_answers_exactly_the_documented_fields_and_its_tick_epoch_is_the_start_in_ticks(
        tmp_path: Path) -> None:
    """What a third-party client reads of STATUS? is what docs/PROTOCOL.md lists, no field more or less, and
    ``parameters.tick_epoch`` is floor(Unix time in ms / tick_ms) at the member's start."""
    import math
    import time

    doc = (Path(__file__).resolve().parents[1] / "docs" / "PROTOCOL.md").read_text()
    parameters_row = next(row for row in doc.splitlines() if row.startswith("| `parameters` |"))
    documented_parameters = set(re.findall(r"`([a-z_]+)`", parameters_row))
    with LocalCluster(tmp_path) as cluster:
        before_ms = time.time() * 1000.0
        first = cluster.add(3)
        cluster.add(6, [first])
        cluster.wait_for_leader(3)
        after_ms = time.time() * 1000.0
        status = first.status()
    assert set(status) == set(_documented("### Leader fields")) | set(_documented("### Status fields"))
    parameters = status["parameters"]
    assert set(parameters) <= documented_parameters, set(parameters) - documented_parameters
    tick_ms = parameters["tick_ms"]
    assert math.floor(before_ms / tick_ms) <= parameters["tick_epoch"] <= math.floor(after_ms / tick_ms)
    assert status["claim"]["holding"] and status["claim"]["generation"] == status["generation"]


def _leader_http(port: int) -> dict:
    """``/leader``'s JSON, whatever its status (503 off the leader, or until the metrics thread has the
    latest snapshot: it is published every few ticks)."""
    try:
        return json.loads(urllib.request.urlopen(f"http://127.0.0.1:{port}/leader", timeout=5).read())
    except urllib.error.HTTPError as error:
        return json.loads(error.read())


def test_a_member_run_with_expect_answers_the_documented_fields_of_expect_too(tmp_path: Path) -> None:
    port = free_port()
    with LocalCluster(tmp_path, {**FAST_SETTINGS, "expect": 2}) as cluster:
        first = cluster.add(3, extra={"metrics_port": port})
        cluster.add(6, [first])
        cluster.wait_for_leader(3)
        status = first.status()
        metrics = wait_until(lambda: (m := scrape(port)).get("leader_elect_quorum_members") == 2 and m, 30)
        leader_http = wait_until(lambda: (view := _leader_http(port))["is_leader"] and view, 30)
    assert metrics["leader_elect_quorum_expect"] == 2 and metrics["leader_elect_quorum_majority"] == 1
    assert metrics["leader_elect_quorum_refused_total"] == 0
    assert leader_http["quorum"] == {"members": 2, "expect": 2, "reason": None} and leader_http["is_leader"]
    assert set(status) == set(_documented("### Leader fields", expect=True)) | \
        set(_documented("### Status fields", expect=True))
    assert status["quorum"] == {"members": 2, "expect": 2, "reason": None}
    assert status["membership"] == {"members": 2, "expect": 2, "refused": 0}
    assert status["parameters"]["expect"] == 2 and status["claim"]["quorum_wait_ticks"] is None
