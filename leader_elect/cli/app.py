"""The typer application, built from the one table (``commands``): it prints ``--help`` and the errors
of bad input, which the command path (``parse``) leaves to it, and runs the same bodies."""

from __future__ import annotations

import inspect
import sys
from collections.abc import Callable
from typing import Any

import typer

from .commands import COMMANDS, GROUPS
from .spec import Command, Opt

app = typer.Typer(no_args_is_help=True, help="Dynamic leader election by minimum sharing.")


def _version(shown: bool) -> None:
    if shown:
        from .common import say, version_line

        say(version_line())
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """Dynamic leader election by minimum sharing (the paper's excited update)."""


def _parameter(option: Opt, env: bool) -> inspect.Parameter:
    """``option`` as typer reads a parameter: its annotation says the type, its default the declaration."""
    kind: Any = option.value_type
    annotation = list[kind] if option.many else (kind | None if option.may_be_none else kind)
    default = [] if option.many else option.default_value
    declared = typer.Argument(default, help=option.help) if option.flag is None else \
        typer.Option(default, option.flag, help=option.help, min=option.minimum,
                     envvar=option.env_name if env else None)
    return inspect.Parameter(option.name, inspect.Parameter.KEYWORD_ONLY, default=declared, annotation=annotation)


def _callback(command: Command) -> Callable[..., None]:
    """A function with ``command``'s options as its signature, which typer registers and calls."""
    def callback(**values: Any) -> None:
        if command.after_dashes:  # click drops the "--" that ends the member's options: read it off argv
            context: typer.Context = values.pop("ctx")
            values["command"] = list(context.args) if "--" in sys.argv[1:] else None
        command.call(values)

    parameters = [_parameter(option, command.env) for option in command.options]
    if command.after_dashes:
        parameters.insert(0, inspect.Parameter("ctx", inspect.Parameter.KEYWORD_ONLY, annotation=typer.Context))
    callback.__signature__ = inspect.Signature(parameters)  # type: ignore[attr-defined]
    callback.__annotations__ = {p.name: p.annotation for p in parameters}
    callback.__doc__ = command.help
    callback.__name__ = command.words[-1].replace("-", "_")
    return callback


def _build() -> None:
    groups = {name: typer.Typer(no_args_is_help=True, help=text) for name, text in GROUPS.items()}
    for name, group in groups.items():
        app.add_typer(group, name=name)
    for command in COMMANDS:
        where = groups[command.words[0]] if len(command.words) > 1 else app
        settings = {"allow_extra_args": True} if command.after_dashes else None
        where.command(command.words[-1], context_settings=settings)(_callback(command))


_build()
