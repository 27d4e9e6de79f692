"""The ``leader-elect`` command line: a thin edge over the core. Every command and option is declared
once (``commands``); a reader of its own runs them (``parse``) and typer, loaded only for ``--help`` and bad
input, explains them (``app``); each command group's body is a module of its own that imports what it
needs when it runs, so a control command does not load the simulator.
"""

from __future__ import annotations

import sys

#: A shell's exit code for a command whose reader went away (128 + SIGPIPE).
EXIT_BROKEN_PIPE = 141


def main() -> None:
    """The command; output cut short by its reader (``| head``) ends it quietly, as a shell tool does."""
    try:
        _main()
    except BrokenPipeError:
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing more to flush at exit
        raise SystemExit(EXIT_BROKEN_PIPE) from None


def _main() -> None:
    import os

    from . import parse

    completing = any(name.startswith("_") and name.endswith("_COMPLETE") for name in os.environ)
    if not completing and parse.run(sys.argv[1:]):  # a shell asking for completions asks typer
        return
    from .app import app

    app()
