"""Theorem 1 of the paper, claim by claim, on random connected graphs.

Random admissible parameters (0 < k_i <= 1/|N_i|, 0 < mu_i <= M*) and random
initial states below M*, above it and consensual. Seeds are fixed, so a failure
is reproducible; several seeds per claim keep one lucky graph from passing it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import random_scenario, side_by_side

from leader_elect.core.excitation import Constant, Harmonic, SquareWave
from leader_elect.core.scenario import Event, Scenario
from leader_elect.sim.arrays import simulate

STARTS = ["below", "above", "consensual"]


def _mstar(scenario: Scenario) -> float:
    return min(m.M for m in scenario.members)


def _holders(scenario: Scenario, trajectory) -> list[int]:  # noqa: ANN001
    mstar = _mstar(scenario)
    return [i for i, m in enumerate(scenario.members) if m.M == mstar]


@pytest.mark.parametrize("start", STARTS)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_claim1_finite_time_lower_bound_and_holders_exact(start: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    scenario = random_scenario(rng, Constant(0.02), start=start, horizon=4000)
    trajectory = simulate(scenario)
    mstar = _mstar(scenario)
    tail = trajectory.x[-500:]
    assert np.all(tail >= mstar - 1e-9 * mstar), "some estimate stays below M*"
    for i in _holders(scenario, trajectory):
        assert np.all(tail[:, i] == mstar), "a minimum holder is not pinned at exactly M*"


def test_claim2_error_shrinks_with_amplitude() -> None:
    """For every start and seed (run side by side: conftest.side_by_side) the settled error shrinks with h."""
    cases = [(start, seed) for start in STARTS for seed in (4, 5)]
    errors: dict[tuple[str, int], list[float]] = {case: [] for case in cases}
    for amplitude in (3e-2, 3e-3, 3e-4):
        scenarios = [random_scenario(np.random.default_rng(seed), Constant(amplitude), start=start,
                                     horizon=int(12 / amplitude) + 2000) for start, seed in cases]
        union, columns = side_by_side(scenarios)
        x = simulate(union).x
        for case, scenario, where in zip(cases, scenarios, columns, strict=True):
            errors[case].append(float(np.max(np.abs(x[-200:, where] - _mstar(scenario)))))
    for case, (large, middle, small) in errors.items():
        assert large > middle > small, (case, errors[case])
        assert small < 0.05 * large, (case, errors[case])


def _time_to_band(trajectory, mstar: float, band: float) -> int:  # noqa: ANN001
    """Iterations until every estimate has climbed to within ``band`` below M* for good."""
    lowest = np.min(trajectory.x, axis=1)
    outside = np.flatnonzero(lowest < (1 - band) * mstar)
    return int(outside[-1] + 1) if outside.size else 0


def _square_waves(rng: np.random.Generator, n: int) -> list:
    return [SquareWave(float(rng.uniform(5e-3, 2e-2)), int(rng.integers(3, 16)), float(rng.uniform(0.3, 1.0)))
            for _ in range(n)]


@pytest.mark.parametrize("seed", [6, 7, 8])
def test_claims3_and_4_periodic_convergence_time_does_not_depend_on_start(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 10
    signals = _square_waves(rng, n)
    scenario = random_scenario(rng, signals, start="below", horizon=6000, n=n)
    mstar = _mstar(scenario)
    longest_period = max(int(s.period) for s in signals)
    times = [_time_to_band(simulate(scenario, t_offset=offset), mstar, 0.05) for offset in (0, 10_007, 1_000_003)]
    assert times[0] < scenario.horizon - 1000, "did not converge at all"
    assert max(times) - min(times) <= 2 * longest_period, times


def test_harmonic_convergence_time_grows_with_start() -> None:
    """The contrast to claims 3/4: h = 1/(1+t) is not uniformly exciting."""
    rng = np.random.default_rng(9)
    scenario = random_scenario(rng, Harmonic(1.0), start="below", horizon=40_000, n=8)
    mstar = _mstar(scenario)
    times = [_time_to_band(simulate(scenario, t_offset=offset), mstar, 0.05) for offset in (0, 1000, 4000)]
    assert times[0] < times[1] < times[2], times


def test_claim5_harmonic_converges_exactly() -> None:
    """For every start and seed (run side by side: conftest.side_by_side), slowly but to M* itself."""
    cases = [(start, seed) for start in STARTS for seed in (10, 11)]
    scenarios = []
    for start, seed in cases:
        rng = np.random.default_rng(seed)
        scenarios.append(random_scenario(rng, Harmonic(float(rng.uniform(0.5, 2.0))), start=start, horizon=100_000))
    union, columns = side_by_side(scenarios)
    x = simulate(union).x
    for case, scenario, where in zip(cases, scenarios, columns, strict=True):
        error = np.max(np.abs(x[:, where] - _mstar(scenario)), axis=1)
        assert error[-1] < 1e-3 * _mstar(scenario), case
        assert error[-1] < error[25_000] < error[5_000], case


def test_max_consensus_fails_after_an_increase() -> None:
    for seed in range(12, 16):
        rng = np.random.default_rng(seed)
        base = random_scenario(rng, Constant(3e-4), start="random", horizon=14000)
        holder = min(base.members, key=lambda m: m.M)
        second = sorted(m.M for m in base.members)[1]
        raised = dataclasses.replace(base, events=(Event(1000, "set", holder.name, changes={"M": second + 5}),))
        stuck = simulate(raised, "max-consensus")
        assert np.all(stuck.x[-1] == holder.M), "max-consensus should stay at the old minimum"
        tracked = simulate(raised, "excited")
        assert np.all(tracked.x[-1] >= second - 1e-9), "the excited law should climb to the new M*"
        assert np.all(tracked.x[-1] < 1.1 * second), "the excited law should settle near the new M*"
