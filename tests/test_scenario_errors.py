"""Bad scenario files end with one line naming the file, the member and the rule; exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

GOOD = """
horizon = 100
[defaults]
mu = 0.5
h = { kind = "constant", amplitude = 0.001 }
[[members]]
name = "a"
M = 3
k = 0.5
[[members]]
name = "b"
M = 5
k = 0.5
[[members]]
name = "c"
M = 7
k = 0.5
[topology]
edges = [["a", "b"], ["b", "c"]]
"""

CASES = {
    "unknown-member": (GOOD.replace('["b", "c"]', '["b", "zz"]'), ["'zz'", "unknown member"]),
    "k-too-large": (GOOD.replace('name = "b"\nM = 5\nk = 0.5', 'name = "b"\nM = 5\nk = 0.8'),
                    ["member 'b'", "k = 0.8", "inq.ki_1"]),
    "mu-zero": (GOOD.replace('name = "c"\nM = 7\n', 'name = "c"\nM = 7\nmu = 0\n'), ["member 'c'", "mu", "> 0"]),
    "unknown-event": (GOOD + '[[events]]\nt = 5\nkind = "explode"\nmember = "a"\n', ["unknown event kind", "explode"]),
    "nan": (GOOD.replace("M = 5", "M = nan"), ["member 'b'", "not finite"]),
    "toml-syntax": (GOOD.replace("horizon = 100", "horizon = = 100"), ["TOML syntax error"]),
    "not-connected": (GOOD.replace('edges = [["a", "b"], ["b", "c"]]', 'edges = [["a", "b"]]'),
                      ["I*-connected", "Definition 2"]),
    "late-event-k": (GOOD + '[[events]]\nt = 5\nkind = "join"\nname = "d"\nM = 9\nk = 1.5\nlinks = ["c"]\n',
                     ["member 'd'", "t = 5", "k = 1.5"]),
    "unknown-key": (GOOD.replace("horizon = 100", "horizon = 100\nhorizn = 3"), ["unknown key", "horizn"]),
}


@pytest.mark.processes  # runs the leader-elect command as a process
@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_scenario_is_one_line_naming_file_member_rule(tmp_path: Path, case: str) -> None:
    text, fragments = CASES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    result = subprocess.run([sys.executable, "-m", "leader_elect", "simulate", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert lines[0].startswith(f"error: {path}: ")
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.mark.processes  # runs the leader-elect command as a process
def test_good_scenario_runs(tmp_path: Path) -> None:
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    result = subprocess.run([sys.executable, "-m", "leader_elect", "simulate", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr


@pytest.mark.processes  # runs the leader-elect command as a process
def test_missing_file_is_exit_2(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, "-m", "leader_elect", "simulate", str(tmp_path / "nope.toml")],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "no such file" in result.stderr
