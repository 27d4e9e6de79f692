"""Unit tests of the scalar law, its rules, and the excitation designs."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from leader_elect.core import law
from leader_elect.core.errors import ParameterError
from leader_elect.core.excitation import (
    DESIGNS,
    Constant,
    HalfWaveSine,
    Harmonic,
    RectifiedSine,
    SquareWave,
    excitation_from_dict,
    excitation_from_json,
)


def test_excited_update_follows_equation_s_xi() -> None:
    x, nbrs, M, mu, k, h = 5.0, [6.0, 8.0], 10.0, 0.5, 0.25, 0.01
    expected = math.exp(h) * x + k * ((6 - 5) + (8 - 5))
    assert law.excited_update(x, nbrs, M, mu, k, h) == expected
    assert law.excited_update(9.9, [20.0], 10.0, 0.5, 0.5, 0.1) == 10.0  # clipped at M_i
    assert law.excited_update(1.0, [-100.0], 10.0, 0.5, 0.5, 0.0) == 0.5  # clipped at mu_i


def test_max_consensus_update() -> None:
    assert law.max_consensus_update(5.0, [3.0, 7.0], 10.0) == 3.0
    assert law.max_consensus_update(5.0, [], 4.0) == 4.0


@pytest.mark.parametrize(
    ("M", "mu", "fragment"),
    [(-1.0, 0.5, "negative"), (10.0, 0.0, "mu = 0.0 must be > 0"), (10.0, -1.0, "must be > 0"),
     (1.0, 2.0, "exceeds M"), (math.nan, 0.5, "not finite"), (10.0, math.inf, "not finite")],
)
def test_value_rules_name_member_and_rule(M: float, mu: float, fragment: str) -> None:
    with pytest.raises(ParameterError) as error:
        law.check_value_bounds("7", M, mu)
    assert "member '7'" in str(error.value) and fragment in str(error.value)


def test_gain_rule() -> None:
    law.check_gain("a", 0.5, 2)
    law.check_gain("a", 1 / 3, 3)
    law.check_gain("a", 0.3333333333333333, 3)
    for bad in (0.0, -0.1, 0.51):
        with pytest.raises(ParameterError, match="inq.ki_1"):
            law.check_gain("a", bad, 2)


def test_square_wave_uses_the_standard_mod() -> None:
    wave = SquareWave(1.0, 10, 0.5)
    assert [wave.value(t) for t in range(20)] == ([0.0] * 5 + [1.0] * 5) * 2
    three = SquareWave(2.0, 5, 0.3)  # on iff t mod 5 >= 3.5
    assert [three.value(t) for t in range(10)] == [0, 0, 0, 0, 2, 0, 0, 0, 0, 2]


def test_paper_agent_6_is_identically_zero_and_others_are_not() -> None:
    assert SquareWave(25e-4, 7, 0.1).is_identically_zero()
    assert not SquareWave(1e-3, 5, 0.4).is_identically_zero()
    assert Constant(0.0).is_identically_zero()
    assert not RectifiedSine(1.0, 4).is_identically_zero()
    assert RectifiedSine(1.0, 1).is_identically_zero()  # sin(pi t) = 0 at every integer t
    assert HalfWaveSine(1.0, 2).is_identically_zero()  # sin(pi t) again


@pytest.mark.parametrize(
    "signal",
    [Constant(1e-3), RectifiedSine(2e-3, 12.5), HalfWaveSine(1e-3, 9), SquareWave(1e-3, 15, 0.2), Harmonic(1.0)],
)
def test_designs_round_trip_and_batch_agrees_with_scalar(signal) -> None:  # noqa: ANN001
    assert excitation_from_json(signal.to_json()) == signal
    assert excitation_from_dict(tomllib.loads(f"h = {signal.to_toml()}")["h"]) == signal
    assert json.loads(signal.to_json())["kind"] == signal.kind
    batch = type(signal).batch([signal, signal])
    for t in (0, 1, 7, 123, 10**6 + 3):
        assert np.allclose(batch(t), [signal.value(t)] * 2, rtol=1e-12, atol=0)
        assert signal.value(t) >= 0


def test_bad_designs_are_refused() -> None:
    with pytest.raises(ParameterError, match="h_i"):
        Constant(-1.0)
    with pytest.raises(ParameterError, match="duty"):
        SquareWave(1.0, 5, 1.5)
    with pytest.raises(ParameterError, match="unknown excitation kind"):
        excitation_from_dict({"kind": "triangle"})
    with pytest.raises(ParameterError, match="unknown field"):
        excitation_from_dict({"kind": "constant", "amplitude": 1e-3, "phase": 2})
    with pytest.raises(ParameterError, match="missing"):
        excitation_from_dict({"kind": "square", "amplitude": 1e-3})
    with pytest.raises(ParameterError, match="finite"):
        excitation_from_dict({"kind": "constant", "amplitude": math.nan})
    assert set(DESIGNS) == {"constant", "rectified-sine", "half-wave-sine", "square", "harmonic", "momentum"}


def test_one_interface_for_every_design() -> None:
    """h(t, x, previous): clock-driven designs read t only, the momentum design its estimates only."""
    from leader_elect.core.excitation import DEFAULT_MOMENTUM, Constant, SquareWave

    for design in (Constant(5e-3), SquareWave(2.0, 10, 0.5)):
        assert [design.h(t, 3.0, 2.0) for t in range(12)] == [design.value(t) for t in range(12)]
        assert design.h(4, 3.0, 2.0) == design.h(4, 50.0, 1.0)
    assert DEFAULT_MOMENTUM.h(0, 3.0, 2.9) == DEFAULT_MOMENTUM.h(777, 3.0, 2.9) > DEFAULT_MOMENTUM.h(0, 3.0, 3.0)
