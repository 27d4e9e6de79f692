"""How a command and its options are declared, without typer: the one table (``commands``) is read
by both the reader that runs every command (``parse``) and the typer app that prints help
and errors (``app``), so an option is written once and a command starts without loading typer."""

from __future__ import annotations

import importlib
from collections import namedtuple
from collections.abc import Callable

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:
    from typing import Any

#: The default of an option that must be given (typer's ``...``).
REQUIRED: Any = ...

#: Options of a command with ``env`` also come from ``LEADER_ELECT_<OPTION>`` (``--tick-ms``: LEADER_ELECT_TICK_MS).
ENV_PREFIX = "LEADER_ELECT_"

#: The value types an option may have, besides "Path": what ``parse`` converts with and typer annotates with.
#: "Path" is pathlib's, imported only when an option of that kind is read (``Opt.value_type``): pathlib and
#: the ``re`` it loads were a tenth of what a control command adds to the interpreter's start.
KINDS: dict[str, type] = {"str": str, "int": int, "float": float, "bool": bool}


class Opt(namedtuple("Opt", "name flag kind default help many minimum excludes",
                      defaults=(None, "", False, None, ()))):
    """One option (``flag`` set) or positional argument (``flag`` None) of a command: ``name`` the body's
    parameter, ``kind`` a key of KINDS or "Path", ``many`` repeatable (a list, [] when absent), ``excludes`` options
    that set the same thing another way (``--id``, ``--id-from-hostname``): given on the command line, this
    one keeps their values out of the environment (the command line wins as a whole). A plain namedtuple:
    typing's NamedTuple would load typing on every command's start."""

    __slots__ = ()
    name: str
    flag: str | None
    kind: str
    default: Any
    help: str
    many: bool
    minimum: int | None
    excludes: tuple[str, ...]

    @property
    def value_type(self) -> type:
        if self.kind == "Path":
            from pathlib import Path

            return Path
        return KINDS[self.kind]

    @property
    def default_value(self) -> Any:
        """The default as the body gets it: a Path option's is declared as text (no pathlib at import)."""
        if self.kind == "Path" and isinstance(self.default, str):
            return self.value_type(self.default)
        return self.default

    @property
    def may_be_none(self) -> bool:
        return self.default is None and not self.many

    @property
    def env_name(self) -> str:
        """The environment variable this option is read from when the command line does not give it."""
        return ENV_PREFIX + (self.flag or self.name).lstrip("-").upper().replace("-", "_")


class Command(namedtuple("Command", "words body help options after_dashes env", defaults=((), False, False))):
    """A command: its words (``("keys", "generate")``), its options, and the body that runs it,
    named as ``module:function`` under ``leader_elect.cli`` and imported only when it runs;
    ``after_dashes`` (`run`): a command follows ``--``, handed to the body as ``command``; ``env``: its
    options also come from the environment (ENV_PREFIX): command line > env > rest."""

    __slots__ = ()
    words: tuple[str, ...]
    body: str
    help: str
    options: tuple[Opt, ...]
    after_dashes: bool
    env: bool

    def function(self) -> Callable[..., None]:
        module, name = self.body.split(":")
        return getattr(importlib.import_module(f"leader_elect.cli.{module}"), name)

    def call(self, values: dict[str, Any]) -> None:
        self.function()(**values)
