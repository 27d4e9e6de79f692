"""What a trajectory did after each change of M*: settling time and residual error.

Settling uses the 1% band of issue 2: the number of iterations after a change of
M* until every estimate of that network is within 1% of M* and stays there until
the next change (None if it never settles in that window).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..core import defaults
from .arrays import Trajectory

BAND = 0.01


@dataclass(frozen=True)
class Segment:
    network: str
    start: int
    end: int
    mstar: float
    previous_mstar: float | None
    settle_iterations: int | None
    readout_iterations: int | None
    final_error: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def segments(trajectory: Trajectory, band: float = BAND) -> list[Segment]:
    """One Segment per network and per interval of constant M*."""
    result = []
    for network in sorted(set(trajectory.networks)):
        columns = [i for i, n in enumerate(trajectory.networks) if n == network]
        x = trajectory.x[:, columns]
        mstar = np.nanmin(trajectory.mstar[:, columns], axis=1)
        error = np.nanmax(np.abs(x - mstar[:, None]), axis=1)
        misread = np.any((np.floor(x + defaults.READOUT_TOLERANCE) != mstar[:, None]) & ~np.isnan(x), axis=1)
        changes = np.flatnonzero(np.diff(mstar) != 0) + 1
        bounds = [0, *changes.tolist(), trajectory.horizon]
        previous = None
        for start, end in zip(bounds[:-1], bounds[1:], strict=False):
            level = float(mstar[start])
            settle = _first_good_for_good(error[start:end] > band * level)
            readout = _first_good_for_good(misread[start:end])
            result.append(Segment(network, start, end, level, previous, settle, readout, float(error[end - 1])))
            previous = level
    return result


def _first_good_for_good(bad: np.ndarray) -> int | None:
    """Index from which ``bad`` stays False to the end; None if it is bad at the end."""
    indices = np.flatnonzero(bad)
    if indices.size == 0:
        return 0
    return None if indices[-1] == bad.size - 1 else int(indices[-1] + 1)


def summary(trajectory: Trajectory) -> dict[str, object]:
    """The JSON summary printed by ``leader-elect simulate --json``."""
    segs = segments(trajectory)
    return {
        "law": trajectory.law,
        "horizon": trajectory.horizon,
        "members": trajectory.names,
        "changes": [s.to_dict() for s in segs],
        "final_error": {s.network: s.final_error for s in segs if s.end == trajectory.horizon},
    }
