"""The paper's two scenarios, through the real CLI and the shipped scenario files."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from paper_reference import scenario_1

from leader_elect.core.scenario import load_scenario
from leader_elect.sim.arrays import simulate
from leader_elect.sim.settling import segments

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_1 = ROOT / "leader_elect" / "shipped" / "paper-scenario-1.toml"
SCENARIO_2 = ROOT / "leader_elect" / "shipped" / "paper-scenario-2.toml"


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "leader_elect", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.processes
@pytest.mark.parametrize("law", ["excited", "max-consensus"])
def test_scenario_1_csv_matches_independent_implementation(tmp_path: Path, law: str) -> None:
    out = tmp_path / "s1.csv"
    result = run_cli("simulate", str(SCENARIO_1), "--law", law, "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "member '6'" in result.stderr and "identically zero" in result.stderr
    reference = scenario_1(law)
    with open(out, newline="") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == ["t", "member", "x", "M", "mstar"]
        seen = 0
        for row in reader:
            x, M, mstar = reference[(int(row["t"]), int(row["member"]))]
            assert abs(float(row["x"]) - x) <= 1e-9, row
            assert float(row["M"]) == M and float(row["mstar"]) == mstar, row
            seen += 1
    assert seen == len(reference)


def test_scenario_1_excited_tracks_and_max_consensus_fails_from_1500() -> None:
    scenario = load_scenario(SCENARIO_1)
    excited = segments(simulate(scenario, "excited"))
    baseline = segments(simulate(scenario, "max-consensus"))
    assert [s.start for s in excited] == [0, 500, 1500, 5000]
    assert [s.mstar for s in excited] == [10, 7, 11, 8]
    assert all(s.settle_iterations is not None for s in excited)
    assert all(s.final_error < 0.1 for s in excited)
    assert [s.settle_iterations is not None for s in baseline] == [True, True, False, False]


def _climb(trajectory, segment) -> int:  # noqa: ANN001
    """Iterations after a rise of M* until the slowest estimate is within 1% below it for good."""
    columns = [i for i, n in enumerate(trajectory.networks) if n == segment.network]
    lowest = np.min(trajectory.x[segment.start:segment.end, columns], axis=1)
    below = np.flatnonzero(lowest < 0.99 * segment.mstar)
    return int(below[-1] + 1) if below.size else 0


def test_scenario_2_square_is_uniform_and_harmonic_slows_down_but_ends_closer() -> None:
    trajectory = simulate(load_scenario(SCENARIO_2))
    result = segments(trajectory)
    square = [s for s in result if s.network == "square"]
    harmonic = [s for s in result if s.network == "harmonic"]
    assert [s.mstar for s in square] == [3, 6, 9, 12, 15] == [s.mstar for s in harmonic]
    # The rises 3 -> 6, 6 -> 9, 9 -> 12: per unit of ln(new/old) the square waves climb at one rate.
    square_rates = [_climb(trajectory, s) / np.log(s.mstar / s.previous_mstar) for s in square[1:4]]
    harmonic_times = [_climb(trajectory, s) for s in harmonic[1:4]]
    assert max(square_rates) / min(square_rates) < 1.3, square_rates
    assert harmonic_times[0] < harmonic_times[1] < harmonic_times[2], harmonic_times
    # The long M* = 12 stretch (t = 35000 .. 150000): the harmonic network ends closer.
    assert harmonic[3].final_error < square[3].final_error / 10, (harmonic[3], square[3])


@pytest.mark.processes
def test_simulate_json_summary_and_plot(tmp_path: Path) -> None:
    plot = tmp_path / "s1.png"
    result = run_cli("simulate", str(SCENARIO_1), "--json", "--plot", str(plot))
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert [c["mstar"] for c in summary["changes"]] == [10, 7, 11, 8]
    assert all(c["settle_iterations"] is not None for c in summary["changes"])
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
