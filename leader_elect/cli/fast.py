"""The fast path: `leader`, `is-leader`, `status`, `set-id` and `step-down` answered without loading
typer (which alone takes longer than a probe should: benchmarks/control_commands.py).

It parses the same options as the typer commands (``control``) and runs the same code
(``asking``). Anything it does not fully understand (``--help``, an unknown option, a missing
value) it leaves to typer, which then prints its usual help or error.
"""

from __future__ import annotations

import argparse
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


def run(argv: list[str]) -> bool:
    """Run ``argv`` if it is a control command this path knows in full; False to leave it to typer."""
    if not argv or argv[0] not in COMMANDS or any(a in ("--help", "-h") or a.startswith("--help") for a in argv):
        return False
    command = argv[0]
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
