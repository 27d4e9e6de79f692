"""Excitation designs compared on one suite of synchronous-round cases (fixed seeds).

Topologies: ring 16, path 16, grid 8x8, random geometric 64, random 4-regular 256, star of
4 paths of 8. IDs: dense 1..n, scattered in 1..1000, scattered in 1..10^6. Cases: from the
converged state, the leader leaves (M* rises), a lower ID joins (M* falls), the leader
raises its ID; and, with no event, starts at random, all at mu, all at 10 x max ID.
Designs: the paper's constant and square-wave designs at their best amplitude for each case
(searched over a grid: fewest rounds with a right readout), the paper's harmonic design,
and the momentum design (leader_elect.core.excitation.Momentum) with its one default setting.

Per case and design: rounds until every member's readout floor(x + 1e-9) names M* and keeps
naming it (for ``--hold`` rounds; ">H" if not within the horizon), the largest |x - M*|
for good (at the fixed point, run on after the hold) and over the second half of the hold
window (which still contains the end of a descent), and the rounds as a multiple of the
diameter D (the physical floor). Cases run in parallel (``--jobs``).
Prints a table and the medians; asserts nothing.

    python benchmarks/excitation_suite.py [--horizon 20000] [--hold 1000] [--quick]
    python benchmarks/excitation_suite.py --graphs 20     # the tails: p95 and worst over 20 graphs a family
"""

from __future__ import annotations

import argparse
import os
import statistics
import zlib
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from leader_elect.core import topology
from leader_elect.core.excitation import DEFAULT_MOMENTUM, Constant, Excitation, Harmonic, SquareWave
from leader_elect.core.scenario import MemberSpec, Phase
from leader_elect.sim import graphs
from leader_elect.sim.arrays import phase_arrays

MU, KAPPA = 0.5, 0.9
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
        if topology.connected_without(names, edges, str(candidate)):
            return str(candidate)
    raise ValueError("no member can leave without splitting the network")


def build_cases(seed: int = 1) -> list[Case]:
    rng = np.random.default_rng(seed)
    return [case for name, edges in topologies(rng).items() for case in cases_for(name, edges, rng)]


def cases_for(name: str, edges: graphs.Edges, rng: np.random.Generator) -> list[Case]:
    """Every case of one topology, at the three ID scales."""
    cases = []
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


#: The random families, each drawn ``--graphs`` times in the tail mode.
FAMILIES: dict[str, Callable[[np.random.Generator], graphs.Edges]] = {
    "rgg64": lambda rng: graphs.random_geometric(64, rng),
    "reg4-256": lambda rng: graphs.random_regular(256, 4, rng),
    "random16": lambda rng: graphs.random_connected(16, 8, rng),
}
TAIL_KINDS = ("leader leaves", "lower joins")


def momentum_only(case: Case, horizon: int, hold: int) -> tuple[int | None, float, float]:
    return run_case(case, DEFAULT_MOMENTUM, horizon, hold)


def tails(graph_count: int, horizon: int, hold: int, jobs: int) -> None:
    """The default design over ``graph_count`` graphs of each random family: median, p95 and worst."""
    cases = []
    for family, draw in FAMILIES.items():
        for g in range(graph_count):
            rng = np.random.default_rng(1000 + g)
            cases += [c for c in cases_for(family, draw(rng), rng) if c.kind in TAIL_KINDS]
    print(f"momentum = {DEFAULT_MOMENTUM.describe()} over {graph_count} graphs per family; rounds until every "
          f"readout floor(x) is right for {hold} rounds; errors: at rest, and the largest in the hold's second half")
    print(f"{'family':9} {'IDs':5} {'case':14} | {'median':>7} {'p95':>7} {'worst':>7} {'unsettled':>9} | "
          f"{'rest p95':>8} {'rest max':>8} | {'hold max':>8}")
    with ProcessPoolExecutor(jobs) as pool:
        results = list(pool.map(momentum_only, cases, [horizon] * len(cases), [hold] * len(cases)))
    groups: dict[tuple[str, str, str], list[tuple[int | None, float, float]]] = {}
    for case, result in zip(cases, results, strict=True):
        groups.setdefault((case.topology, case.scale, case.kind), []).append(result)
    for (family, scale, kind), rows in groups.items():
        rounds = [float(horizon) if r is None else float(r) for r, _, _ in rows]
        rests = [rest for r, _, rest in rows if r is not None]
        holds = [worst for r, worst, _ in rows if r is not None]
        print(f"{family:9} {scale:5} {kind:14} | {statistics.median(rounds):>7.0f} {np.percentile(rounds, 95):>7.0f} "
              f"{max(rounds):>7.0f} {sum(r is None for r, _, _ in rows):>9} | "
              f"{np.percentile(rests, 95) if rests else float('nan'):>8.3f} {max(rests, default=float('nan')):>8.3f} | "
              f"{max(holds, default=float('nan')):>8.3f}", flush=True)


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


def run_case(case: Case, design: Excitation, horizon: int, hold: int) -> tuple[int | None, float, float]:
    """(rounds until right for ``hold`` rounds, largest error in the hold's second half, error at rest)."""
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
    x, rounds, worst = after.run(np.where(after.present, x, 0.0), horizon, hold)
    rest = float("nan")
    if rounds is not None:  # settled: run on to the fixed point for the error that remains for good
        x, _, _ = after.run(x, 60_000)
        rest = float(np.max(np.abs(x[after.present] - after.mstar)))
    return rounds, worst, rest


Result = tuple[int | None, float, float, float]  # rounds, window error, error at rest, amplitude


def best_of(case: Case, make: Callable[[float], Excitation], horizon: int, hold: int) -> Result:
    best: Result = (None, float("nan"), float("nan"), float("nan"))
    for amplitude in AMPLITUDES:
        rounds, worst, rest = run_case(case, make(amplitude), horizon, hold)
        if rounds is not None and (best[0] is None or rounds < best[0]):
            best = (rounds, worst, rest, amplitude)
    return best


DESIGN_NAMES = ("constant*", "square*", "harmonic", "momentum")


def evaluate(case: Case, horizon: int, hold: int) -> dict[str, Result]:
    """Every design on one case (a worker's unit of work)."""
    return {
        "constant*": best_of(case, Constant, horizon, hold),
        "square*": best_of(case, lambda a: SquareWave(a, 10, 0.5), horizon, hold),
        "harmonic": (*run_case(case, Harmonic(1.0), horizon, hold), 1.0),
        "momentum": (*run_case(case, DEFAULT_MOMENTUM, horizon, hold), 0.0),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=int, default=20_000)
    parser.add_argument("--hold", type=int, default=1000)
    parser.add_argument("--quick", action="store_true", help="only the leader-leaves cases")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="cases evaluated in parallel")
    parser.add_argument("--graphs", type=int, default=0, help="instead: the default design's median, p95 and "
                        "worst over this many graphs of each random family (rgg64, reg4-256, random16)")
    args = parser.parse_args()
    if args.graphs:
        tails(args.graphs, args.horizon, args.hold, args.jobs)
        return
    cases = [c for c in build_cases() if not args.quick or c.kind == "leader leaves"]
    print(f"momentum = {DEFAULT_MOMENTUM.describe()}; cells: rounds (error at rest / largest error in the "
          f"hold's second half) [best amplitude]")
    print(f"{'topology':9} {'IDs':5} {'case':15} {'D':>3} | " +
          " | ".join(f"{d:>26}" for d in DESIGN_NAMES) + " | momentum/D")
    ratios: list[float] = []
    per_design: dict[str, list[float]] = {d: [] for d in DESIGN_NAMES}
    rests: list[float] = []
    with ProcessPoolExecutor(args.jobs) as pool:
        results = pool.map(evaluate, cases, [args.horizon] * len(cases), [args.hold] * len(cases))
        for case, result in zip(cases, results, strict=True):
            cells = []
            for name in DESIGN_NAMES:
                rounds, worst, rest, amplitude = result[name]
                if rounds is None:
                    cells.append(f"{'>' + str(args.horizon):>26}")
                else:
                    extra = f" [{amplitude:.0e}]" if name.endswith("*") else ""
                    cells.append(f"{f'{rounds} ({rest:.2f}/{worst:.2f}){extra}':>26}")
                # A design that did not settle counts as the horizon: a lower bound, so the ratios below are too.
                per_design[name].append(float(args.horizon) if rounds is None else float(rounds))
            ours = result["momentum"][0]
            if ours is not None:
                rests.append(result["momentum"][2])
            best_paper = min(per_design[name][-1] for name in DESIGN_NAMES[:3])
            if ours is not None:
                ratios.append(best_paper / max(ours, 1))
            multiple = "-" if ours is None else f"{ours / case.diameter:.1f}"
            print(f"{case.topology:9} {case.scale:5} {case.kind:15} {case.diameter:>3} | " + " | ".join(cells) +
                  f" | {multiple}", flush=True)
    print("median rounds: " + ", ".join(f"{d} {statistics.median(v):.0f}" for d, v in per_design.items()))
    if ratios:
        print(f"best paper design / momentum (at least), median over cases: {statistics.median(ratios):.1f}x; "
              f"cases where momentum is not faster: {sum(r <= 1 for r in ratios)} of {len(ratios)}; "
              f"momentum unsettled: {len(cases) - len(ratios)}; largest momentum error at rest: {max(rests):.3f}")


if __name__ == "__main__":
    main()
