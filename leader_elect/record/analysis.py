"""Analysis of a recorded run: every member on one time axis.

From the ``/tick`` records of every member (real daemons or ``simulate --mcap``):
whom each member believed and when, M* over time (the minimum ID among the members
alive then: a member is alive from its first to its last recorded tick), for each
change of M* the time until every alive member named the new leader as stable, the
residual error after settling, the windows of disagreement, and message and reject
counts. It reads the files itself (``record.reader``), one process per member in a pool, and
computes over the decoded entries.
"""

from __future__ import annotations

import csv
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .reader import member_files, read_file

GRID_S = 0.01
ALIVE_GAP_S = 0.5
TICK_SLACK_S = 0.05
MIN_STRETCH_S = 0.5  # changes of M* closer than this (members starting one by one) are merged


@dataclass
class MemberTrack:
    """One member's ticks as arrays (t in seconds from the run's first record)."""

    name: str
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    M: np.ndarray = field(default_factory=lambda: np.zeros(0))
    leader: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stable: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    received: int = 0
    sent: int = 0
    rejects: int = 0
    files: int = 0
    notes: list[str] = field(default_factory=list)


def _file_ticks(file: Path) -> dict[str, Any]:
    """The /tick records of one file as compact arrays (cheap to send back from a worker)."""
    read = read_file(file, topics={"/tick"})
    ticks = read.entries
    counts = read.counts
    return {
        "file": file, "complete": read.complete, "note": read.note,
        "received": read.receives, "sent": counts["/sent"], "rejects": counts["/rejects"],
        "log_time": np.array([e.log_time for e in ticks], dtype=np.int64),
        "x": np.array([e.data["x_after"] for e in ticks], dtype=float),
        "M": np.array([e.data["M"] for e in ticks], dtype=float),
        "leader": np.array([np.nan if e.data.get("leader") is None else e.data["leader"] for e in ticks], dtype=float),
        "stable": np.array([e.data.get("state") == "stable" for e in ticks], dtype=bool),
        "member": [e.data.get("member") for e in ticks] if any("member" in e.data for e in ticks[:1]) else None,
    }


def load_tracks(path: str | Path) -> tuple[dict[str, MemberTrack], int]:
    """Tracks per member; files are read in parallel (one worker per core) when there are several."""
    jobs = [(member, file) for member, files in sorted(member_files(path).items()) for file in files]
    files = [file for _, file in jobs]
    if len(files) > 1 and (os.cpu_count() or 1) > 1:
        with ProcessPoolExecutor(max_workers=min(len(files), os.cpu_count() or 1)) as pool:
            results = list(pool.map(_file_ticks, files))
    else:
        results = [_file_ticks(file) for file in files]
    starts = [int(r["log_time"].min()) for r in results if r["log_time"].size]
    t0 = min(starts) if starts else 0
    parts: dict[str, list[dict[str, Any]]] = {}
    tracks: dict[str, MemberTrack] = {}
    for (member, file), result in zip(jobs, results, strict=True):
        track = tracks.setdefault(member, MemberTrack(member))
        track.files += 1
        track.received += result["received"]
        track.sent += result["sent"]
        track.rejects += result["rejects"]
        if not result["complete"]:
            track.notes.append(f"{file.name}: {result['note']}")
        if result["member"] is None:
            parts.setdefault(member, []).append(result)
            continue
        names = np.array(result["member"])
        for name in dict.fromkeys(result["member"]):  # a simulate --mcap file holds every member
            mask = names == name
            parts.setdefault(str(name), []).append({k: result[k][mask] for k in ("log_time", "x", "M", "leader",
                                                                                 "stable")})
    for name, pieces in parts.items():
        track = tracks.setdefault(name, MemberTrack(name))
        log_time = np.concatenate([p["log_time"] for p in pieces])
        order = np.argsort(log_time, kind="stable")
        track.t = (log_time[order] - t0) / 1e9
        for key in ("x", "M", "leader", "stable"):
            setattr(track, key, np.concatenate([p[key] for p in pieces])[order])
    return {n: t for n, t in tracks.items() if t.t.size}, t0


def _sample(track: MemberTrack, grid: np.ndarray) -> dict[str, np.ndarray]:
    """Values of a member at each grid time: the last tick at or before it; NaN when not alive."""
    times = track.t
    index = np.searchsorted(times, grid, side="right") - 1
    safe = np.clip(index, 0, len(times) - 1)
    # Alive while ticks keep coming: after the last tick before a gap longer than ALIVE_GAP_S (a crash,
    # a stop, a restart) the member is dead from one TICK_SLACK_S on.
    following = np.append(times[1:], np.inf)[safe]
    alive = (index >= 0) & ((following - times[safe] <= ALIVE_GAP_S) | (grid - times[safe] <= TICK_SLACK_S))

    def pick(values: np.ndarray) -> np.ndarray:
        return np.where(alive, values.astype(float)[safe], np.nan)

    return {"x": pick(track.x), "M": pick(track.M), "leader": pick(track.leader), "stable": pick(track.stable)}


def analyze(path: str | Path, grid_s: float = GRID_S) -> dict[str, Any]:
    tracks, _ = load_tracks(path)
    if not tracks:
        raise ValueError(f"{path}: no tick records to analyse")
    end = max(float(t.t[-1]) for t in tracks.values())
    grid = np.arange(0.0, end + grid_s / 2, grid_s)
    names = sorted(tracks)
    sampled = {n: _sample(tracks[n], grid) for n in names}
    M = np.vstack([sampled[n]["M"] for n in names])
    x = np.vstack([sampled[n]["x"] for n in names])
    leader = np.vstack([sampled[n]["leader"] for n in names])
    stable = np.vstack([sampled[n]["stable"] for n in names])
    alive = ~np.isnan(M)
    with np.errstate(all="ignore"):
        mstar = np.where(alive.any(axis=0), np.nanmin(np.where(alive, M, np.inf), axis=0), np.nan)
    agreed = np.all(~alive | ((stable == 1) & (leader == mstar)), axis=0) & alive.any(axis=0)
    raw_changes = [0, *(np.flatnonzero(np.diff(mstar) != 0) + 1).tolist(), grid.size]
    changes = []
    for i, start in enumerate(raw_changes[:-1]):
        lasts = (raw_changes[i + 1] - start) * grid_s >= MIN_STRETCH_S
        if lasts and not np.isnan(mstar[start]):
            changes.append(start)
    result_changes = []
    for i, start in enumerate(changes):
        stop = changes[i + 1] if i + 1 < len(changes) else grid.size
        window = np.flatnonzero(agreed[start:stop])
        settled_at = start + int(window[0]) if window.size else None
        residual = None
        if settled_at is not None:
            span = np.flatnonzero(agreed[start:stop]) + start
            residual = float(np.nanmax(np.abs(np.where(alive[:, span], x[:, span] - mstar[span], np.nan))))
        result_changes.append({
            "t_s": round(float(grid[start]), 3), "mstar": float(mstar[start]),
            "agreed_after_s": None if settled_at is None else round(float(grid[settled_at] - grid[start]), 3),
            "residual_error": residual})
    disagreements = []
    bad = ~agreed
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        disagreements.append({"from_s": round(float(grid[a]), 3), "to_s": round(float(grid[min(b, grid.size - 1)]), 3),
                              "duration_s": round(float((b - a) * grid_s), 3)})
    timeline = []
    for n in names:
        beliefs = []
        track = tracks[n]
        for t, lead, ok in zip(track.t.tolist(), track.leader.tolist(), track.stable.tolist(), strict=True):
            view = int(lead) if ok and lead == lead else None
            if not beliefs or beliefs[-1]["leader"] != view:
                beliefs.append({"from_s": round(t, 3), "leader": view})
        timeline.append({"member": n, "beliefs": beliefs})
    return {
        "path": str(path), "duration_s": round(float(end), 3), "members": names,
        "changes": result_changes, "disagreements": disagreements,
        "agreed_fraction": float(np.mean(agreed)),
        "counts": {n: {"ticks": len(tracks[n].t), "received": tracks[n].received, "sent": tracks[n].sent,
                       "rejects": tracks[n].rejects} for n in names},
        "beliefs": timeline,
        "notes": [note for n in names for note in tracks[n].notes],
        "_series": {"grid": grid, "x": x, "mstar": mstar, "names": names, "M": M, "leader": leader,
                    "stable": stable},
    }


def write_csv(result: dict[str, Any], path: str | Path) -> int:
    series = result["_series"]
    rows = 0
    with open(path, "w", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(["t_s", "member", "x", "M", "mstar", "leader", "stable"])
        for j, t in enumerate(series["grid"]):
            for i, name in enumerate(series["names"]):
                if np.isnan(series["M"][i, j]):
                    continue
                lead = series["leader"][i, j]
                out.writerow([f"{t:.3f}", name, repr(float(series["x"][i, j])), repr(float(series["M"][i, j])),
                              repr(float(series["mstar"][j])), "" if np.isnan(lead) else int(lead),
                              int(series["stable"][i, j] == 1)])
                rows += 1
    return rows


def write_plot(result: dict[str, Any], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = result["_series"]
    fig, axis = plt.subplots(figsize=(11, 4))
    for i, name in enumerate(series["names"]):
        axis.plot(series["grid"], series["x"][i], linewidth=1.0, label=name)
    axis.plot(series["grid"], series["mstar"], "--", color="gray", linewidth=1.4, label="M*")
    for change in result["changes"][1:]:
        axis.axvline(change["t_s"], color="red", alpha=0.35, linewidth=1)
        axis.annotate(f"M*={change['mstar']:g}", (change["t_s"], float(np.nanmax(series["mstar"]))),
                      fontsize=8, color="red", rotation=90, va="top")
    axis.set_xlabel("time (s)")
    axis.set_ylabel("estimate")
    axis.set_title(f"{Path(result['path']).name}: estimates of every member, M* dashed, changes of M* in red")
    axis.grid(True, alpha=0.3)
    axis.legend(loc="upper right", fontsize="small", ncol=min(len(series["names"]) + 1, 6))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
