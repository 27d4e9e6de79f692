"""The ``leader-elect`` command line: a thin typer edge over the core, one module per command group.

Control commands that a script or a probe runs often take the fast path (``fast``) and never
load typer; everything else goes through the typer app. Commands import what they need when
they run, so a control command does not load the simulator.
"""

from __future__ import annotations

import sys


def main() -> None:
    from . import fast

    if fast.run(sys.argv[1:]):
        return
    from . import cluster, control, keys, member, record, sim  # noqa: F401 - each registers its commands
    from .app import app

    app()
