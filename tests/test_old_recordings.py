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

from leader_elect.core.member import MemberConfig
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
