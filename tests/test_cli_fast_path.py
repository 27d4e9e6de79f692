"""The command line's fast path (cli/fast.py) parses `member` exactly as typer does, and leaves to
typer whatever it does not fully understand; `member` and `run` start through it for real."""

from __future__ import annotations

import functools
import inspect
import subprocess
import sys
from pathlib import Path

import pytest
import typer.main

from leader_elect.cli import fast
from leader_elect.cli import member as member_cli
from leader_elect.cli.app import app

#: A value of each option type, as typed on a command line.
SAMPLES = {"str": "7", "float": "12.5", "int": "9123", "Path": "some/dir"}


def every_option() -> list[str]:
    """argv giving every option of `member` a value (a list option twice)."""
    argv: list[str] = []
    for parameter in inspect.signature(member_cli.member).parameters.values():
        flag = parameter.default.param_decls[0]
        kind = str(parameter.annotation).removesuffix(" | None")
        if kind == "bool":
            argv.append(flag)
        elif kind == "list[str]":
            argv += [flag, "tcp://127.0.0.1:1", flag, "tcp://127.0.0.1:2"]
        else:
            argv += [flag, SAMPLES[kind]]
    return argv


def typer_params(argv: list[str]) -> dict:
    command = typer.main.get_command(app).commands["member"]  # type: ignore[attr-defined]
    return command.make_context("member", list(argv)).params


@pytest.mark.parametrize("argv", [[], every_option(), ["--id=4", "--peer", "tcp://h:1", "--no-record"]],
                         ids=["defaults", "every-option", "equals-form"])
def test_the_fast_path_parses_member_as_typer_does(argv: list[str]) -> None:
    parser = fast.member_parser()
    assert parser is not None, "every option of `member` has a type the fast path parses"
    assert vars(parser.parse_args(argv)) == typer_params(argv)


@pytest.mark.parametrize("argv", [["member", "--bogus"], ["member", "--tick-ms", "abc"], ["member", "--help"],
                                  ["member", "--ti", "10"], ["member", "stray"], ["run", "--id", "3"],
                                  ["run", "--id", "3", "--"]])
def test_the_fast_path_leaves_what_it_does_not_understand_to_typer(argv: list[str],
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    @functools.wraps(member_cli.member)  # the same signature, which the fast path reads its options off
    def ran(**_: object) -> None:
        raise AssertionError("the fast path ran a member that typer should have refused")

    monkeypatch.setattr(member_cli, "member", ran)
    assert fast.run(argv) is False  # nothing was run: typer prints its help or its error


BAD_INPUT = [(["member", "--tick-ms", "abc"], "--tick-ms"),
             (["member", "--id", "0", "--bind", "tcp://127.0.0.1:1", "--no-record"], "member id must be"),
             (["run", "--id", "3"], "usage: leader-elect run")]


@pytest.mark.parametrize("argv, message", BAD_INPUT)
def test_bad_input_still_gets_a_clear_error_and_exit_2(argv: list[str], message: str, tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "leader_elect", *argv], capture_output=True, text=True,
                          cwd=tmp_path, timeout=60)
    assert done.returncode == 2
    assert message in done.stderr + done.stdout
