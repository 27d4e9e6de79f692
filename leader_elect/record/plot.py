"""The picture of an analysed run: every estimate over time, and under it who each member named.

Top: the estimates, M* dashed (drawn only over the stretches of M* that lasted
MIN_STRETCH_S, so members starting or stopping one by one draw no spike), changes of M*
in red. Bottom, on the same time axis: one row per member, coloured by the leader it
named as stable, grey while it was electing, blank while it was not running.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import BLOCK_POINTS, RunSeries, stretches

ELECTING_COLOUR = "#b0b0b0"
#: Points drawn per line, at most: more than the picture has pixels. A longer window is drawn in
#: buckets of grid points: each estimate as its lowest and highest in the bucket (no spike is
#: lost), the rest as at the bucket's first point.
PLOT_POINTS = 20_000


def lasting_mstar(series: RunSeries) -> np.ndarray:
    """M* where it held for at least MIN_STRETCH_S; NaN elsewhere (start-up and shut-down)."""
    shown = np.full(series.mstar.shape, np.nan)
    for a, b, level in series.lasting:
        shown[a:b] = level
    return shown


def thinned(series: RunSeries, step: int) -> dict[str, np.ndarray]:
    """The series in buckets of ``step`` grid points: ``t``, each bucket's first time; ``low`` and
    ``high``, every member's lowest and highest x in it; ``M``, ``leader``, ``stable`` at its first
    point. Sampled a block at a time (a whole day of the grid would not fit in memory)."""
    block_points = step * max(1, BLOCK_POINTS // step)
    parts: dict[str, list[np.ndarray]] = {key: [] for key in ("low", "high", "M", "leader", "stable")}
    for _, block in series.blocks(block_points):
        x = block["x"]
        buckets = math.ceil(x.shape[1] / step)
        padded = np.full((x.shape[0], buckets * step), np.nan)
        padded[:, :x.shape[1]] = x
        with warnings.catch_warnings():  # a bucket where a member was not running: NaN, as wanted
            warnings.simplefilter("ignore", RuntimeWarning)
            parts["low"].append(np.nanmin(padded.reshape(x.shape[0], buckets, step), axis=2))
            parts["high"].append(np.nanmax(padded.reshape(x.shape[0], buckets, step), axis=2))
        for key in ("M", "leader", "stable"):
            parts[key].append(block[key][:, ::step])
    thin = {key: np.hstack(values) for key, values in parts.items()}
    thin["t"] = series.grid[::step]
    return thin


def write_plot(result: dict[str, Any], path: str | Path, points: int = PLOT_POINTS) -> None:
    """The picture of ``result`` (``analysis.analyze``) as a PNG at ``path``, at most ``points`` a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    series: RunSeries = result["_series"]
    names, size = series.names, series.grid.size
    step = max(1, math.ceil(size / points))
    thin = thinned(series, step)
    grid = thin["t"]
    spacing = step * (float(series.grid[1] - series.grid[0]) if size > 1 else 0.01)
    rows = len(names)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(11, 4 + 0.28 * rows),
                                      gridspec_kw={"height_ratios": [3, max(1.0, 0.3 * rows)]})
    for i, name in enumerate(names):
        if step == 1:
            top.plot(grid, thin["low"][i], linewidth=1.0, label=name)
        else:  # each bucket drawn from its lowest to its highest estimate
            top.plot(np.repeat(grid, 2), np.column_stack([thin["low"][i], thin["high"][i]]).ravel(),
                     linewidth=1.0, label=name)
    mstar = lasting_mstar(series)[::step]
    top.plot(grid, mstar, "--", color="gray", linewidth=1.4, label="M*")
    peak = float(np.nanmax(mstar)) if np.isfinite(mstar).any() else 1.0
    for change in result["changes"][1:]:
        top.axvline(change["t_s"], color="red", alpha=0.35, linewidth=1)
        top.annotate(f"M*={change['mstar']:g}", (change["t_s"], peak), fontsize=8, color="red", rotation=90, va="top")
    top.set_ylabel("estimate")
    top.set_title(f"{Path(result['path']).name}: estimates, M* dashed, changes of M* in red; "
                  "below, the leader each member named")
    top.grid(True, alpha=0.3)
    top.legend(loc="upper right", fontsize="small", ncol=min(rows + 1, 6))

    named = np.where(thin["stable"] == 1, thin["leader"], np.nan)
    leaders = sorted({int(v) for v in named[np.isfinite(named)].ravel().tolist()})
    palette = plt.get_cmap("tab10" if len(leaders) <= 10 else "tab20")
    colours = {leader: palette(i % palette.N) for i, leader in enumerate(leaders)}
    for i in range(rows):
        alive = ~np.isnan(thin["M"][i])
        code = np.where(alive, np.where(np.isnan(named[i]), -1.0, named[i]), np.nan)  # -1: electing
        spans: dict[Any, list[tuple[float, float]]] = {}
        for a, b, value in stretches(code):
            if not np.isnan(value):
                spans.setdefault(ELECTING_COLOUR if value < 0 else colours[int(value)], []).append(
                    (float(grid[a]), (b - a) * spacing))
        for colour, bars in spans.items():
            bottom.broken_barh(bars, (i - 0.4, 0.8), facecolors=colour, linewidth=0)
    bottom.set_yticks(range(rows), names, fontsize="small")
    bottom.set_ylim(-0.6, rows - 0.4)
    bottom.invert_yaxis()
    bottom.set_xlabel("time (s)")
    legend = [Patch(color=colours[leader], label=f"leader {leader}") for leader in leaders]
    legend.append(Patch(color=ELECTING_COLOUR, label="electing"))
    bottom.legend(handles=legend, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
