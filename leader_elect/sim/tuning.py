"""The tuner: choose the excitation for a cluster by simulation, not by guesswork.

For a cluster of N members, diameter D and IDs up to max_id (and a design: the adaptive
momentum design by default, whose base push it searches, or the paper's constant), it simulates a
conservative reference topology: a spine (a path of D+1 members) with the other
members hung on its inner nodes, which gives inner nodes a high degree and so a small
gain k = kappa/|N_i|, and puts the leader at one end of the spine. Among candidate
amplitudes (largest first) it keeps the largest whose settled error stays under the
target for the worst ID level (M* = max_id - N + 1, the error being relative for the
paper's designs), and reports that error and the failover time after the leader 1
leaves and 2, at the far end, must take over (the slowest climb: ln 2 / h rounds).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..core import defaults, topology
from ..core.excitation import DEFAULT_MOMENTUM, Constant, Excitation
from ..core.scenario import Event, MemberSpec, Scenario
from . import graphs
from .arrays import simulate

TARGET_ERROR = 0.5


def momentum(base: float) -> Excitation:
    """The adaptive design with its default growth and ceiling; the tuner searches its base."""
    return replace(DEFAULT_MOMENTUM, base=base)


#: The designs the tuner searches, by name: each maps one amplitude to a design.
TUNABLE: dict[str, Callable[[float], Excitation]] = {"momentum": momentum, "constant": Constant}
CANDIDATES = tuple(float(f"{m}e{e}") for e in range(-1, -8, -1) for m in (5, 2, 1))


def spine_edges(n: int, diameter: int, rng: np.random.Generator) -> graphs.Edges:
    """Path 1..D+1 (the spine) plus members D+2..n hung on inner spine nodes 2..D."""
    if n < diameter + 1:
        raise ValueError(f"{n} members cannot have diameter {diameter}")
    edges = graphs.path(diameter + 1)
    inner = list(range(2, diameter + 1)) or [1]
    for v in range(diameter + 2, n + 1):
        edges.append((str(inner[int(rng.integers(0, len(inner)))]), str(v)))
    return edges


def _members(ids: list[float], structure: dict, excitation: Excitation, kappa: float, mu: float,
             x0: np.ndarray | None = None) -> tuple[MemberSpec, ...]:
    return tuple(
        MemberSpec(name, ids[i], mu, kappa / max(1, len(structure[name])), excitation,
                   None if x0 is None else float(x0[i]))
        for i, name in enumerate(sorted(structure, key=int))
    )


def settle(scenario: Scenario, max_horizon: int = 400_000) -> np.ndarray:
    """Run until the state stops moving (or max_horizon); returns the last state."""
    horizon = scenario.horizon
    while True:
        trajectory = simulate(Scenario(scenario.name, horizon, scenario.members, scenario.structure))
        tail = trajectory.x[-min(1000, horizon // 4):]
        if np.all(np.ptp(tail, axis=0) <= 1e-9 * np.max(tail)) or horizon >= max_horizon:
            return trajectory.x[-1]
        horizon *= 2


@dataclass(frozen=True)
class Tuning:
    members: int
    diameter: int
    max_id: int
    excitation: dict
    kappa: float
    settled_error: float
    failover_rounds: int | None
    target_error: float

    def to_dict(self) -> dict:
        return asdict(self)


def settled_error(n: int, diameter: int, max_id: int, excitation: Excitation, kappa: float = 0.9,
                  mu: float = 0.5, seed: int = 0) -> float:
    """Largest settled |x - M*| on the reference topology at the worst ID level."""
    rng = np.random.default_rng(seed)
    edges = spine_edges(n, diameter, rng)
    low = max(1, max_id - n + 1)
    ids = [low] + [int(v) for v in rng.permutation(np.arange(low + 1, low + n))]
    return settled_error_for([(edges, dict(zip(graphs.names(n), ids, strict=True)))], excitation, kappa, mu)


def failover_rounds(n: int, diameter: int, excitation: Excitation, kappa: float = defaults.KAPPA,
                    mu: float = defaults.MU, seed: int = 0, max_rounds: int = 2_000_000) -> int | None:
    """Rounds after leader 1 (spine end) leaves until every readout names 2 (far end) for good."""
    rng = np.random.default_rng(seed)
    names = graphs.names(n)
    structure = topology.from_edges(names, spine_edges(n, diameter, rng))
    ids = [1.0] + [float(v) for v in rng.permutation(np.arange(3, n + 2))]
    ids[diameter] = 2.0  # the far end of the spine takes over
    start = settle(Scenario("tune", 20_000, _members(ids, structure, excitation, kappa, mu), structure))
    rest = excitation.h(0, 1.0, 1.0)
    rounds_guess = 4 * int(math.log(2) / max(rest, 1e-12)) + 20 * diameter**2 + 1000
    horizon = min(max_rounds, rounds_guess)
    scenario = Scenario("failover", horizon, _members(ids, structure, excitation, kappa, mu, start), structure,
                        events=(Event(1, "leave", "1"),))
    trajectory = simulate(scenario)
    x = trajectory.x[:, 1:]
    wrong = np.flatnonzero(np.any(np.floor(x + defaults.READOUT_TOLERANCE) != 2, axis=1))
    if wrong.size and wrong[-1] == horizon - 1:
        return None
    return int(wrong[-1]) if wrong.size else 0


def settled_error_for(configurations: list[tuple[graphs.Edges, dict[str, int]]], excitation: Excitation,
                      kappa: float = defaults.KAPPA, mu: float = defaults.MU) -> float:
    """Largest settled |x - M*| of one excitation over several configurations (see below)."""
    worst = 0.0
    for edges, ids in configurations:
        structure = topology.from_edges(sorted(ids, key=int), edges)
        names = sorted(structure, key=int)
        members = _members([float(ids[n]) for n in names], structure, excitation, kappa, mu)
        state = settle(Scenario("tune", 20_000, members, structure))
        worst = max(worst, float(np.max(np.abs(state - min(ids.values())))))
    return worst


def largest_amplitude_for(configurations: list[tuple[graphs.Edges, dict[str, int]]], target: float = TARGET_ERROR,
                          kappa: float = defaults.KAPPA, mu: float = defaults.MU,
                          design: Callable[[float], Excitation] = Constant) -> tuple[Excitation, float]:
    """Largest amplitude whose settled error is under ``target`` in every configuration.

    A configuration is a topology and an ID per member name; give one for the cluster as
    it is and one for each state it must also read right in (after the leader left, ...).
    """
    for amplitude in CANDIDATES:
        excitation = design(amplitude)
        worst = settled_error_for(configurations, excitation, kappa, mu)
        if worst < target:
            return excitation, worst
    raise ValueError(f"no candidate amplitude down to {CANDIDATES[-1]:g} reaches an error under {target}")


def tune(n: int, diameter: int, max_id: int, kappa: float = 0.9, target: float = TARGET_ERROR,
         design: Callable[[float], Excitation] = Constant,
         progress: Callable[[str], None] | None = None) -> Tuning:
    """Largest candidate amplitude whose settled error is under ``target``; then its failover."""
    if n < 2 or diameter < 1 or max_id < n:
        raise ValueError("need members >= 2, diameter >= 1 and max-id >= members (IDs are distinct)")
    for amplitude in CANDIDATES:
        excitation = design(amplitude)
        error = settled_error(n, diameter, max_id, excitation, kappa)
        if progress is not None:
            progress(f"amplitude {amplitude:g}: settled error {error:.3g}")
        if error < target:
            rounds = failover_rounds(n, diameter, excitation, kappa)
            return Tuning(n, diameter, max_id, excitation.to_dict(), kappa, error, rounds, target)
    raise ValueError(f"no candidate amplitude down to {CANDIDATES[-1]:g} reaches an error under {target}")
