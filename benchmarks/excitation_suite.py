"""Excitation designs compared on one suite of synchronous-round cases (fixed seeds).

Topologies: ring 16, path 16, grid 8x8, random geometric 64, random 4-regular 256, star of
4 paths of 8. IDs: dense 1..n, scattered in 1..1000, scattered in 1..10^6. Cases: from the
converged state, the leader leaves (M* rises), a lower ID joins (M* falls), the leader
raises its ID; and, with no event, starts at random, all at mu, all at 10 x max ID.
Designs: the paper's constant and square-wave designs at their best amplitude for each case
(searched over a grid: fewest rounds with a right readout), the paper's harmonic design,
and the momentum design (leader_elect.excitation.Momentum) with its one default setting.

Per case and design: rounds until every member's readout floor(x + 1e-9) names M* and keeps
naming it (for ``--hold`` rounds; ">H" if not within the horizon), the largest |x - M*|
once settled (over the second half of the hold window), and the rounds as a multiple of
the diameter D (the physical floor).
Prints a table and the medians; asserts nothing.

    python benchmarks/excitation_suite.py [--horizon 20000] [--hold 1000] [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from leader_elect import graphs, topology
from leader_elect.excitation import Constant, Excitation, Harmonic, Momentum, SquareWave
from leader_elect.scenario import MemberSpec, Phase
from leader_elect.simulator import phase_arrays

MU, KAPPA = 0.5, 0.9
DEFAULT_MOMENTUM = Momentum(base=5e-4, gain=1.2, ceiling=0.05)
AMPLITUDES = (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)


@dataclass
class Case:
    topology: str
    scale: str
    kind: str
    names: list[str]
    edges_before: graphs.Edges
    ids_before: dict[str, int] | None
    edges_after: graphs.Edges
    ids_after: dict[str, int]
    start: str  # converged | random | mu | high
    diameter: int


def topologies(rng: np.random.Generator) -> dict[str, graphs.Edges]:
    return {"ring16": graphs.ring(16), "path16": graphs.path(16), "grid8x8": graphs.grid(8, 8),
            "rgg64": graphs.random_geometric(64, rng), "reg4-256": graphs.random_regular(256, 4, rng),
            "star4x8": graphs.star_of_paths(4, 8)}


def _structure(names: list[str], edges: graphs.Edges) -> dict[str, frozenset[str]]:
    return topology.from_edges(names, edges)


def _non_cut(names: list[str], edges: graphs.Edges, rng: np.random.Generator) -> str:
    """A member whose leaving keeps the rest connected (so the case has one right answer)."""
    for candidate in rng.permutation(names):
        rest = [n for n in names if n != candidate]
        kept = [e for e in edges if candidate not in e]
        if topology.is_connected_from(_structure(rest, kept), rest[:1]):
            return str(candidate)
    raise ValueError("no member can leave without splitting the network")


def build_cases(seed: int = 1) -> list[Case]:
    rng = np.random.default_rng(seed)
    cases = []
    for name, edges in topologies(rng).items():
        n = max(max(int(a), int(b)) for a, b in edges)
        names = graphs.names(n)
        diameter = topology.diameter(_structure(names, edges))
        for scale, top in (("dense", n), ("1e3", 1000), ("1e6", 10**6)):
            values = rng.permutation(np.arange(1, n + 1)) if scale == "dense" else \
                rng.choice(np.arange(2, top + 1), size=n, replace=False)
            ids = {nm: int(v) for nm, v in zip(names, values, strict=True)}
            leaver = _non_cut(names, edges, rng)
            lowest = min(ids, key=ids.get)  # type: ignore[arg-type]
            ids[leaver], ids[lowest] = ids[lowest], ids[leaver]  # the leader can leave cleanly
            rest = [m for m in names if m != leaver]
            after_leave = {m: ids[m] for m in rest}
            kept = [e for e in edges if leaver not in e]
            cases.append(Case(name, scale, "leader leaves", names, edges, ids, kept, after_leave, "converged",
                              diameter))
            # A lower ID joins: the leaver's seat is taken by a newcomer with ID 1, below everyone
            # (the others hold 2.. in every scale, the leaver having held the minimum).
            joined = after_leave | {leaver: 1}
            cases.append(Case(name, scale, "lower joins", names, kept, after_leave, edges, joined, "converged",
                              diameter))
            raised = dict(ids)
            raised[leaver] = max(ids.values()) + 1
            cases.append(Case(name, scale, "leader raises", names, edges, ids, edges, raised, "converged",
                              diameter))
            for start in ("random", "mu", "high"):
                cases.append(Case(name, scale, f"start {start}", names, edges, None, edges, ids, start, diameter))
    return cases


class Network:
    """The arrays of one configuration, stepped round by round with early stopping."""

    def __init__(self, names: list[str], edges: graphs.Edges, ids: dict[str, int], design: Excitation) -> None:
        structure = _structure(list(ids), [e for e in edges if e[0] in ids and e[1] in ids])
        members = {m: MemberSpec(m, float(ids[m]), MU, None, design, kappa=KAPPA) for m in ids}
        self.index = {m: i for i, m in enumerate(names)}
        phase = Phase(0, members, structure, {}, frozenset())
        self.arrays = phase_arrays(phase, self.index)
        self.present = self.arrays.present
        self.mstar = float(min(ids.values()))

    def run(self, x: np.ndarray, horizon: int, hold: int | None = None) -> tuple[np.ndarray, int | None, float]:
        """Step until the readout is right for ``hold`` rounds (or, with hold None, the state rests)."""
        previous = x.copy()
        right_since: int | None = None
        worst = 0.0
        for t in range(horizon):
            x, previous = self.arrays.excited_step(x, t, previous), x
            error = np.abs(x[self.present] - self.mstar)
            if hold is None:
                if np.max(np.abs(x - previous)) <= 1e-12 * max(1.0, self.mstar):
                    return x, t, 0.0
                continue
            right = bool(np.all(np.floor(x[self.present] + 1e-9) == self.mstar))
            if right:
                if right_since is None:
                    right_since, worst = t + 1, 0.0
                if t + 1 - right_since >= hold // 2:  # settled: the second half of the hold window
                    worst = max(worst, float(np.max(error)))
                if t + 1 - right_since >= hold:
                    return x, right_since, worst
            else:
                right_since = None
        return x, None, worst


def run_case(case: Case, design: Excitation, horizon: int, hold: int) -> tuple[int | None, float]:
    n = len(case.names)
    rng = np.random.default_rng(zlib.crc32(f"{case.topology}/{case.scale}/{case.kind}".encode()))  # stable seed
    after = Network(case.names, case.edges_after, case.ids_after, design)
    if case.start == "converged":
        before = Network(case.names, case.edges_before, case.ids_before or {}, design)
        x0 = np.array([float(case.ids_before.get(m, 0.0)) for m in case.names])  # type: ignore[union-attr]
        x, _, _ = before.run(x0, 60_000)
        for m, i in after.index.items():  # a joiner starts at its own ID; a leaver is gone
            if m not in (case.ids_before or {}):
                x[i] = float(case.ids_after[m])
        x = np.where(after.present, x, 0.0)
    elif case.start == "random":
        x = rng.uniform(0, 3 * max(case.ids_after.values()), size=n)
    elif case.start == "mu":
        x = np.full(n, MU)
    else:
        x = np.full(n, 10.0 * max(case.ids_after.values()))
    _, rounds, worst = after.run(np.where(after.present, x, 0.0), horizon, hold)
    return rounds, worst


def best_of(case: Case, make: Callable[[float], Excitation], horizon: int,
            hold: int) -> tuple[int | None, float, float]:
    best: tuple[int | None, float, float] = (None, float("nan"), float("nan"))
    for amplitude in AMPLITUDES:
        rounds, worst = run_case(case, make(amplitude), horizon, hold)
        if rounds is not None and (best[0] is None or rounds < best[0]):
            best = (rounds, worst, amplitude)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=int, default=20_000)
    parser.add_argument("--hold", type=int, default=1000)
    parser.add_argument("--quick", action="store_true", help="only the leader-leaves cases")
    args = parser.parse_args()
    cases = [c for c in build_cases() if not args.quick or c.kind == "leader leaves"]
    designs: dict[str, Callable[[Case], tuple[int | None, float, float]]] = {
        "constant*": lambda c: best_of(c, Constant, args.horizon, args.hold),
        "square*": lambda c: best_of(c, lambda a: SquareWave(a, 10, 0.5), args.horizon, args.hold),
        "harmonic": lambda c: (*run_case(c, Harmonic(1.0), args.horizon, args.hold), 1.0),
        "momentum": lambda c: (*run_case(c, DEFAULT_MOMENTUM, args.horizon, args.hold), 0.0),
    }
    print(f"{'topology':9} {'IDs':5} {'case':15} {'D':>3} | " +
          " | ".join(f"{d:>22}" for d in designs) + " | momentum/D")
    ratios: list[float] = []
    per_design: dict[str, list[float]] = {d: [] for d in designs}
    for case in cases:
        cells = []
        ours = None
        for name, evaluate in designs.items():
            rounds, worst, amplitude = evaluate(case)
            shown = f">{args.horizon}" if rounds is None else str(rounds)
            extra = f" a={amplitude:.0e}" if name.endswith("*") and rounds is not None else ""
            cells.append(f"{shown:>7} e={worst:6.3f}{extra:>8}" if rounds is not None else f"{shown:>22}")
            # A design that did not settle counts as the horizon: a lower bound, so the ratios below are too.
            per_design[name].append(float(args.horizon) if rounds is None else float(rounds))
            if name == "momentum":
                ours = rounds
        best_paper = min(per_design["constant*"][-1], per_design["square*"][-1], per_design["harmonic"][-1])
        if ours is not None:
            ratios.append(best_paper / max(ours, 1))
        multiple = "-" if ours is None else f"{ours / case.diameter:.1f}"
        print(f"{case.topology:9} {case.scale:5} {case.kind:15} {case.diameter:>3} | " + " | ".join(cells) +
              f" | {multiple}", flush=True)
    print("median rounds: " + ", ".join(f"{d} {statistics.median(v):.0f}" for d, v in per_design.items()))
    if ratios:
        print(f"best paper design / momentum (at least), median over cases: {statistics.median(ratios):.1f}x; "
              f"cases where momentum is not faster: {sum(r <= 1 for r in ratios)} of {len(ratios)}")


if __name__ == "__main__":
    main()
