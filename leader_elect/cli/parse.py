"""Every command runs from here, parsed off the one table (``commands``) by a reader of its own, without
loading typer or argparse: typer alone costs several times a control command's whole run, and argparse
(with the gettext, locale, shutil and re it loads, and the parser it builds) was a third of what a command
added to the interpreter's start (benchmarks/control_commands.py); a restarted member is away for all of
its start-up.

It reads what argparse would of this table (``--flag VALUE``, ``--flag=VALUE``, flags, repeated options,
positional arguments anywhere), and anything it does not fully understand (``--help``, no command, an
unknown or abbreviated option, a missing or bad value, a value that looks like an option, ``--`` but for
`run`'s command) it leaves to typer (``app``), which prints its usual help or error from the same table.
"""

from __future__ import annotations

import os

from .commands import find
from .spec import REQUIRED, Command, Opt

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:
    from typing import Any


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


def _read(command: Command, argv: list[str]) -> dict[str, Any] | None:
    """``command``'s options and positional arguments in ``argv``, converted, as argparse reads them with no
    abbreviations: every option's name, an option not given holding _UNSET (``env`` commands: the
    environment may fill it), its default, or None when repeatable; None for anything not fully understood.
    ValueError for a value that does not convert."""
    flags = {option.flag: option for option in command.options if option.flag is not None}
    positionals = [option for option in command.options if option.flag is None]
    parsed = {option.name: None if option.many else _UNSET if command.env else option.default_value
              for option in command.options}
    given: set[str] = set()
    texts: list[str] = []
    at = 0
    while at < len(argv):
        word = argv[at]
        at += 1
        if not word.startswith("-") or word == "-":
            texts.append(word)
            continue
        flag, equals, text = word.partition("=")
        option = flags.get(flag)
        if option is None:
            return None
        given.add(option.name)
        if option.kind == "bool":
            if equals:
                return None
            parsed[option.name] = True
            continue
        if not equals:
            if at == len(argv) or argv[at].startswith("-"):
                return None
            text = argv[at]
            at += 1
        value = _converter(option)(text)
        parsed[option.name] = [*(parsed[option.name] or ()), value] if option.many else value
    if len(texts) != len(positionals) or any(option.default is REQUIRED and option.name not in given
                                             for option in flags.values()):
        return None
    for option, text in zip(positionals, texts, strict=True):
        parsed[option.name] = _converter(option)(text)
    return parsed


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


def values(command: Command, argv: list[str]) -> dict[str, Any] | None:
    """The body's arguments for ``command``'s own ``argv`` (after its words); None to leave it to typer."""
    command_line = None
    if command.after_dashes and "--" in argv:
        split = argv.index("--")
        argv, command_line = argv[:split], argv[split + 1:]
    try:
        parsed = _read(command, argv)
        if parsed is None:
            return None
        _fill_unset(command, parsed)
    except ValueError:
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
            parsed[option.name] = from_env if from_env is not None else ([] if option.many else option.default_value)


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
