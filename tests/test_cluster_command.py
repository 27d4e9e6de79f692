"""`leader-elect cluster` and `leader-elect demo`: real processes, real CLI, full clean-up."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from leader_elect.ops.local import wait_until

pytestmark = pytest.mark.processes  # real member, launcher or CLI processes


ROOT = Path(__file__).resolve().parents[1]

SMALL_SPEC = """
name = "small"
horizon = 900
[cluster]
tick_ms = 10
staleness_ticks = 25
window = 40
[defaults]
mu = 0.5
kappa = 0.9
h = { kind = "constant", amplitude = 5e-3 }
[[members]]
name = "a"
M = 4
[[members]]
name = "b"
M = 7
[[members]]
name = "c"
M = 5
[[members]]
name = "d"
M = 9
[topology]
edges = [["a", "b"], ["b", "c"], ["c", "d"]]
[[events]]
t = 300
kind = "crash"
member = "a"
[[events]]
t = 600
kind = "set"
member = "b"
M = 2
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _run_dir(log_dir: Path) -> Path:
    runs = [p for p in log_dir.iterdir() if p.is_dir()]
    assert len(runs) == 1, runs
    return runs[0]


@pytest.mark.parametrize("keyed", [False, True], ids=["plain", "curve"])
def test_cluster_applies_events_and_stops_every_process(tmp_path: Path, keyed: bool) -> None:
    spec = tmp_path / "small.toml"
    spec.write_text(SMALL_SPEC.replace("[cluster]\n", "[cluster]\nkeys = true\n") if keyed else SMALL_SPEC)
    try:
        result = subprocess.run([sys.executable, "-m", "leader_elect", "cluster", str(spec), "--json",
                                 "--log-dir", str(tmp_path / "logs")], capture_output=True, text=True, timeout=120)
    finally:
        _kill_leftovers(tmp_path / "logs")
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert [e["expected_leader"] for e in summary["events"]] == [4, 5, 2]
    assert all(e["agreed_after_s"] is not None for e in summary["events"]), summary["events"]
    assert summary["ok"] and summary["final_leader"] == 2
    run_dir = _run_dir(tmp_path / "logs")
    pids = json.loads((run_dir / "pids.json").read_text())
    assert set(pids) == {"a", "b", "c", "d"}
    assert not any(_alive(pid) for pid in pids.values())
    assert ("CURVE" in (run_dir / "a.log").read_text()) == keyed
    assert (run_dir / "keys" / "operator.key_secret").exists() == keyed


def _pids(log_dir: Path) -> dict[str, int]:
    """The launcher's pids.json, or {} while it has not written one."""
    if not log_dir.exists():
        return {}
    for run in log_dir.iterdir():
        if (run / "pids.json").exists():
            return json.loads((run / "pids.json").read_text())
    return {}


def _kill_leftovers(log_dir: Path) -> None:
    """The test's own clean-up: whatever the launcher did, no member it started outlives the test."""
    for pid in _pids(log_dir).values():
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize(("signum", "moment"), [
    (signal.SIGINT, "starting"), (signal.SIGINT, "running"), (signal.SIGTERM, "starting"),
    (signal.SIGTERM, "running"), (signal.SIGKILL, "running"),
], ids=["int-starting", "int-running", "term-starting", "term-running", "kill-running"])
def test_a_signal_to_the_launcher_stops_every_member(tmp_path: Path, signum: int, moment: str) -> None:
    """Ctrl-C or SIGTERM while members start or run: the launcher stops them all and exits 130;
    kill -9 of the launcher: the members' parent-death signal stops them."""
    spec = tmp_path / "small.toml"
    spec.write_text(SMALL_SPEC.replace("horizon = 900", "horizon = 100000"))
    log_dir = tmp_path / "logs"
    launcher = subprocess.Popen([sys.executable, "-m", "leader_elect", "cluster", str(spec), "--log-dir",
                                 str(log_dir)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wanted = 1 if moment == "starting" else 4
        pids = wait_until(lambda: len(p := _pids(log_dir)) >= wanted and p, timeout=60, interval=0.005,
                          what=f"{wanted} member(s) started")
        launcher.send_signal(signum)
        launcher.wait(60)
        if signum == signal.SIGKILL:
            assert launcher.returncode == -signal.SIGKILL
        else:
            assert launcher.returncode == 130, launcher.stderr.read()[-2000:] if launcher.stderr else ""
        pids = _pids(log_dir) or pids  # every member it started, also those started after we looked
        wait_until(lambda: not any(_alive(pid) for pid in pids.values()), timeout=30,
                   what="every member process to end")
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait(10)
        _kill_leftovers(log_dir)


#: The demo's events 10 s apart give a reader time to watch; the suite runs the same script with them 4 s
#: apart (each settles within about 1 s, 2 s under two busy loops). CI's last step runs `leader-elect demo`
#: itself, from the wheel.
DEMO_PACE = 0.4


def _demo_spec_at(pace: float, folder: Path) -> Path:
    """The shipped demo spec with its horizon and every event's time scaled by ``pace``."""
    from leader_elect.cli.cluster import DEMO_SPEC
    from leader_elect.shipped import resolve

    with resolve(DEMO_SPEC) as path:
        text = path.read_text()
    scaled = re.sub(r"^(horizon|t) = (\d+)$", lambda m: f"{m[1]} = {round(int(m[2]) * pace)}", text, flags=re.M)
    assert scaled.count("\nt = ") == 4 and scaled != text, "the demo spec's layout changed"
    spec = folder / "demo.toml"
    spec.write_text(scaled.replace('name = "demo"', 'name = "demo-paced"', 1))
    return spec


def test_the_demo_script_runs_and_ends_with_agreement(tmp_path: Path) -> None:
    """The shipped demo (a crash, a join, an ID change, a leave), at DEMO_PACE: each change is agreed on,
    its recording replays bit for bit, and its analysis finds the changes."""
    spec = _demo_spec_at(DEMO_PACE, tmp_path)
    try:
        result = subprocess.run([sys.executable, "-m", "leader_elect", "cluster", str(spec), "--json", "--log-dir",
                                 str(tmp_path)], capture_output=True, text=True, timeout=300)
    finally:
        _kill_leftovers(tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert [e["expected_leader"] for e in summary["events"]] == [3, 5, 2, 5, 7]
    assert all(e["agreed_after_s"] is not None for e in summary["events"]), summary["events"]
    assert summary["ok"] and summary["final_leader"] == 7
    # Its recording replays bit for bit and its analysis finds the demo's changes of leader.
    run_dir = Path(summary["run_dir"])
    replayed = subprocess.run([sys.executable, "-m", "leader_elect", "replay", str(run_dir), "--json"],
                              capture_output=True, text=True, timeout=300)
    assert replayed.returncode == 0, replayed.stdout[-2000:]
    assert len(json.loads(replayed.stdout)["members"]) == 9
    plot = tmp_path / "demo.png"
    analysed = subprocess.run([sys.executable, "-m", "leader_elect", "analyze", str(run_dir), "--json", "--plot",
                               str(plot)], capture_output=True, text=True, timeout=300)
    assert analysed.returncode == 0, analysed.stderr[-2000:]
    levels = [c["mstar"] for c in json.loads(analysed.stdout)["changes"] if c["agreed_after_s"] is not None]
    expected = [3, 5, 2, 5, 7]  # start-up and shut-down stretches may add levels before and after
    assert any(levels[i:i + 5] == expected for i in range(len(levels))), levels
    assert plot.stat().st_size > 10_000
