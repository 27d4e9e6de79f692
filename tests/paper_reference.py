"""An independent plain-Python implementation of the paper's Scenario 1 (Section 5.1).

Written from the paper's text alone, sharing no code with leader_elect, so the
simulator and scenario file can be checked against it. Neighbourhoods are the
captions of Figure 1 verbatim; square waves use t mod T = t - T floor(t/T).
"""

from __future__ import annotations

import math

SQUARE = {  # agent: (T, A, rho)
    1: (15, 1e-3, 0.2), 2: (10, 5e-4, 0.5), 3: (5, 1e-3, 0.3), 4: (10, 5e-4, 0.5),
    5: (5, 1e-3, 0.4), 6: (7, 25e-4, 0.1),
}
K = {1: 0.1, 2: 0.08, 3: 0.05, 4: 0.09, 5: 0.07, 6: 0.1}
MU = 0.5
HOODS = {
    "a": {1: {1, 3, 4}, 2: {2, 3, 4}, 3: {1, 2, 3}, 4: {1, 2, 4}},
    "b": {1: {1, 3, 4}, 2: {2, 4}, 3: {1, 3, 5, 6}, 4: {1, 2, 4, 5}, 5: {3, 4, 5}, 6: {3, 6}},
    "c": {1: {1, 4}, 4: {1, 4, 5, 6}, 5: {4, 5}, 6: {4, 6}},
}


def h(agent: int, t: int) -> float:
    T, A, rho = SQUARE[agent]
    return A if (t - T * math.floor(t / T)) >= (1 - rho) * T else 0.0


def scenario_1(law: str = "excited", horizon: int = 8000) -> dict[tuple[int, int], tuple[float, float, float]]:
    """Map (t, agent) -> (x, M, M*) for every agent present at t."""
    M = {1: 10.0, 2: 12.0, 3: 13.0, 4: 13.0}
    hood = HOODS["a"]
    x = dict(M)
    rows = {}
    for t in range(horizon):
        if t == 500:
            M.update({5: 7.0, 6: 11.0, 1: 11.0, 3: 13.0})
            x.update({5: 7.0, 6: 11.0})
            hood = HOODS["b"]
        if t == 1500:
            for gone in (2, 3):
                del M[gone], x[gone]
            M.update({1: 12.0, 4: 16.0, 5: 11.0, 6: 16.0})
            hood = HOODS["c"]
        if t == 5000:
            M[4] = 8.0
        mstar = min(M.values())
        for agent in x:
            rows[(t, agent)] = (x[agent], M[agent], mstar)
        if law == "excited":
            x = {i: min(max(math.exp(h(i, t)) * x[i] + K[i] * sum(x[j] - x[i] for j in hood[i]), MU), M[i])
                 for i in x}
        else:
            x = {i: min(M[i], min(x[j] for j in hood[i])) for i in x}
    return rows
