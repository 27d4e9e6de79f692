"""Analysis of a recorded run: every member on one time axis.

From the ``/tick`` records of every member (real daemons or ``simulate --mcap``):
whom each member believed and when, M* over time (the minimum ID among the members
alive then: a member is alive from its first to its last recorded tick), for each
change of M* the time until every alive member named the new leader as stable, the
residual error after settling, the safety ledger (core/safety.py) over the whole run and
per change, the windows of disagreement, and message and reject counts. It reads the
files itself (``record.reader``), one process per core, and computes over arrays, a block of
the grid at a time (``_GridScan``); a time window (``start_s``/``end_s``) skips the chunks
outside it without decompressing them.

Who can reach whom comes from the recording too: each tick names the neighbours whose
estimates it used, so a partitioned run is judged per connected component (one leader
per component is the promise). A simulator file has no neighbours: its members are one
component.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core import defaults
from ..core.outputs import STABLE
from ..core.protocol import DEFAULT_ELECTION
from ..core.safety import SafetyLedger, components_of
from .reader import chain_election, first_log_time, member_files, read_file
from .records import recorded_claim, recorded_readout, recorded_tick
from .writer import DEFAULT_FLUSH_MS

GRID_S = 0.01
ALIVE_GAP_S = 0.5
TICK_SLACK_S = 0.05
MIN_STRETCH_S = 0.5  # changes of M* closer than this (members starting one by one) are merged
LOOKBACK_S = 1.0  # read this much before a window's start: the state at its start comes from there
#: A member killed with -9 loses what it recorded since its last flush: its file is cut, and it
#: lived on after its last recorded tick for at most a flush interval (and a gap's worth).
CUT_TAIL_S = DEFAULT_FLUSH_MS / 1000.0 + ALIVE_GAP_S


@dataclass
class MemberTrack:
    """One member's ticks as arrays (t in seconds from the run's first record)."""

    name: str
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    M: np.ndarray = field(default_factory=lambda: np.zeros(0))
    leader: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stable: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: It claimed ``is_leader``: recorded from rules 8 (a stable leader may wait to claim: docs/SAFETY.md);
    #: before, a stable member naming itself claimed.
    claim: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    heard: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # index into heard_sets
    heard_sets: list[tuple[str, ...]] = field(default_factory=list)  # neighbours' endpoints per index
    endpoint: str | None = None
    grace_s: float | None = None
    received: int = 0
    sent: int = 0
    rejects: int = 0
    files: int = 0
    notes: list[str] = field(default_factory=list)
    cut_log_times: list[int] = field(default_factory=list)  # the last tick of each file that was cut
    #: tick index -> seconds: alive until then after that tick, the last before a cut (``_lived_on``)
    lived_until: dict[int, float] = field(default_factory=dict)


def _file_ticks(file: Path, between: tuple[int, int] | None = None) -> dict[str, Any]:
    """The /tick records of one file as compact arrays (cheap to send back from a worker)."""
    read = read_file(file, topics={"/tick", "/config"}, between=between)
    ticks = read.topic("/tick")
    configs = read.topic("/config")
    counts = read.counts
    sets: dict[tuple[str, ...], int] = {}
    laws = [recorded_tick(e.data) for e in ticks]
    readouts = [recorded_readout(e.data) or (None, "electing") for e in ticks]
    heard = np.array([sets.setdefault(tuple(n[0] for n in law.neighbours), len(sets)) for law in laws],
                     dtype=np.int64)
    header = configs[0].data if configs else {}
    config = header.get("config", {})
    grace = None
    if config:  # a member's own promise: a departed neighbour is noticed within staleness + window ticks
        grace = (config.get("staleness_ticks", defaults.STALENESS_TICKS) + config.get("window", defaults.WINDOW)) \
            * header.get("tick_ms", defaults.TICK_MS) / 1000.0
    return {
        "file": file, "complete": read.complete, "note": read.note,
        "received": read.receives, "sent": counts["/sent"], "rejects": counts["/rejects"],
        "log_time": np.array([e.log_time for e in ticks], dtype=np.int64),
        "x": np.array([law.x_after for law in laws], dtype=float),
        "M": np.array([law.M for law in laws], dtype=float),
        "leader": np.array([np.nan if leader is None else leader for leader, _ in readouts], dtype=float),
        "stable": np.array([state == STABLE for _, state in readouts], dtype=bool),
        "claim": np.array([recorded_claim(e.data, config.get("rules", 1)) for e in ticks], dtype=bool),
        "heard": heard, "heard_sets": list(sets),
        "member": [e.data.get("member") for e in ticks] if any("member" in e.data for e in ticks[:1]) else None,
        "endpoint": config.get("endpoint"), "grace_s": grace,
    }


def run_start_ns(path: str | Path) -> int | None:
    """The log time of the run's first record (what the analysis's times count from)."""
    starts = [t for files in member_files(path).values() for f in files if (t := first_log_time(f)) is not None]
    return min(starts) if starts else None


def _read_all(files: list[Path], between: tuple[int, int] | None,
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Every file's ticks, in order; ``progress(bytes read, bytes in all)`` after each file."""
    sizes = [file.stat().st_size for file in files]
    results: list[dict[str, Any]] = []

    def read(ticks: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
        done = 0
        for size, result in zip(sizes, ticks, strict=True):
            results.append(result)
            done += size
            if progress is not None:
                progress(done, sum(sizes))
        return results

    if len(files) > 1 and (os.cpu_count() or 1) > 1:
        with ProcessPoolExecutor(max_workers=min(len(files), os.cpu_count() or 1)) as pool:
            return read(pool.map(_file_ticks, files, [between] * len(files)))
    return read(_file_ticks(file, between) for file in files)


def chosen_election(election: str | None, elections: dict[str, list[str]]) -> str:
    """The election a report is about: the one asked for, else the default one, else the first by name."""
    if election is not None:
        return election
    return DEFAULT_ELECTION if DEFAULT_ELECTION in elections or not elections else min(elections)


def load_tracks(path: str | Path, start_s: float | None = None, end_s: float | None = None,
                progress: Callable[[int, int], None] | None = None,
                election: str | None = None) -> tuple[dict[str, MemberTrack], int, dict[str, list[str]]]:
    """Tracks per member of one election (``election``; None: the default one, or else the first by name),
    and the chains of every election the run holds (name -> chain names); files are read in parallel (one
    worker per core) when there are several. With a window, only the chunks that overlap it (and
    LOOKBACK_S before it) are read."""
    chains = member_files(path)
    elections: dict[str, list[str]] = {}
    for member, files in sorted(chains.items()):  # from each chain's first chunk: only the chosen chains are read
        elections.setdefault(chain_election(files), []).append(member)
    chosen = chosen_election(election, elections)
    if elections and chosen not in elections:
        raise ValueError(f"{path}: no recording of election {chosen!r} (the run holds {sorted(elections)})")
    jobs = [(member, file) for member in elections.get(chosen, []) for file in chains[member]]
    t0 = run_start_ns(path) or 0
    between = None
    if start_s is not None or end_s is not None:
        low = t0 + int(((start_s or 0.0) - LOOKBACK_S) * 1e9)
        high = t0 + int(end_s * 1e9) if end_s is not None else 2**63 - 1
        between = (low, high)
    results = _read_all([file for _, file in jobs], between, progress)
    parts: dict[str, list[dict[str, Any]]] = {}
    tracks: dict[str, MemberTrack] = {}
    for (member, file), result in zip(jobs, results, strict=True):
        track = tracks.setdefault(member, MemberTrack(member))
        track.files += 1
        track.received += result["received"]
        track.sent += result["sent"]
        track.rejects += result["rejects"]
        track.endpoint = track.endpoint or result["endpoint"]
        if result["grace_s"] is not None:
            track.grace_s = max(track.grace_s or 0.0, result["grace_s"])
        if not result["complete"]:
            track.notes.append(f"{file.name}: {result['note']}")
            if result["log_time"].size:
                track.cut_log_times.append(int(result["log_time"].max()))
        if result["member"] is None:
            parts.setdefault(member, []).append(result)
            continue
        names = np.array(result["member"])
        for name in dict.fromkeys(result["member"]):  # a simulate --mcap file holds every member
            mask = names == name
            piece = {k: result[k][mask] for k in ("log_time", "x", "M", "leader", "stable", "claim", "heard")}
            parts.setdefault(str(name), []).append({**piece, "heard_sets": result["heard_sets"]})
    for name, pieces in parts.items():
        track = tracks.setdefault(name, MemberTrack(name))
        sets: dict[tuple[str, ...], int] = {}
        heard = []
        for piece in pieces:  # one index of neighbour sets per member, over all its files
            remap = np.array([sets.setdefault(s, len(sets)) for s in piece["heard_sets"]] or [0], dtype=np.int64)
            heard.append(remap[piece["heard"]] if piece["heard"].size else piece["heard"])
        track.heard_sets = list(sets)
        log_time = np.concatenate([p["log_time"] for p in pieces])
        order = np.argsort(log_time, kind="stable")
        track.t = (log_time[order] - t0) / 1e9
        track.heard = np.concatenate(heard)[order]
        for key in ("x", "M", "leader", "stable", "claim"):
            setattr(track, key, np.concatenate([p[key] for p in pieces])[order])
    tracks = {n: t for n, t in tracks.items() if t.t.size}
    _lived_on(tracks, t0)
    return tracks, t0, elections


def _lived_on(tracks: dict[str, MemberTrack], t0: int) -> None:
    """Where a member's file was cut (a kill -9), its last records are lost, not its life: it counts
    as alive, in its last recorded state, for as long after as any other member's ticks still name
    it among the neighbours they heard (at most CUT_TAIL_S, and not past its own next tick). Without
    this, the leader killed just before a flush seemed to leave up to a second early, and members
    naming it while it lived were counted as naming a departed leader."""
    for track in tracks.values():
        if not track.cut_log_times or not track.endpoint:
            continue
        heard = [other.t[np.isin(other.heard, [i for i, s in enumerate(other.heard_sets) if track.endpoint in s])]
                 for other in tracks.values() if other is not track]
        times = np.concatenate(heard) if heard else np.zeros(0)
        for log_time in track.cut_log_times:
            index = int(np.searchsorted(track.t, (log_time - t0) / 1e9, side="right")) - 1
            last = float(track.t[index])
            upper = min(last + CUT_TAIL_S, float(track.t[index + 1]) if index + 1 < track.t.size else np.inf)
            later = times[(times > last) & (times <= upper)]
            if later.size:
                track.lived_until[index] = float(later.max())


def _sample(track: MemberTrack, grid: np.ndarray) -> dict[str, np.ndarray]:
    """Values of a member at each grid time: the last tick at or before it; NaN when not alive."""
    times = track.t
    index = np.searchsorted(times, grid, side="right") - 1
    safe = np.clip(index, 0, len(times) - 1)
    # Alive while ticks keep coming: after the last tick before a gap longer than ALIVE_GAP_S (a crash,
    # a stop, a restart) the member is dead from one TICK_SLACK_S on, or where its file was cut, from
    # when the others stopped hearing it.
    following = np.append(times[1:], np.inf)[safe]
    alive = (index >= 0) & ((following - times[safe] <= ALIVE_GAP_S) | (grid - times[safe] <= TICK_SLACK_S))
    for last, until in track.lived_until.items():  # its file was cut there (``_lived_on``)
        alive |= (index == last) & (grid <= until)

    def pick(values: np.ndarray) -> np.ndarray:
        return np.where(alive, values.astype(float)[safe], np.nan)

    return {"x": pick(track.x), "M": pick(track.M), "leader": pick(track.leader), "stable": pick(track.stable),
            "claim": pick(track.claim), "heard": np.where(alive, track.heard[safe], -1)}


def stretches(values: np.ndarray) -> list[tuple[int, int, float]]:
    """(start, stop, value) of each run of equal values (NaN equal to NaN)."""
    if values.size == 0:
        return []
    filled = np.nan_to_num(values, nan=-np.inf)
    edges = [0, *(np.flatnonzero(filled[1:] != filled[:-1]) + 1).tolist(), values.size]
    return [(a, b, float(values[a])) for a, b in zip(edges[:-1], edges[1:], strict=True)]


class _Views:
    """What the ledger needs at a grid index: the live members, their components, IDs and readouts,
    from the state column in force there (``_GridScan``: the state changes only at its change points)."""

    def __init__(self, names: list[str], tracks: dict[str, MemberTrack], scan: _GridScan):
        self.names = names
        self.scan = scan
        self.one_component = not any(t.endpoint for t in tracks.values())  # a simulator file: no links recorded
        by_endpoint = {t.endpoint: n for n, t in tracks.items() if t.endpoint}
        self.heard_names = {n: [tuple(by_endpoint[e] for e in s if e in by_endpoint) for s in tracks[n].heard_sets]
                            for n in names}
        self._components: dict[tuple[int, ...], list[set[str]]] = {}

    def at(self, j: int) -> tuple[list[set[str]], dict[str, int], dict[str, dict[str, Any]]]:
        column = self.scan.state_at(j)  # M, leader, stable, claim, heard of every member (-1: none, not alive)
        rows = len(self.names)
        ids, views, heard = {}, {}, []
        for i, n in enumerate(self.names):
            code = int(column[4 * rows + i])
            heard.append(code)
            if code < 0:
                continue
            ids[n] = int(column[i])
            leader, stable = column[rows + i], column[2 * rows + i] == 1
            named = None if leader < 0 else int(leader)
            views[n] = {"leader": named, "state": "stable" if stable else "electing",
                        "is_leader": bool(column[3 * rows + i] == 1)}
        key = tuple(heard)
        if key not in self._components:
            if self.one_component:
                self._components[key] = [set(ids)] if ids else []
            else:
                edges = [(n, m) for n, code in zip(self.names, key, strict=True) if code >= 0
                         for m in self.heard_names[n][code]]
                self._components[key] = components_of(ids, edges)
        return self._components[key], ids, views


class _GridScan:
    """The grid computed a block of points at a time, so that memory holds the tracks and one block
    (the whole grid at once took 900 MB for an hour of 16 members; a day would not fit): per point
    M*, whether all agreed on it, and the largest error of a live member from it; and the state
    every member reports (M, leader, stable, neighbours heard) only where it changes. Every value is
    of one point (``_sample``), so the blocks give what the whole grid gives."""

    def __init__(self, tracks: dict[str, MemberTrack], names: list[str], grid: np.ndarray, block_points: int):
        size = grid.size
        self.mstar = np.full(size, np.nan)
        self.agreed = np.zeros(size, dtype=bool)
        self.error = np.full(size, np.nan)  # max |x - M*| over the live members (NaN: none, or no x)
        self.changed = np.zeros(size, dtype=bool)
        change_points: list[np.ndarray] = []
        columns: list[np.ndarray] = []
        last: np.ndarray | None = None
        for a, block in sampled_blocks(tracks, names, grid, block_points):
            b = a + block["M"].shape[1]
            M, x, leader, stable = block["M"], block["x"], block["leader"], block["stable"]
            alive = ~np.isnan(M)
            anyone = alive.any(axis=0)
            with np.errstate(all="ignore"):
                mstar = np.where(anyone, np.nanmin(np.where(alive, M, np.inf), axis=0), np.nan)
                error = np.max(np.where(alive & ~np.isnan(x), np.abs(x - mstar), -np.inf), axis=0)
            self.error[a:b] = np.where(error == -np.inf, np.nan, error)
            self.mstar[a:b] = mstar
            self.agreed[a:b] = np.all(~alive | ((stable == 1) & (leader == mstar)), axis=0) & anyone
            state = np.vstack([np.nan_to_num(M, nan=-1), np.nan_to_num(leader, nan=-1), np.nan_to_num(stable, nan=-1),
                               np.nan_to_num(block["claim"], nan=-1),
                               block["heard"]])
            before = state[:, :1] if last is None else last
            moved = np.any(state != np.hstack([before, state[:, :-1]]), axis=0)
            if last is None:
                moved[0] = True
            self.changed[a:b] = moved
            change_points.append(np.flatnonzero(moved) + a)
            columns.append(state[:, moved])
            last = state[:, -1:]
        self.change_points = np.concatenate(change_points) if change_points else np.zeros(0, dtype=np.int64)
        self.columns = np.hstack(columns) if columns else np.zeros((4 * len(names), 0))

    def state_at(self, j: int) -> np.ndarray:
        """Every member's state at grid index ``j``: the column of the last change at or before it."""
        return self.columns[:, int(np.searchsorted(self.change_points, j, side="right")) - 1]


def _ledger_points(changed: np.ndarray, grace_steps: int, starts: list[int]) -> np.ndarray:
    """The grid indices the ledger must see to give what it gives on every index: where the state
    changes (and the index before), where a change's grace ends (and before), and the ``starts``."""
    size = changed.size
    points = np.flatnonzero(changed)
    keep = {0, size - 1, *starts, *points.tolist(), *(points - 1).tolist()}
    for shift in (grace_steps - 1, grace_steps, grace_steps + 1):
        keep.update((points + shift).tolist())
    return np.array(sorted(k for k in keep if 0 <= k < size), dtype=np.int64)


#: Grid points computed at a time: 2 minutes of the 10 ms grid. A block of 16 members takes about
#: 45 MB while it is computed (60,000 points took 220 MB), and smaller blocks gain nothing in speed.
BLOCK_POINTS = 12_000


def analyze(path: str | Path, grid_s: float = GRID_S, start_s: float | None = None,
            end_s: float | None = None, block_points: int = BLOCK_POINTS,
            progress: Callable[[int, int], None] | None = None, election: str | None = None) -> dict[str, Any]:
    """The report of one election (see the module docstring; ``election``: as ``load_tracks``);
    ``start_s``/``end_s``: a window, in seconds from the run's first record; ``progress``: as files are
    read (``_read_all``). ``_series`` (a RunSeries) is what the plot and the CSV sample from."""
    if start_s is not None and end_s is not None and end_s <= start_s:
        raise ValueError(f"the window ends ({end_s:g} s) before it starts ({start_s:g} s)")
    tracks, _, elections = load_tracks(path, start_s, end_s, progress, election)
    if not tracks:
        raise ValueError(f"{path}: no tick records to analyse" + (" in that window" if start_s or end_s else ""))
    first = max(0.0, start_s or 0.0)
    end = max(float(t.t[-1]) for t in tracks.values())
    end = min(end, end_s) if end_s is not None else end
    if end < first:
        raise ValueError(f"{path}: the run ends at {end:.3f} s, before the window starts")
    grid = np.arange(first, end + grid_s / 2, grid_s)
    names = sorted(tracks)
    scan = _GridScan(tracks, names, grid, block_points)
    mstar, agreed = scan.mstar, scan.agreed
    lasting = [(a, b, level) for a, b, level in stretches(mstar) if (b - a) * grid_s >= MIN_STRETCH_S]
    changes = [a for a, _, level in lasting if not np.isnan(level)]
    grace_s = max((t.grace_s for t in tracks.values() if t.grace_s is not None),
                  default=(defaults.STALENESS_TICKS + defaults.WINDOW) * defaults.TICK_MS / 1000.0)
    views = _Views(names, tracks, scan)
    overall = SafetyLedger(grace_s)
    per_change = [SafetyLedger(grace_s) for _ in changes]
    bounds = [*changes, grid.size]
    which = 0
    for j in _ledger_points(scan.changed, int(np.ceil(grace_s / grid_s)), changes).tolist():
        state = views.at(j)
        overall.observe(float(grid[j]), *state)
        while which + 1 < len(bounds) and j >= bounds[which + 1]:
            which += 1
        if changes and j >= changes[0]:
            per_change[which].observe(float(grid[j]), *state)
    result_changes = []
    for i, start in enumerate(changes):
        stop = bounds[i + 1]
        window = np.flatnonzero(agreed[start:stop])
        settled_at = start + int(window[0]) if window.size else None
        residual = None if settled_at is None else float(np.nanmax(scan.error[window + start]))
        ledger = per_change[i].to_dict()
        result_changes.append({
            "t_s": round(float(grid[start]), 3), "mstar": float(mstar[start]), "leader": int(mstar[start]),
            "agreed_after_s": None if settled_at is None else round(float(grid[settled_at] - grid[start]), 3),
            "residual_error": residual,
            "safety": {k: round(ledger[k], 3) for k in ("two_claims_s", "departed_stable_s", "wrong_stable_s",
                                                        "longest_leaderless_s")}})
    disagreements = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], (~agreed).astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        disagreements.append({"from_s": round(float(grid[a]), 3), "to_s": round(float(grid[min(b, grid.size - 1)]), 3),
                              "duration_s": round(float((b - a) * grid_s), 3)})
    safety = overall.to_dict()
    result = {
        "path": str(path), "election": chosen_election(election, elections),
        "elections": {name: sorted(chains) for name, chains in sorted(elections.items())},
        "duration_s": round(float(end), 3), "members": names,
        "window_s": [round(float(grid[0]), 3), round(float(grid[-1]), 3)],
        "changes": result_changes, "disagreements": disagreements,
        "agreed_fraction": float(np.mean(agreed)),
        "safety": {**{k: round(v, 3) for k, v in safety.items() if k.endswith("_s")},
                   "components": "one" if views.one_component else "from the neighbours each tick heard"},
        "counts": {n: {"ticks": len(tracks[n].t), "received": tracks[n].received, "sent": tracks[n].sent,
                       "rejects": tracks[n].rejects} for n in names},
        "beliefs": [{"member": n, "beliefs": _beliefs(tracks[n], first, end)} for n in names],
        "notes": [note for n in names for note in tracks[n].notes],
    }
    result["_series"] = RunSeries(tracks, names, grid, mstar, lasting)
    return result


def _beliefs(track: MemberTrack, first: float, end: float) -> list[dict[str, Any]]:
    """Whom a member named as stable leader, from when (None: electing), within the window."""
    inside = (track.t >= first - 1e-9) & (track.t <= end + 1e-9)
    t, lead, ok = track.t[inside], track.leader[inside], track.stable[inside]
    view = np.where(ok, lead, np.nan)
    return [{"from_s": round(float(t[a]), 3), "leader": None if np.isnan(v) else int(v)}
            for a, _, v in stretches(view)]


@dataclass
class RunSeries:
    """What the plot and the CSV draw from: every member's ticks, the window's grid, M* on it and the
    stretches of M* that lasted. Members are sampled on the grid only a block at a time, as they
    are written or drawn (the whole grid of a long run does not fit in memory)."""

    tracks: dict[str, MemberTrack]
    names: list[str]
    grid: np.ndarray
    mstar: np.ndarray
    lasting: list[tuple[int, int, float]]

    def blocks(self, block_points: int = BLOCK_POINTS) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        """``sampled_blocks`` of this series."""
        return sampled_blocks(self.tracks, self.names, self.grid, block_points)


def sampled_blocks(tracks: dict[str, MemberTrack], names: list[str], grid: np.ndarray,
                   block_points: int) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    """(first grid index, every member sampled from there on: x, M, leader, stable, heard, one row per
    member in ``names`` order) for each block of ``block_points`` of the grid, in order."""
    for a in range(0, grid.size, block_points):
        sampled = [_sample(tracks[n], grid[a:a + block_points]) for n in names]
        yield a, {key: np.vstack([s[key] for s in sampled])
                  for key in ("x", "M", "leader", "stable", "claim", "heard")}


def write_csv(result: dict[str, Any], path: str | Path, block_points: int = BLOCK_POINTS) -> int:
    """The long CSV of every live member at every grid time, written a block at a time."""
    series: RunSeries = result["_series"]
    rows = 0
    with open(path, "w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(["t_s", "member", "x", "M", "mstar", "leader", "stable"])
        for a, block in series.blocks(block_points):
            for j in range(block["M"].shape[1]):
                t, mstar = series.grid[a + j], repr(float(series.mstar[a + j]))
                for i, name in enumerate(series.names):
                    if np.isnan(block["M"][i, j]):
                        continue
                    lead = block["leader"][i, j]
                    out.writerow([f"{t:.3f}", name, repr(float(block["x"][i, j])), repr(float(block["M"][i, j])),
                                  mstar, "" if np.isnan(lead) else int(lead), int(block["stable"][i, j] == 1)])
                    rows += 1
    return rows
