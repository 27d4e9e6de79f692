"""The adaptive (momentum) excitation: bounded, always exciting, and globally attractive."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import random_scenario

from leader_elect.excitation import Momentum, excitation_from_json
from leader_elect.member import Member, MemberConfig
from leader_elect.protocol import Estimate
from leader_elect.simulator import simulate

DESIGN = Momentum(base=5e-4, gain=1.2, ceiling=0.05)


def test_bounded_and_never_zero() -> None:
    assert excitation_from_json(DESIGN.to_json()) == DESIGN
    for x in (0.5, 1.0, 7.0, 1e6):
        at_rest = DESIGN.adaptive(x, x, 0.0)
        assert at_rest == pytest.approx(math.log1p(5e-4 / x))
        assert at_rest > 0
        assert DESIGN.adaptive(x, x - 1e9, 0.0) == DESIGN.ceiling  # a huge rise is capped
        assert DESIGN.adaptive(x, x + 3.0, 0.0) == at_rest  # falling: back to the base push
    with pytest.raises(TypeError):
        DESIGN.value(3)


def test_vectorised_equals_scalar() -> None:
    evaluate = Momentum.batch_adaptive([DESIGN] * 4)
    x = np.array([0.5, 2.0, 40.0, 1e5])
    previous = np.array([0.5, 1.9, 41.0, 9.9e4])
    expected = [DESIGN.adaptive(a, b, 0.0) for a, b in zip(x, previous, strict=True)]
    assert np.allclose(evaluate(x, previous, np.zeros(4)), expected, rtol=1e-15, atol=0)


@pytest.mark.parametrize("start", ["below", "above", "consensual", "random"])
@pytest.mark.parametrize("seed", [21, 22, 23])
def test_global_attractiveness_from_any_state(start: str, seed: int) -> None:
    """Theorem 1 claim 1, and a right readout, for the adaptive design from adversarial starts."""
    rng = np.random.default_rng(seed)
    scenario = random_scenario(rng, DESIGN, start=start, horizon=6000)
    trajectory = simulate(scenario)
    mstar = min(m.M for m in scenario.members)
    tail = trajectory.x[-500:]
    assert np.all(tail >= mstar - 1e-9)
    holders = [i for i, m in enumerate(scenario.members) if m.M == mstar]
    assert np.all(tail[:, holders] == mstar)
    assert np.all(np.floor(tail + 1e-9) == mstar), float(np.max(tail - mstar))


def test_member_with_momentum_is_deterministic_and_climbs_fast() -> None:
    def run() -> list[float]:
        member = Member(MemberConfig(50, "tcp://127.0.0.1:1", excitation=DESIGN, window=40, initial_estimate=2.0))
        trace = []
        for _ in range(400):
            member.receive(Estimate(60, "tcp://127.0.0.1:2", 1, member.x))  # a neighbour that follows us
            member.tick()
            trace.append(member.x)
        return trace

    first, second = run(), run()
    assert first == second
    assert first[-1] == 50.0  # from 2 to its own ID 50 within 400 ticks (ln(25)/5e-4 = 6438 at rest)
