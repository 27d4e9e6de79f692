"""The adaptive (momentum) excitation: bounded, always exciting, and globally attractive."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import random_scenario, side_by_side

from leader_elect.core.config import MemberConfig
from leader_elect.core.errors import ParameterError
from leader_elect.core.excitation import DEFAULT_MOMENTUM, Momentum, excitation_from_dict, excitation_from_json
from leader_elect.core.member import Member
from leader_elect.core.protocol import Estimate
from leader_elect.core.rules import CURRENT_RULES
from leader_elect.sim import graphs
from leader_elect.sim.arrays import simulate
from leader_elect.sim.members import MemoryNet as Net

DESIGN = Momentum(base=5e-4, gain=1.2, ceiling=0.05)


def test_bounded_and_never_zero() -> None:
    assert excitation_from_json(DESIGN.to_json()) == DESIGN
    for x in (0.5, 1.0, 7.0, 1e6):
        at_rest = DESIGN.h(0, x, x)
        assert at_rest == pytest.approx(math.log1p(5e-4 / x))
        assert at_rest > 0
        assert DESIGN.h(0, x, x - 1e9) == DESIGN.ceiling  # a huge rise is capped
        assert DESIGN.h(0, x, x + 3.0) == at_rest  # falling: back to the base push
    assert DESIGN.h(0, 2.0, 1.9) == DESIGN.h(12345, 2.0, 1.9)  # it reads estimates, never the clock


@pytest.mark.parametrize("design", [DESIGN, DEFAULT_MOMENTUM])
def test_vectorised_equals_scalar(design: Momentum) -> None:
    evaluate = Momentum.batch_adaptive([design] * 6)
    x = np.array([0.5, 2.0, 40.0, 1e5, 3.0, 3.0])
    previous = np.array([0.5, 1.9, 41.0, 9.9e4, 3.0 - 1e-4, 3.0 - 2e-4])  # the last two: inside, beyond deadband
    expected = [design.h(0, a, b) for a, b in zip(x, previous, strict=True)]
    assert np.allclose(evaluate(x, previous), expected, rtol=1e-15, atol=0)


def test_the_deadband_ignores_a_creep_below_it_and_is_validated() -> None:
    x = 3.0
    at_rest = DEFAULT_MOMENTUM.h(0, x, x)
    assert DEFAULT_MOMENTUM.h(0, x, x - 0.4 * DEFAULT_MOMENTUM.base) == at_rest
    assert DEFAULT_MOMENTUM.h(0, x, x - 3 * DEFAULT_MOMENTUM.base) > at_rest
    assert excitation_from_dict({"kind": "momentum", "base": 3e-4, "gain": 1.15, "ceiling": 0.01}).deadband == 0.0
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(ParameterError, match="deadband"):
            Momentum(3e-4, 1.15, 0.01, bad)


RING_IDS = [3, 11, 1, 15, 7, 6, 4, 9, 8, 12, 16, 2, 13, 14, 10, 5]


def _ring_cluster(design: Momentum, rules: int = CURRENT_RULES) -> tuple[Net, dict[str, str]]:
    """16 members on a ring, IDs scattered, run until every readout is stable on 1."""
    names = graphs.names(16)
    net, endpoints = Net.from_edges(graphs.ring(16), dict(zip(names, RING_IDS, strict=True)), excitation=design,
                                    rules=rules)
    net.settle(1, limit=10_000, extra=0)
    return net, endpoints


@pytest.mark.parametrize(("deadband", "rules"), [(0.0, 2), (0.0, CURRENT_RULES), (DEFAULT_MOMENTUM.deadband, 2),
                                                 (DEFAULT_MOMENTUM.deadband, CURRENT_RULES)])
def test_a_restarted_member_that_is_not_the_leader_leaves_the_others_stable(deadband: float, rules: int) -> None:
    """Without the deadband the small creep of the settled profile grows into an overshoot, which the
    steadiness readout of rules 2 took for a climb; the confirmed readout of rules 3 does not."""
    net, endpoints = _ring_cluster(replace(DEFAULT_MOMENTUM, deadband=deadband), rules)
    victim = endpoints[str(RING_IDS.index(16) + 1)]
    gone = net.remove(victim)
    for _ in range(300):  # its neighbours drop it and the profile settles without it
        net.round()
    assert net.stable_on(1)
    net.add(Member(gone.config, gone.seeds))  # joins quietly, from what it hears
    others_unsettled = 0
    for _ in range(600):  # without the deadband, rules 2 was unsettled from round 11 to 356
        net.round()
        others_unsettled += not net.stable_on(1, but=victim)
    assert net.stable_on(1)
    if deadband or rules >= 3:
        assert others_unsettled == 0
    else:
        assert others_unsettled > 50


@pytest.mark.parametrize("design", [DESIGN, DEFAULT_MOMENTUM])
def test_global_attractiveness_from_any_state(design: Momentum) -> None:
    """Theorem 1 claim 1, and a right readout, for the adaptive design from adversarial starts: every start
    and seed, run side by side (conftest.side_by_side)."""
    cases = [(start, seed) for start in ("below", "above", "consensual", "random") for seed in (21, 22, 23)]
    scenarios = [random_scenario(np.random.default_rng(seed), design, start=start, horizon=6000)
                 for start, seed in cases]
    union, columns = side_by_side(scenarios)
    x = simulate(union).x
    for case, scenario, where in zip(cases, scenarios, columns, strict=True):
        mstar = min(m.M for m in scenario.members)
        tail = x[-500:, where]
        assert np.all(tail >= mstar - 1e-9), case
        holders = [i for i, m in enumerate(scenario.members) if m.M == mstar]
        assert np.all(tail[:, holders] == mstar), case
        assert np.all(np.floor(tail + 1e-9) == mstar), (case, float(np.max(tail - mstar)))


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
