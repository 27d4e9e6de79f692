"""The ``leader-elect`` command line: a thin edge over the core. Every command and option is declared
once (``commands``); argparse runs them (``parse``) and typer, loaded only for ``--help`` and bad
input, explains them (``app``); each command group's body is a module of its own that imports what it
needs when it runs, so a control command does not load the simulator.
"""

from __future__ import annotations

import sys


def main() -> None:
    import os

    from . import parse

    completing = any(name.startswith("_") and name.endswith("_COMPLETE") for name in os.environ)
    if not completing and parse.run(sys.argv[1:]):  # a shell asking for completions asks typer
        return
    from .app import app

    app()
