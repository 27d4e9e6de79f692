"""The vectorised simulator against the scalar reference law, member by member."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_scenario, side_by_side

from leader_elect.core import law
from leader_elect.core.excitation import Constant, HalfWaveSine, Harmonic, RectifiedSine, SquareWave
from leader_elect.sim.arrays import DENSE_LIMIT, ExcitationBank, simulate


def _scalar_run(scenario, law_name: str, steps: int) -> np.ndarray:  # noqa: ANN001
    members = list(scenario.members)
    x = {m.name: (m.M if law_name == "max-consensus" else m.initial_estimate) for m in members}
    rows = [np.array([x[m.name] for m in members])]
    for t in range(steps - 1):
        new = {}
        for m in members:
            heard = [x[j] for j in sorted(scenario.structure[m.name])]
            if law_name == "excited":
                new[m.name] = law.excited_update(x[m.name], heard, m.M, m.mu, m.k, m.h.value(t))
            else:
                new[m.name] = law.max_consensus_update(x[m.name], heard, m.M)
        x = new
        rows.append(np.array([x[m.name] for m in members]))
    return np.array(rows)


@pytest.mark.parametrize("law_name", ["excited", "max-consensus"])
@pytest.mark.parametrize("n", [12, DENSE_LIMIT + 20])
def test_vectorised_matches_scalar_reference(law_name: str, n: int) -> None:
    rng = np.random.default_rng(n)
    signals = [Constant(2e-3), SquareWave(5e-3, 7, 0.4), RectifiedSine(3e-3, 11)] * n
    scenario = random_scenario(rng, signals[:n], start="random", horizon=300, n=n)
    fast = simulate(scenario, law_name)  # type: ignore[arg-type]
    slow = _scalar_run(scenario, law_name, 300)
    assert np.allclose(fast.x, slow, rtol=1e-12, atol=1e-12)


def test_absent_members_are_nan_and_joiners_start_at_their_value() -> None:
    from leader_elect.core.scenario import scenario_from_dict

    data = {
        "horizon": 50,
        "defaults": {"mu": 0.5, "k": 0.5, "h": {"kind": "constant", "amplitude": 0.01}},
        "members": [{"name": "a", "M": 5}, {"name": "b", "M": 9}],
        "topology": {"edges": [["a", "b"]]},
        "events": [
            {"t": 10, "kind": "join", "name": "c", "M": 3, "x0": 42, "links": ["b"]},
            {"t": 30, "kind": "leave", "member": "a"},
        ],
    }
    trajectory = simulate(scenario_from_dict(data))
    c, a = trajectory.names.index("c"), trajectory.names.index("a")
    assert np.all(np.isnan(trajectory.x[:10, c])) and trajectory.x[10, c] == 42
    assert np.all(np.isnan(trajectory.x[30:, a])) and not np.isnan(trajectory.x[29, a])
    assert np.all(trajectory.mstar[10:, c] == 3) and np.all(trajectory.mstar[:10, a] == 5)


@pytest.mark.parametrize("signals", [
    [Constant(2e-3), None, Constant(1e-4)],
    [SquareWave(5e-3, 7, 0.4), RectifiedSine(3e-3, 11), None, HalfWaveSine(2e-3, 13), Harmonic(1.5), Constant(1e-3)],
], ids=["constant", "every-clock-driven-design"])
def test_a_block_of_gains_is_exactly_the_gains_one_iteration_at_a_time(signals: list) -> None:
    """The simulator evaluates clock-driven excitations a block of iterations at once: the same bits."""
    bank = ExcitationBank(signals)
    block = bank.gains(995, 1400)
    one_by_one = np.array([bank.gain(t) for t in range(995, 1400)])
    assert block.shape == one_by_one.shape and np.array_equal(block, one_by_one)


def test_scenarios_side_by_side_run_as_each_runs_alone() -> None:
    """The theorem tests run several scenarios as one (conftest.side_by_side): each as if alone."""
    scenarios = [random_scenario(np.random.default_rng(seed), SquareWave(5e-3, 7, 0.4), start=start, horizon=3000)
                 for seed, start in ((1, "below"), (2, "above"), (3, "random"))]
    union, columns = side_by_side(scenarios)
    together = simulate(union).x
    for scenario, where in zip(scenarios, columns, strict=True):
        assert np.allclose(together[:, where], simulate(scenario).x, rtol=1e-12, atol=1e-12)
