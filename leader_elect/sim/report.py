"""Writing a trajectory: the long-format CSV and the paper-style plot.

CSV header ``t,member,x,M,mstar``: one row per member present at iteration t, for
t = 0 .. horizon-1; numbers are written with ``repr`` so they read back exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .arrays import Trajectory

CSV_HEADER = "t,member,x,M,mstar\n"


def write_csv(trajectory: Trajectory, path: str | Path) -> int:
    """Write the long-format CSV; returns the number of data rows."""
    rows = 0
    present = trajectory.present
    with open(path, "w", encoding="utf-8", newline="") as out:
        out.write(CSV_HEADER)
        for t in range(trajectory.horizon):
            columns = np.flatnonzero(present[t])
            x, M, mstar = trajectory.x[t], trajectory.M[t], trajectory.mstar[t]
            out.write("".join(
                f"{t},{trajectory.names[i]},{float(x[i])!r},{float(M[i])!r},{float(mstar[i])!r}\n" for i in columns
            ))
            rows += columns.size
    return rows


def write_plot(trajectory: Trajectory, path: str | Path, title: str = "") -> None:
    """Estimates over iterations with M* dashed, like the paper's Figures 2 to 5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    networks = sorted(set(trajectory.networks))
    fig, axes = plt.subplots(len(networks), 1, figsize=(10, 3.2 * len(networks)), squeeze=False, sharex=True)
    t = np.arange(trajectory.horizon)
    for axis, network in zip(axes[:, 0], networks, strict=False):
        columns = [i for i, n in enumerate(trajectory.networks) if n == network]
        for i in columns:
            axis.plot(t, trajectory.x[:, i], linewidth=1.0, label=f"x_{trajectory.names[i]}")
        mstar = np.nanmin(trajectory.mstar[:, columns], axis=1)
        axis.plot(t, mstar, "--", color="gray", linewidth=1.2, label="M*")
        axis.set_ylabel("estimate")
        axis.set_title(f"{title} ({trajectory.law})" + (f" network {network}" if len(networks) > 1 else ""))
        axis.legend(loc="upper right", fontsize="small", ncol=min(len(columns) + 1, 5))
        axis.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("iteration t")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
