"""The cluster command's verdict at the end (ops/cluster.py, ``ClusterRun.final``), its members' replies stubbed:
a member that gives no answer in time is asked again, a real disagreement stands, and the verdict is shown."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_cluster_command import SMALL_SPEC

from leader_elect.core.scenario import load_scenario
from leader_elect.ops.cluster import FINAL_ASKS, Agreement, ClusterRun


def _reply(leader: int | None, is_leader: bool) -> dict:
    return {"leader": leader, "state": "stable" if leader is not None else "electing", "is_leader": is_leader}


@pytest.fixture
def run(tmp_path: Path) -> tuple[ClusterRun, list[str]]:
    spec = tmp_path / "small.toml"
    spec.write_text(SMALL_SPEC)
    lines: list[str] = []
    cluster = ClusterRun(load_scenario(spec), tmp_path / "run", lines.append)
    cluster.processes = {"a": None, "b": None}  # type: ignore[dict-item]  # two of its members, asked by name, never started
    cluster.timeline.append(Agreement(1.0, "leader 4 (all 2 agree, a leads)", 4))
    return cluster, lines


def test_a_member_that_answers_late_is_asked_again_and_the_verdict_stands(run, monkeypatch) -> None:  # noqa: ANN001
    cluster, lines = run
    answers = {"a": [_reply(4, True)], "b": [None, _reply(4, False)]}  # b misses its first reply
    monkeypatch.setattr(cluster, "view_of", lambda name: answers[name].pop(0))
    assert cluster.final(5.0) == ("leader 4 (all 2 agree, a leads)", 4)
    assert lines == []  # the same as the last line shown


def test_a_member_that_never_answers_or_names_another_leader_is_a_disagreement_and_is_shown(run, monkeypatch) -> None:  # noqa: ANN001, E501
    cluster, lines = run
    asked: list[str] = []

    def silent_b(name: str) -> dict | None:
        asked.append(name)
        return _reply(4, True) if name == "a" else None

    monkeypatch.setattr(cluster, "view_of", silent_b)
    view, leader = cluster.final(5.0)
    assert leader is None and "b=?" in view and asked.count("b") == FINAL_ASKS
    assert lines == [f"    5.00 s  {view} (at the end)"] and cluster.timeline[-1].view == view
    monkeypatch.setattr(cluster, "view_of", lambda name: _reply(4, True) if name == "a" else _reply(None, False))
    assert cluster.final(6.0)[1] is None  # an answer that names no leader is not asked again: it stands
