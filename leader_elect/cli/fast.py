"""The fast path: `leader`, `is-leader`, `status`, `set-id` and `step-down` answered without loading
typer (which alone takes longer than a probe should: benchmarks/control_commands.py), and `member`
and `run` started without typer's per-call argument coercion (it loads pydantic: a third of a member's
start-up, and a restarted member is away for all of it).

It parses the same options as the typer commands (``control``; ``member``'s are read off its
typer signature, so they are written once) and runs the same code (``asking``, ``member``).
Anything it does not fully understand (``--help``, an unknown option, a missing value) it leaves
to typer, which then prints its usual help or error.
"""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path

from . import asking

COMMANDS = ("leader", "is-leader", "status", "set-id", "step-down")


class _NotOurs(Exception):
    """The arguments are not ones this path handles: typer will say what is wrong."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise _NotOurs(message)  # never print or exit here


def _parser(command: str) -> argparse.ArgumentParser:
    parser = _Parser(prog=f"leader-elect {command}", add_help=False, exit_on_error=False)
    parser.add_argument("--connect", required=True)
    parser.add_argument("--timeout", type=float, default=None if command == "leader" else asking.DEFAULT_TIMEOUT_S)
    parser.add_argument("--keys", type=Path)
    parser.add_argument("--key-name")
    if command != "is-leader":
        parser.add_argument("--json", action="store_true")
    if command == "leader":
        parser.add_argument("--wait", action="store_true")
    if command == "is-leader":
        parser.add_argument("--quiet", action="store_true")
    if command == "set-id":
        parser.add_argument("new_id")
    if command == "step-down":
        parser.add_argument("--for", dest="for_s", type=float, default=30.0)
    return parser


#: How ``member``'s option types (its annotations, as strings) are parsed; a type not here goes to typer.
_VALUE_TYPES = {"str": str, "float": float, "int": int, "Path": Path}


def member_parser() -> argparse.ArgumentParser | None:
    """``member``'s options, read off its typer signature; None if one has a type this path does not parse."""
    from . import member as command

    parser = _Parser(prog="leader-elect member", add_help=False, exit_on_error=False, allow_abbrev=False)
    for name, parameter in inspect.signature(command.member).parameters.items():
        option, kind = parameter.default, str(parameter.annotation).removesuffix(" | None")
        flag = option.param_decls[0]
        if kind == "bool":
            parser.add_argument(flag, dest=name, action="store_true")
        elif kind == "list[str]":
            parser.add_argument(flag, dest=name, action="append", default=[])
        elif kind in _VALUE_TYPES:
            parser.add_argument(flag, dest=name, type=_VALUE_TYPES[kind], default=option.default)
        else:
            return None
    return parser


def _member(argv: list[str]) -> bool:
    """``member`` with its options parsed here; False (nothing run) for anything typer should see."""
    import typer

    from . import member as command

    parser = member_parser()
    if parser is None:
        return False
    try:
        args = parser.parse_args(argv)
    except (argparse.ArgumentError, _NotOurs):
        return False
    try:
        command.member(**vars(args))
    except typer.Exit as done:
        raise SystemExit(done.exit_code) from None
    return True


def _run(argv: list[str]) -> bool:
    """``run [member options] -- CMD ARGS...``: a member with the hidden ``--leader-command`` (its own
    ``--grace-s`` is the member's hidden one); False for anything typer should see."""
    if "--" not in argv or argv.index("--") == len(argv) - 1:
        return False  # typer says what is missing
    split = argv.index("--")
    return _member([*argv[:split], "--leader-command", json.dumps(argv[split + 1:])])


def run(argv: list[str]) -> bool:
    """Run ``argv`` if it is a command this path knows in full; False to leave it to typer."""
    if not argv or argv[0] not in (*COMMANDS, "member", "run") or \
            any(a in ("--help", "-h") or a.startswith("--help") for a in argv):
        return False
    command = argv[0]
    if command == "member":
        return _member(argv[1:])
    if command == "run":
        return _run(argv[1:])
    try:
        args = _parser(command).parse_args(argv[1:])
    except (argparse.ArgumentError, _NotOurs):
        return False
    if command == "leader":
        asking.leader(args.connect, args.json, args.timeout, args.wait, args.keys, args.key_name)
    elif command == "is-leader":
        asking.is_leader(args.connect, args.timeout, args.keys, args.key_name, args.quiet)
    elif command == "status":
        asking.status(args.connect, args.json, args.timeout, args.keys, args.key_name)
    elif command == "set-id":
        asking.set_id(args.new_id, args.connect, args.json, args.timeout, args.keys, args.key_name)
    else:
        asking.step_down(args.connect, args.for_s, args.json, args.timeout, args.keys, args.key_name)
    return True
