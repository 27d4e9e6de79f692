"""Every command runs from here, parsed by argparse off the one table (``commands``), without loading
typer: typer alone costs several times a control command's whole run (benchmarks/control_commands.py),
and a restarted member is away for all of its start-up.

Anything this path does not fully understand (``--help``, no command, an unknown option, a missing or
bad value) it leaves to typer (``app``), which prints its usual help or error from the same table.
"""

from __future__ import annotations

import argparse
from typing import Any

from .commands import find
from .spec import REQUIRED, Command, Opt


class _NotOurs(Exception):
    """The arguments are not ones this path handles: typer will say what is wrong."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _NotOurs(message)  # never print or exit here


def _at_least(option: Opt):  # noqa: ANN202
    def convert(text: str) -> int:
        value = int(text)
        if value < option.minimum:  # type: ignore[operator]
            raise ValueError(f"{value} < {option.minimum}")
        return value
    return convert


def _add(parser: argparse.ArgumentParser, option: Opt) -> None:
    convert = _at_least(option) if option.minimum is not None else option.value_type
    if option.flag is None:
        parser.add_argument(option.name, type=convert)
    elif option.kind == "bool":
        parser.add_argument(option.flag, dest=option.name, action="store_true")
    elif option.many:
        parser.add_argument(option.flag, dest=option.name, type=convert, action="append", default=[])
    elif option.default is REQUIRED:
        parser.add_argument(option.flag, dest=option.name, type=convert, required=True)
    else:
        parser.add_argument(option.flag, dest=option.name, type=convert, default=option.default)


def parser_for(command: Command) -> argparse.ArgumentParser:
    """``command``'s options as argparse reads them: no abbreviations, no help, no printing."""
    parser = _Parser(prog=f"leader-elect {' '.join(command.words)}", add_help=False, exit_on_error=False,
                     allow_abbrev=False)
    for option in command.options:
        _add(parser, option)
    return parser


def values(command: Command, argv: list[str]) -> dict[str, Any] | None:
    """The body's arguments for ``command``'s own ``argv`` (after its words); None to leave it to typer."""
    command_line = None
    if command.after_dashes and "--" in argv:
        split = argv.index("--")
        argv, command_line = argv[:split], argv[split + 1:]
    try:
        parsed = vars(parser_for(command).parse_args(argv))
    except (argparse.ArgumentError, _NotOurs):
        return None
    if command.after_dashes:
        parsed["command"] = command_line
    return parsed


def run(argv: list[str]) -> bool:
    """Run ``argv`` if it is a command this path knows in full; False to leave it to typer."""
    command = find(argv)
    options = argv[:argv.index("--")] if "--" in argv else argv  # what follows "--" is `run`'s command's
    if command is None or any(a in ("--help", "-h") or a.startswith("--help") for a in options):
        return False
    parsed = values(command, argv[len(command.words):])
    if parsed is None:
        return False
    command.call(parsed)
    return True
