"""Every command runs from here, parsed by argparse off the one table (``commands``), without loading
typer: typer alone costs several times a control command's whole run (benchmarks/control_commands.py),
and a restarted member is away for all of its start-up.

Anything this path does not fully understand (``--help``, no command, an unknown option, a missing or
bad value) it leaves to typer (``app``), which prints its usual help or error from the same table.
"""

from __future__ import annotations

import argparse
import os

from .commands import find
from .spec import REQUIRED, Command, Opt

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:
    from typing import Any


class _NotOurs(Exception):
    """The arguments are not ones this path handles: typer will say what is wrong."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _NotOurs(message)  # never print or exit here


def _converter(option: Opt):  # noqa: ANN202
    """How a value of ``option`` is read from text: its type, and for an integer with a minimum, that too."""
    if option.minimum is None:
        return option.value_type

    def convert(text: str) -> int:
        value = int(text)
        if value < option.minimum:  # type: ignore[operator]
            raise ValueError(f"{value} < {option.minimum}")
        return value
    return convert


#: What an option of an ``env`` command holds when the command line did not give it.
_UNSET: Any = object()


def _add(parser: argparse.ArgumentParser, option: Opt, unset: bool) -> None:
    """``option`` as argparse reads it; with ``unset``, its default is _UNSET so the environment can fill it."""
    convert = _converter(option)
    default = _UNSET if unset else ([] if option.many else option.default)
    if option.flag is None:
        parser.add_argument(option.name, type=convert)
    elif option.kind == "bool":
        parser.add_argument(option.flag, dest=option.name, action="store_true", default=default)
    elif option.many:  # argparse appends to a list default: start from None and fill in after
        parser.add_argument(option.flag, dest=option.name, type=convert, action="append", default=None)
    elif option.default is REQUIRED:
        parser.add_argument(option.flag, dest=option.name, type=convert, required=True)
    else:
        parser.add_argument(option.flag, dest=option.name, type=convert, default=default)


#: How click reads a flag from the environment (BoolParamType), so both paths read it alike.
_TRUE, _FALSE = {"1", "true", "t", "yes", "y", "on"}, {"0", "false", "f", "no", "n", "off"}


def _from_env(option: Opt) -> Any:
    """``option``'s value in the environment, converted as typer would; None if unset or empty (click's rule);
    ValueError if it does not convert (typer then says which variable)."""
    text = os.environ.get(option.env_name)
    if not text:
        return None
    if option.kind == "bool":
        word = text.strip().lower()
        if word not in _TRUE | _FALSE:
            raise ValueError(text)
        return word in _TRUE
    convert = _converter(option)
    return [convert(part) for part in text.split()] if option.many else convert(text)


def parser_for(command: Command) -> argparse.ArgumentParser:
    """``command``'s options as argparse reads them: no abbreviations, no help, no printing."""
    parser = _Parser(prog=f"leader-elect {' '.join(command.words)}", add_help=False, exit_on_error=False,
                     allow_abbrev=False)
    for option in command.options:
        _add(parser, option, command.env)
    return parser


def values(command: Command, argv: list[str]) -> dict[str, Any] | None:
    """The body's arguments for ``command``'s own ``argv`` (after its words); None to leave it to typer."""
    command_line = None
    if command.after_dashes and "--" in argv:
        split = argv.index("--")
        argv, command_line = argv[:split], argv[split + 1:]
    try:
        parsed = vars(parser_for(command).parse_args(argv))
        _fill_unset(command, parsed)
    except (argparse.ArgumentError, _NotOurs, ValueError):
        return None
    if command.after_dashes:
        parsed["command"] = command_line
    return parsed


def _fill_unset(command: Command, parsed: dict[str, Any]) -> None:
    """Options the command line did not give: the environment's value (``env`` commands, unless the command
    line gave an option that excludes it), else the default."""
    given = [o for o in command.options if o.flag is not None and parsed[o.name] not in (_UNSET, None)]
    excluded = {name for option in given for name in option.excludes} if command.env else set()
    for option in command.options:
        value = parsed[option.name]
        if value is _UNSET or (option.many and value is None):
            from_env = _from_env(option) if command.env and option.name not in excluded else None
            parsed[option.name] = from_env if from_env is not None else ([] if option.many else option.default)


def run(argv: list[str]) -> bool:
    """Run ``argv`` if it is a command this path knows in full; False to leave it to typer."""
    if argv == ["--version"]:
        from .common import say, version_line

        say(version_line())
        return True
    command = find(argv)
    options = argv[:argv.index("--")] if "--" in argv else argv  # what follows "--" is `run`'s command's
    if command is None or any(a in ("--help", "-h") or a.startswith("--help") for a in options):
        return False
    parsed = values(command, argv[len(command.words):])
    if parsed is None:
        return False
    command.call(parsed)
    return True
