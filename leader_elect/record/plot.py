"""The picture of an analysed run: every estimate over time, and under it who each member named.

Top: the estimates, M* dashed (drawn only over the stretches of M* that lasted
MIN_STRETCH_S, so members starting or stopping one by one draw no spike), changes of M*
in red. Bottom, on the same time axis: one row per member, coloured by the leader it
named as stable, grey while it was electing, blank while it was not running.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .analysis import stretches

ELECTING_COLOUR = "#b0b0b0"


def lasting_mstar(series: dict[str, Any]) -> np.ndarray:
    """M* where it held for at least MIN_STRETCH_S; NaN elsewhere (start-up and shut-down)."""
    shown = np.full(series["mstar"].shape, np.nan)
    for a, b, level in series["lasting"]:
        shown[a:b] = level
    return shown


def write_plot(result: dict[str, Any], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    series = result["_series"]
    names, grid = series["names"], series["grid"]
    step = float(grid[1] - grid[0]) if grid.size > 1 else 0.01
    rows = len(names)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(11, 4 + 0.28 * rows),
                                      gridspec_kw={"height_ratios": [3, max(1.0, 0.3 * rows)]})
    for i, name in enumerate(names):
        top.plot(grid, series["x"][i], linewidth=1.0, label=name)
    mstar = lasting_mstar(series)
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

    named = np.where(series["stable"] == 1, series["leader"], np.nan)
    leaders = sorted({int(v) for v in named[np.isfinite(named)].ravel().tolist()})
    palette = plt.get_cmap("tab10" if len(leaders) <= 10 else "tab20")
    colours = {leader: palette(i % palette.N) for i, leader in enumerate(leaders)}
    for i in range(rows):
        alive = ~np.isnan(series["M"][i])
        code = np.where(alive, np.where(np.isnan(named[i]), -1.0, named[i]), np.nan)  # -1: electing
        spans: dict[Any, list[tuple[float, float]]] = {}
        for a, b, value in stretches(code):
            if not np.isnan(value):
                spans.setdefault(ELECTING_COLOUR if value < 0 else colours[int(value)], []).append(
                    (float(grid[a]), (b - a) * step))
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
