"""The ``leader-elect`` command line: a thin typer edge over the core, one module per command group.

Commands import what they need when they run, so a control command does not load the simulator.
"""

from __future__ import annotations

from . import cluster, control, keys, member, record, sim  # noqa: F401 - each registers its commands
from .common import app


def main() -> None:
    app()
