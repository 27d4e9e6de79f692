"""The paper's update law (eq. s.xi), the Max-Consensus baseline, and their rules.

Scalar reference implementation: one member, one step. The member state machine
uses it directly; the vectorised simulator implements the same arithmetic on
arrays and is tested against it.

    x_i+ = clip( exp(h_i(t)) x_i + k_i sum_{j in [i]} (x_j - x_i),  mu_i, M_i )

The sum over [i] includes i itself, whose term is zero, so only the neighbours
[i] minus i contribute.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from .errors import ParameterError

#: Relative slack when checking k_i <= 1/|N_i|, so that k = 1/3 written as
#: 0.3333333333333333 is accepted.
GAIN_TOLERANCE = 1e-12


def clip(value: float, low: float, high: float) -> float:
    """The paper's projection onto [low, high]: min(max(value, low), high)."""
    return min(max(value, low), high)


def excited_update(x: float, neighbours: Iterable[float], M: float, mu: float, k: float, h: float) -> float:
    """One step of eq. s.xi for one member, given its neighbours' estimates."""
    total = 0.0
    for xj in neighbours:
        total += xj - x
    return clip(math.exp(h) * x + k * total, mu, M)


def max_consensus_update(x: float, neighbours: Iterable[float], M: float) -> float:
    """Baseline (paper eq. 3 with the own value M_i): min(M_i, min over [i] of x_j)."""
    return min(M, x, *neighbours)


def gain_bound(neighbour_count: int) -> float:
    """Largest admissible k_i for a member with that many neighbours (eq. inq.ki_1)."""
    return math.inf if neighbour_count == 0 else 1.0 / neighbour_count


def _check_number(name: str, value: object, member: str | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name} must be a number, got {value!r}", member)
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(f"{name} = {value!r} is not finite", member)
    return number


def check_value_bounds(member: str | None, M: object, mu: object) -> None:
    """M_i >= 0 finite, 0 < mu_i <= M_i (paper Sec. 3.2, Assumption 2)."""
    m = _check_number("M", M, member)
    lower = _check_number("mu", mu, member)
    if m < 0:
        raise ParameterError(f"M = {M!r} is negative (paper requires M_i >= 0)", member)
    if lower <= 0:
        raise ParameterError(f"mu = {mu!r} must be > 0 (paper Assumption 2: mu_i > 0)", member)
    if lower > m:
        raise ParameterError(f"mu = {mu!r} exceeds M = {M!r} (the interval [mu_i, M_i] is empty)", member)


def check_gain(member: str | None, k: object, neighbour_count: int) -> None:
    """0 < k_i <= 1/|[i] minus i| (paper eq. inq.ki_1)."""
    gain = _check_number("k", k, member)
    bound = gain_bound(neighbour_count)
    if gain <= 0 or gain > bound * (1 + GAIN_TOLERANCE):
        shown = "inf" if math.isinf(bound) else f"1/{neighbour_count} = {bound:.6g}"
        raise ParameterError(
            f"k = {k!r} is outside (0, 1/|[i] minus i|] = (0, {shown}] with {neighbour_count} neighbour(s) "
            "(paper eq. inq.ki_1)",
            member,
        )


def check_estimate(member: str | None, x: object) -> None:
    """An estimate must be a finite number (any finite value: the law is global)."""
    _check_number("x", x, member)
