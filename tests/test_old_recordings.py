"""Recordings made by earlier versions still replay bit for bit.

tests/data/rules1-run was recorded by the members of commit 43fa183 (before behaviour
revisions were named): member a (ID 3) and member b (ID 5, seeded with a); a leaves with a
BYE and b runs on alone, which the rules of that time read out as ``electing`` for ever.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from leader_elect.core.config import MemberConfig
from leader_elect.core.inputs import read_input
from leader_elect.core.member import Member
from leader_elect.core.outputs import ELECTING, STABLE
from leader_elect.record import replay as replay_module

OLD_RUN = Path(__file__).parent / "data" / "rules1-run"


@pytest.mark.processes
def test_a_recording_made_before_rules_were_named_replays_bit_for_bit() -> None:
    done = subprocess.run([sys.executable, "-m", "leader_elect", "replay", str(OLD_RUN)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("matches") == 2


def test_it_replays_only_by_the_rules_it_was_made_with(monkeypatch: pytest.MonkeyPatch) -> None:
    """Replayed by today's rules, the lone seeded member leads itself and the replay says so."""
    original = MemberConfig.from_dict

    def today(data: dict) -> MemberConfig:
        return original({**data, "rules": 2})

    monkeypatch.setattr(MemberConfig, "from_dict", staticmethod(today))
    result = replay_module.replay(OLD_RUN)
    by_member = {m["member"]: m for m in result["members"]}
    assert not by_member["b"]["match"] and by_member["b"]["first_difference"] is not None


RULES3_RUN = Path(__file__).parent / "data" / "rules3-run"


def _leader_changes(rules: int) -> list[tuple[int | None, str]]:
    """The recorded member's readout changes when its recorded inputs are fed to a member of ``rules``."""
    from leader_elect.record.reader import inputs, read_file

    entries = read_file(next(RULES3_RUN.glob("*.mcap"))).entries
    header = next(e.data for e in entries if e.topic == "/config")
    member = Member(MemberConfig.from_dict({**header["config"], "rules": rules}), tuple(header["seeds"]))
    changes = []
    for entry in (e for e in entries if e.topic == "/input"):
        for record in inputs(entry.data):
            step = member.step(read_input(record))
            changes += [(e.data["leader"], e.data["state"]) for e in step.events if e.kind == "leader-changed"]
    return changes


def test_a_rules_3_recording_replays_by_rules_3_and_rules_4_ends_its_flicker() -> None:
    """tests/data/rules3-run: the member with ID 4 of a ring (3, 6, 4, 8, 5) in which 3 became 9, under
    two CPU hogs, recorded by rules 3 (commit 47e65be). Hearsay older than what a neighbour had said
    itself took its readout from stable on 4 back to electing for 27 ticks; fed the same inputs, a
    member of rules 4 names 4 once and keeps it."""
    result = replay_module.replay(RULES3_RUN)
    assert [m["match"] for m in result["members"]] == [True]
    assert _leader_changes(3) == [(3, STABLE), (None, ELECTING), (4, STABLE), (None, ELECTING), (4, STABLE)]
    assert _leader_changes(4) == [(3, STABLE), (None, ELECTING), (4, STABLE)]


RULES7_RUN = Path(__file__).parent / "data" / "rules7-run"


def test_a_rules_7_recording_of_churn_on_lossy_links_replays_bit_for_bit() -> None:
    """tests/data/rules7-run (made by tests/data/make_rules7_run.py with the members of fd28d37, before
    the state machine was made faster): the members of today take the same decisions, input for
    input. The recording holds every kind of input churn makes, so this is not a quiet run."""
    from leader_elect.record.reader import inputs, read_file

    kinds: set[str] = set()
    received: set[str] = set()
    for file in RULES7_RUN.glob("*.mcap"):
        for entry in read_file(file).topic("/input"):
            for record in inputs(entry.data):
                kinds.add(record["kind"])
                received.add(record.get("type", ""))
    assert {"start", "tick", "receive", "link-lost", "set-id", "leave"} <= kinds
    assert {"HELLO", "ESTIMATE", "ADVERT", "BYE"} <= received
    result = replay_module.replay(RULES7_RUN)
    assert len(result["members"]) == 6 and result["match"], result


def test_replay_notices_a_readout_one_tick_late(monkeypatch: pytest.MonkeyPatch) -> None:
    """The test above can fail, also where only the readout differs: confirming a leader one tick later
    changes no estimate, but the recorded readout of that tick is no longer what replay computes."""
    from leader_elect.core import news

    monkeypatch.setattr(news, "CONFIRM_TICKS", news.CONFIRM_TICKS + 1)
    difference = replay_module.replay_member("a", sorted(RULES7_RUN.glob("a.*.mcap"))).difference
    assert difference is not None and difference["field"] in ("leader", "state")
