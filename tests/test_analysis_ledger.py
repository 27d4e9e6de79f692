"""`analyze` on recordings with known histories: the safety ledger per change of leader, per
connected component (from the neighbours each tick heard), and the --from/--to window.

The recordings are written by the real Recorder with chosen log times (10 ms ticks), read
back by the real reader, and analysed by the real CLI where the output format matters.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from leader_elect.record.analysis import analyze, write_csv
from leader_elect.record.plot import thinned, write_plot
from leader_elect.record.writer import Recorder

TICK_NS = 10_000_000
START_NS = 1_800_000_000 * 10**9  # a wall-clock time, as real log times are
CONFIG = {"staleness_ticks": 25, "window": 40}  # grace: (25 + 40) ticks of 10 ms = 0.65 s


def record_member(run: Path, name: str, member_id: int, ticks: list[tuple[float, list[str], int | None, bool]],
                  cut: bool = False) -> None:
    """One member's file: a tick every 10 ms with (t_s, endpoints heard, leader named, stable); ``cut``:
    left as a kill -9 leaves it, without its end (its last records, since the last flush, lost)."""
    header = {"config": {"member_id": member_id, "endpoint": f"ep-{name}", **CONFIG}, "seeds": [], "tick_ms": 10,
              "bind": f"ep-{name}"}
    now = [START_NS]
    recorder = Recorder(run, name, "run", header, flush_ms=0, clock_ns=lambda: now[0])
    for tick, (t_s, heard, leader, stable) in enumerate(ticks):
        now[0] = START_NS + int(round(t_s * 1e9))
        record = {"input_seq": tick, "tick": tick, "x_before": float(member_id), "x_after": float(member_id),
                  "M": float(member_id), "mu": 0.5, "k": 0.5, "h": 0.0, "neighbours": [[e, 1.0] for e in heard],
                  "leader": leader, "state": "stable" if stable else "electing"}
        recorder.write("/tick", record)
        recorder.maybe_flush()
    if cut:
        recorder.abandon()
    else:
        recorder.close()


def times(start_s: float, stop_s: float) -> list[float]:
    return [i * TICK_NS / 1e9 for i in range(int(round(start_s * 100)), int(round(stop_s * 100)))]


@pytest.fixture
def departed_run(tmp_path: Path) -> Path:
    """a (ID 1) leads and dies at 5 s; b (ID 2) names 1 as stable until 7 s, elects, and leads from 8 s."""
    run = tmp_path / "run"
    record_member(run, "a", 1, [(t, ["ep-b"], 1, True) for t in times(0, 5)])
    record_member(run, "b", 2, [(t, ["ep-a"] if t < 5 else [], 1 if t < 7 else (None if t < 8 else 2), not 7 <= t < 8)
                                for t in times(0, 10)])
    return run


def test_a_departed_leader_named_stable_is_timed_after_the_grace(departed_run: Path) -> None:
    report = analyze(departed_run)
    # a is gone from its last tick (4.99 s) plus 50 ms; the grace is 0.65 s; b names 1 until 7 s.
    assert report["safety"]["departed_stable_s"] == pytest.approx(7.0 - (5.04 + 0.65), abs=0.03)
    assert report["safety"]["two_claims_s"] == 0.0
    assert report["safety"]["longest_leaderless_s"] == pytest.approx(8.0 - 5.04, abs=0.03)
    first, second = report["changes"]
    assert (first["leader"], second["leader"]) == (1, 2)
    assert first["safety"]["departed_stable_s"] == 0.0
    assert second["safety"]["departed_stable_s"] == pytest.approx(report["safety"]["departed_stable_s"], abs=1e-6)
    assert second["agreed_after_s"] == pytest.approx(8.0 - 5.04, abs=0.03)


def test_two_claims_count_only_between_members_that_hear_each_other(tmp_path: Path) -> None:
    connected, apart = tmp_path / "connected", tmp_path / "apart"
    for run, links in ((connected, True), (apart, False)):
        record_member(run, "a", 1, [(t, ["ep-b"] if links else [], 1, True) for t in times(0, 3)])
        record_member(run, "b", 2, [(t, ["ep-a"] if links else [], 2, True) for t in times(0, 3)])
    assert analyze(connected)["safety"]["two_claims_s"] == pytest.approx(2.99, abs=0.02)
    separate = analyze(apart)
    assert separate["safety"]["two_claims_s"] == 0.0  # a partition: one leader per side is the promise
    assert separate["safety"]["wrong_stable_s"] == 0.0


def test_a_window_reports_only_what_happened_in_it(departed_run: Path) -> None:
    before = analyze(departed_run, start_s=1.0, end_s=4.0)
    assert before["window_s"] == [1.0, 4.0]
    assert before["safety"]["departed_stable_s"] == 0.0 and before["agreed_fraction"] == 1.0
    assert [c["leader"] for c in before["changes"]] == [1]
    during = analyze(departed_run, start_s=4.5, end_s=9.5)
    assert [c["leader"] for c in during["changes"]] == [1, 2]
    assert during["safety"]["departed_stable_s"] == pytest.approx(1.31, abs=0.03)
    assert all(b["beliefs"][0]["from_s"] >= 4.5 for b in during["beliefs"])


@pytest.mark.processes  # runs the leader-elect command as a process
def test_the_cli_takes_a_window_in_seconds_or_as_a_wall_time(departed_run: Path, tmp_path: Path) -> None:
    from datetime import datetime

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "leader_elect", "analyze", str(departed_run), *args],
                              capture_output=True, text=True, timeout=120)

    by_seconds = run("--from", "6", "--to", "9", "--json")
    assert by_seconds.returncode == 0, by_seconds.stderr
    report = json.loads(by_seconds.stdout)
    assert report["window_s"] == [6.0, 9.0]
    wall = datetime.fromtimestamp(START_NS / 1e9 + 6.0).isoformat()
    by_wall = run("--from", wall, "--to", "9", "--json")
    assert by_wall.returncode == 0, by_wall.stderr
    assert json.loads(by_wall.stdout)["window_s"] == [6.0, 9.0]
    text = run("--from", "4", "--plot", str(tmp_path / "p.png"))
    assert text.returncode == 0 and "departed leader named stable" in text.stdout
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    for bad in (["--from", "yesterday"], ["--from", "8", "--to", "6"], ["--from", "50"]):
        refused = run(*bad)
        assert refused.returncode == 2 and refused.stderr.strip(), (bad, refused.stdout)


RULES7_RUN = Path(__file__).parent / "data" / "rules7-run"  # churn, a partition, a silent crash


@pytest.mark.parametrize("window", [(None, None), (3.0, 9.0)])
def test_the_grid_in_blocks_gives_the_report_of_the_whole_grid(window: tuple[float | None, float | None]) -> None:
    """Analysis computes its grid a block at a time (memory): any block size gives the same report,
    to the last digit, as one block over the whole run, also where state changes fall on a block's edge."""
    import numpy as np

    start_s, end_s = window
    whole = analyze(RULES7_RUN, start_s=start_s, end_s=end_s, block_points=10**9)
    assert whole["changes"] and whole["disagreements"]
    for block_points in (1, 7, 1000):
        blocks = analyze(RULES7_RUN, start_s=start_s, end_s=end_s, block_points=block_points)
        assert np.array_equal(blocks.pop("_series").mstar, whole["_series"].mstar, equal_nan=True)
        assert json.dumps(blocks, sort_keys=True) == json.dumps({k: v for k, v in whole.items() if k != "_series"},
                                                                sort_keys=True), block_points


def test_the_csv_written_in_blocks_is_the_csv_of_the_whole_grid(departed_run: Path, tmp_path: Path) -> None:
    report = analyze(departed_run)
    rows = write_csv(report, tmp_path / "whole.csv", block_points=10**9)
    assert write_csv(report, tmp_path / "blocks.csv", block_points=7) == rows
    assert (tmp_path / "blocks.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    lines = (tmp_path / "whole.csv").read_text().splitlines()
    assert len(lines) == rows + 1 and lines[0] == "t_s,member,x,M,mstar,leader,stable"
    assert rows == 505 + 1000  # a ticks 5 s and counts as alive 50 ms after its last tick; b ticks 10 s


def test_a_long_window_is_drawn_in_buckets_that_keep_every_extreme(tmp_path: Path) -> None:
    """The plot draws at most PLOT_POINTS a line: in buckets, each estimate as its lowest and
    highest there, so a spike shorter than a bucket is still drawn."""
    import numpy as np

    report = analyze(RULES7_RUN, block_points=10**9)
    write_plot(report, tmp_path / "thin.png", points=100)
    assert (tmp_path / "thin.png").read_bytes()[:4] == b"\x89PNG"
    series = report["_series"]
    (_, whole), = series.blocks(10**9)
    for step in (1, 7, 64):
        thin = thinned(series, step)
        assert np.array_equal(thin["t"], series.grid[::step])
        for key in ("M", "leader", "stable"):
            assert np.array_equal(thin[key], whole[key][:, ::step], equal_nan=True), key
        for i in range(len(series.names)):
            for a in range(0, series.grid.size, step):
                bucket = whole["x"][i, a:a + step]
                if np.isnan(bucket).all():
                    assert np.isnan(thin["low"][i, a // step]) and np.isnan(thin["high"][i, a // step])
                else:
                    assert thin["low"][i, a // step] == np.nanmin(bucket)
                    assert thin["high"][i, a // step] == np.nanmax(bucket)


def test_replay_and_analysis_report_their_progress_in_bytes() -> None:
    """What the CLI's progress bar shows: bytes done, rising to the run's size, once per member replayed
    and once per file read."""
    from leader_elect.record.reader import member_files
    from leader_elect.record.replay import replay

    chains = member_files(RULES7_RUN)
    total = sum(file.stat().st_size for files in chains.values() for file in files)
    for run, expected in ((lambda cb: replay(RULES7_RUN, progress=cb), len(chains)),
                          (lambda cb: analyze(RULES7_RUN, progress=cb), sum(map(len, chains.values())))):
        seen: list[tuple[int, int]] = []
        run(lambda done, of, seen=seen: seen.append((done, of)))
        assert len(seen) == expected and all(of == total for _, of in seen)
        assert [done for done, _ in seen] == sorted(done for done, _ in seen) and seen[-1][0] == total


def killed_leader_run(run: Path, cut: bool, heard_until_s: float) -> Path:
    """a (ID 1) leads; its recording ends at 4 s. b (ID 2) hears a until ``heard_until_s``, names it
    stable until 5.3 s, elects, and leads from 6 s."""
    record_member(run, "a", 1, [(t, ["ep-b"], 1, True) for t in times(0, 4)], cut=cut)
    record_member(run, "b", 2, [(t, ["ep-a"] if t < heard_until_s else [], 1 if t < 5.3 else (None if t < 6 else 2),
                                 not 5.3 <= t < 6) for t in times(0, 8)])
    return run


def test_a_killed_member_lived_until_the_others_stopped_hearing_it(tmp_path: Path) -> None:
    """A kill -9 cuts the member's file at its last flush: it lived on while b still heard it (to 5 s),
    and b named it only while it lived and for less than the grace after, so no departed leader."""
    report = analyze(killed_leader_run(tmp_path / "run", cut=True, heard_until_s=5.0))
    assert report["notes"] and "cut" in report["notes"][0]
    assert report["safety"]["departed_stable_s"] == 0.0
    assert report["changes"][1]["t_s"] == pytest.approx(5.0, abs=0.02)  # M* became 2 when a died


def test_a_complete_recording_ends_where_its_member_left(tmp_path: Path) -> None:
    """The same run with a's file complete (it stopped, and recorded its stop): it left at 4 s, and b
    named it stable from the grace's end (4.7 s) to 5.3 s."""
    report = analyze(killed_leader_run(tmp_path / "run", cut=False, heard_until_s=5.0))
    assert report["safety"]["departed_stable_s"] == pytest.approx(0.6, abs=0.03)


def test_a_cut_member_lives_on_for_at_most_a_flush_and_a_gap(tmp_path: Path) -> None:
    """Were b to go on naming a among the neighbours it heard (to 7 s), a still died by CUT_TAIL_S
    after its last record: its departure is not hidden for longer than its records can be lost."""
    from leader_elect.record.analysis import CUT_TAIL_S

    report = analyze(killed_leader_run(tmp_path / "run", cut=True, heard_until_s=7.0))
    assert report["changes"][1]["t_s"] == pytest.approx(3.99 + CUT_TAIL_S, abs=0.03)
