"""Vectorised synchronous simulator of a scenario under the excited law or Max-Consensus.

One step is a handful of numpy operations on whole arrays (a sparse or dense
matrix product for the neighbour sums): there is no Python loop over members. A clock-driven
excitation is evaluated for a block of iterations at once, and scipy is loaded only for a network
too large for a dense matrix (it costs a command that simulates a few members more than the run).
The scalar reference law lives in ``law.py``; tests hold the two together.

Absent members are kept as zero in the working vector (so they add nothing to
any sum, their rows and columns of the adjacency being empty) and are recorded
as NaN in the trajectory.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..core.excitation import Excitation
from ..core.scenario import Phase, Scenario

Law = Literal["excited", "max-consensus"]
LAWS: tuple[str, ...] = ("excited", "max-consensus")

#: Below this many members a dense adjacency matrix beats scipy.sparse per step.
DENSE_LIMIT = 256

#: How many excitation values (iterations x members) are evaluated in one block.
GAIN_BLOCK_VALUES = 2**18


class ExcitationBank:
    """Evaluates h for many members at once: one vectorised evaluator per design class."""

    def __init__(self, signals: Sequence[Excitation | None]) -> None:
        self.size = len(signals)
        groups: dict[type[Excitation], list[int]] = {}
        for index, signal in enumerate(signals):
            if signal is not None:
                groups.setdefault(type(signal), []).append(index)
        self._groups: list[tuple[np.ndarray, Callable[[int], np.ndarray]]] = [
            (np.array(indices), cls.batch([signals[i] for i in indices]))
            for cls, indices in groups.items() if not cls.stateful
        ]
        self._adaptive: list[tuple[np.ndarray, Callable[..., np.ndarray]]] = [
            (np.array(indices), cls.batch_adaptive([signals[i] for i in indices]))
            for cls, indices in groups.items() if cls.stateful
        ]
        self.stateful = bool(self._adaptive)
        self.constant = all(s is None or s.is_constant() for s in signals) and not self.stateful
        self._constant_gain: np.ndarray | None = np.exp(self._evaluate(0)) if self.constant else None

    def _evaluate(self, t: int) -> np.ndarray:
        h = np.zeros(self.size)
        for indices, evaluate in self._groups:
            h[indices] = evaluate(t)
        return h

    def values(self, t: int, x: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """h for every member: clock-driven designs at t, adaptive ones from their own estimates."""
        h = self._evaluate(t)
        for indices, evaluate in self._adaptive:
            h[indices] = evaluate(x[indices], previous[indices])
        return h

    def gain(self, t: int) -> np.ndarray:
        """exp(h(t)) for every member (cached when every design is constant)."""
        if self._constant_gain is not None:
            return self._constant_gain
        return np.exp(self._evaluate(t))

    def gains(self, start: int, stop: int) -> np.ndarray:
        """exp(h(t)) for t in [start, stop), a row per t: the same values as ``gain(t)``, in one go
        (every clock-driven design's batch evaluator is elementwise, so it takes a column of t)."""
        if self._constant_gain is not None:
            return np.broadcast_to(self._constant_gain, (stop - start, self.size))
        h = np.zeros((stop - start, self.size))
        t = np.arange(start, stop)[:, None]
        for indices, evaluate in self._groups:
            h[:, indices] = evaluate(t)  # type: ignore[arg-type]
        return np.exp(h)


@dataclass
class NetworkArrays:
    """The per-phase arrays one step needs. Absent members: mask False, empty rows. The links are
    in compressed rows: row i's neighbours are ``indices[indptr[i]:indptr[i + 1]]``, each once."""

    present: np.ndarray
    M: np.ndarray
    mu: np.ndarray
    k: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    excitation: ExcitationBank

    def __post_init__(self) -> None:
        n = self.present.size
        row_sizes = np.diff(self.indptr)
        self.degree = row_sizes.astype(float)
        if n <= DENSE_LIMIT:
            self._product = np.zeros((n, n))
            self._product[np.repeat(np.arange(n), row_sizes), self.indices] = 1.0
        else:
            import scipy.sparse as sp

            self._product = sp.csr_matrix((np.ones(self.indices.size), self.indices, self.indptr), shape=(n, n))
        self._rows_with_neighbours = np.flatnonzero(row_sizes > 0)
        self._row_starts = self.indptr[:-1][self._rows_with_neighbours]

    def excited_step(self, x: np.ndarray, t: int, previous: np.ndarray | None = None,
                     gain: np.ndarray | None = None) -> np.ndarray:
        """x^{t+1} from x^t by eq. s.xi for every member at once (``previous``: x^{t-1}, for adaptive h;
        ``gain``: exp(h(t)) if already evaluated, for clock-driven h)."""
        neighbour_sum = self._product @ x - self.degree * x
        if self.excitation.stateful:
            pull = self.k * neighbour_sum
            safe = np.where(self.present, x, 1.0)
            h = self.excitation.values(t, safe, safe if previous is None else np.where(self.present, previous, 1.0))
            y = np.exp(h) * x + pull
        else:
            y = (self.excitation.gain(t) if gain is None else gain) * x + self.k * neighbour_sum
        return np.where(self.present, np.minimum(np.maximum(y, self.mu), self.M), 0.0)

    def max_consensus_step(self, x: np.ndarray) -> np.ndarray:
        """x^{t+1} = min(M_i, x_i, min over neighbours of x_j) for every member at once."""
        best = np.minimum(self.M, x)
        if self._rows_with_neighbours.size:
            gathered = x[self.indices]
            neighbour_min = np.minimum.reduceat(gathered, self._row_starts)
            best[self._rows_with_neighbours] = np.minimum(best[self._rows_with_neighbours], neighbour_min)
        return np.where(self.present, best, 0.0)


def phase_arrays(phase: Phase, index: dict[str, int]) -> NetworkArrays:
    n = len(index)
    present = np.zeros(n, dtype=bool)
    M = np.zeros(n)
    mu = np.zeros(n)
    k = np.zeros(n)
    signals: list[Excitation | None] = [None] * n
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for name, spec in phase.members.items():
        i = index[name]
        present[i] = True
        M[i], mu[i], k[i] = spec.M, spec.mu, phase.gain(name)
        signals[i] = spec.h
        neighbours[i] = sorted(index[j] for j in phase.structure[name])
    indptr = np.zeros(n + 1, dtype=np.int64)
    indptr[1:] = np.cumsum([len(row) for row in neighbours])
    indices = np.array([j for row in neighbours for j in row], dtype=np.int64)
    return NetworkArrays(present, M, mu, k, indptr, indices, ExcitationBank(signals))


@dataclass
class Trajectory:
    """x^t for t = 0 .. horizon-1 (NaN where absent), with M and M* per member and t."""

    names: list[str]
    networks: list[str]
    x: np.ndarray
    M: np.ndarray
    mstar: np.ndarray
    law: str

    @property
    def horizon(self) -> int:
        return self.x.shape[0]

    @property
    def present(self) -> np.ndarray:
        return ~np.isnan(self.x)


def simulate(scenario: Scenario, law: Law = "excited", t_offset: int = 0,
             progress: Callable[[int, int], None] | None = None) -> Trajectory:
    """Run the scenario; h is evaluated at the global iteration t + t_offset."""
    if law not in LAWS:
        raise ValueError(f"unknown law {law!r}; known: {', '.join(LAWS)}")
    phases = scenario.phases()
    specs = scenario.all_members()
    index = {spec.name: i for i, spec in enumerate(specs)}
    networks = [spec.network for spec in specs]
    n, horizon = len(specs), scenario.horizon
    x_hist = np.full((horizon, n), np.nan)
    m_hist = np.full((horizon, n), np.nan)
    mstar_hist = np.full((horizon, n), np.nan)
    x = np.zeros(n)
    previous = np.zeros(n)
    starts = [p.start for p in phases] + [horizon]
    report_every = max(1, horizon // 100)
    for number, phase in enumerate(phases):
        arrays = phase_arrays(phase, index)
        for name, value in phase.joins.items():
            x[index[name]] = phase.members[name].M if law == "max-consensus" else value
            previous[index[name]] = x[index[name]]  # a joiner has no past: it is not rising
        for name in phase.leaves:
            x[index[name]] = 0.0
        mstar_row = np.full(n, np.nan)
        for network in phase.networks():
            mstar_row[[i for i in range(n) if networks[i] == network and arrays.present[i]]] = phase.mstar(network)
        end = min(starts[number + 1], horizon)
        m_row = np.where(arrays.present, arrays.M, np.nan)
        m_hist[phase.start:end] = m_row
        mstar_hist[phase.start:end] = mstar_row
        clocked = law == "excited" and not arrays.excitation.stateful
        block = max(1, GAIN_BLOCK_VALUES // max(1, n))
        gains = None
        for t in range(phase.start, end):
            x_hist[t] = x  # absent members (zero in x) become NaN below, once per phase
            if t + 1 < horizon:
                if clocked:
                    at = (t - phase.start) % block
                    if at == 0:
                        gains = arrays.excitation.gains(t + t_offset, min(t + block, end) + t_offset)
                    x, previous = arrays.excited_step(x, t + t_offset, gain=gains[at]), x  # type: ignore[index]
                elif law == "excited":
                    x, previous = arrays.excited_step(x, t + t_offset, previous), x
                else:
                    x = arrays.max_consensus_step(x)
            if progress is not None and t % report_every == 0:
                progress(t, horizon)
        x_hist[phase.start:end, ~arrays.present] = np.nan
    return Trajectory([s.name for s in specs], networks, x_hist, m_hist, mstar_hist, law)
