"""The command line is declared once (cli/commands.py): the reader that runs every command (cli/parse.py) and
typer, which prints help and errors, read the same table and parse every command alike; what the reader does
not fully understand goes to typer; no command loads typer to run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import typer.main

from leader_elect.cli import parse
from leader_elect.cli.app import app
from leader_elect.cli.commands import COMMANDS, Command
from leader_elect.cli.spec import REQUIRED, Opt

#: A value of each option type, as typed on a command line.
SAMPLES = {"str": "7", "float": "12.5", "int": "9123", "Path": "some/dir"}
RUN_COMMAND = ["/bin/tool", "--help", "-x"]  # what follows `run`'s "--" is the command's, --help too


def given(option: Opt) -> list[str]:
    if option.kind == "bool":
        return [option.flag]  # type: ignore[list-item]
    values = [SAMPLES[option.kind], SAMPLES[option.kind] + "1"] if option.many else [SAMPLES[option.kind]]
    return [part for value in values for part in ((value,) if option.flag is None else (option.flag, value))]


def every_option(command: Command) -> list[str]:
    return [part for option in command.options for part in given(option)]


def required_only(command: Command) -> list[str]:
    return [part for option in command.options if option.default is REQUIRED for part in given(option)]


def typer_values(command: Command, argv: list[str]) -> dict[str, Any]:
    click_command: Any = typer.main.get_command(app)
    for word in command.words:
        click_command = click_command.commands[word]
    context = click_command.make_context(" ".join(command.words), list(argv))
    values = dict(context.params)
    if command.after_dashes:
        values["command"] = list(context.args)
    return values


def with_dashes(command: Command, argv: list[str]) -> list[str]:
    return [*argv, "--", *RUN_COMMAND] if command.after_dashes else argv


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c.words))
@pytest.mark.parametrize("build", [required_only, every_option], ids=["defaults", "every-option"])
def test_the_reader_and_typer_parse_every_command_alike(command: Command, build) -> None:  # noqa: ANN001
    argv = with_dashes(command, build(command))
    ours = parse.values(command, argv)
    assert ours is not None, f"the reader refused {argv}"
    assert ours == typer_values(command, argv)
    assert set(ours) - {"command"} == {option.name for option in command.options}


def test_the_equals_form_and_repeated_options_parse_alike() -> None:
    member = next(c for c in COMMANDS if c.words == ("member",))
    argv = ["--id=4", "--peer", "tcp://h:1", "--peer=tcp://h:2", "--no-record", "--tick-ms", "5", "--tick-ms", "7"]
    assert parse.values(member, argv) == typer_values(member, argv)


@pytest.mark.parametrize("argv", [[], ["nosuch"], ["keys"], ["member", "--bogus"], ["member", "--tick-ms", "abc"],
                                  ["member", "--help"], ["member", "--ti", "10"], ["member", "stray"],
                                  ["leader"], ["leader", "--conn", "tcp://127.0.0.1:1"], ["tune", "--members", "3"],
                                  ["explore", "--seeds", "0"], ["run", "--id", "3", "stray", "--", "x"],
                                  ["status", "--connect", "tcp://h:1", "--json=1"], ["set-id", "--help"]])
def test_what_the_reader_does_not_fully_understand_goes_to_typer(argv: list[str],
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    def ran(self: Command, values: dict) -> None:
        raise AssertionError(f"the reader ran {self.words} {values}, which typer should have refused")

    monkeypatch.setattr(Command, "call", ran)
    assert parse.run(argv) is False


def test_a_run_command_of_its_own_with_help_is_run_not_helped(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[dict] = []
    monkeypatch.setattr(Command, "call", lambda self, values: calls.append(values))
    assert parse.run(["run", "--id", "3", "--", *RUN_COMMAND]) is True
    assert calls[0]["command"] == RUN_COMMAND and calls[0]["member_id"] == "3"


BAD_INPUT = [(["member", "--tick-ms", "abc"], "--tick-ms"),
             (["member", "--id", "0", "--bind", "tcp://127.0.0.1:1", "--no-record"], "member id must be"),
             (["run", "--id", "3"], "usage: leader-elect run"),
             (["run", "--id", "3", "--"], "the command is missing"),
             (["run", "--id", "3", "stray"], "usage: leader-elect run"),
             (["explore", "--seeds", "0"], "--seeds"),
             (["leader", "--conn", "tcp://127.0.0.1:1"], "--conn")]


@pytest.mark.processes  # runs the leader-elect command as a process
@pytest.mark.parametrize("argv, message", BAD_INPUT)
def test_bad_input_still_gets_a_clear_error_and_exit_2(argv: list[str], message: str, tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "leader_elect", *argv], capture_output=True, text=True,
                          cwd=tmp_path, timeout=60)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr + done.stdout


@pytest.mark.processes  # runs the leader-elect command as a process
def test_no_command_loads_typer_or_click_to_run() -> None:
    probe = ("import sys\nfrom leader_elect.cli import commands, parse\n"
             "for command in commands.COMMANDS:\n    command.function()\n"
             "print(sorted(m for m in ('typer', 'click', 'rich', 'numpy') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True)
    assert done.stdout.strip() == "[]"


@pytest.mark.processes  # runs the leader-elect command as a process
def test_the_version_is_the_packages_on_both_paths() -> None:
    from importlib.metadata import version

    import leader_elect

    for argv in (["--version"], ["--version", "--help"]):  # the second is typer's (an eager option)
        done = subprocess.run([sys.executable, "-m", "leader_elect", *argv], capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 0 and done.stdout.strip() == f"leader-elect {leader_elect.__version__}"
    assert version("leader_elect") == leader_elect.__version__  # pyproject reads it from the package


@pytest.mark.processes  # runs the leader-elect command as a process
def test_the_shell_completes_commands_and_options_from_the_one_table() -> None:
    script = Path(sys.executable).parent / "leader-elect"
    if not script.exists():
        pytest.skip(f"{script} is not installed (pip install -e . makes it)")

    def complete(words: str) -> list[str]:
        env = {**os.environ, "_LEADER_ELECT_COMPLETE": "complete_bash", "COMP_WORDS": words,
               "COMP_CWORD": str(len(words.split()) - 1)}
        done = subprocess.run([str(script)], capture_output=True, text=True, timeout=60, env=env)
        assert done.returncode == 0, done.stderr
        return done.stdout.split()

    assert complete("leader-elect sta") == ["status"]
    assert "--id-from-hostname" in complete("leader-elect member --id")
    shown = subprocess.run([str(script), "--show-completion", "bash"], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0 and "_LEADER_ELECT_COMPLETE=complete_bash" in shown.stdout


@pytest.mark.processes  # the command itself, as a process
def test_output_cut_short_by_its_reader_ends_quietly() -> None:
    """`leader-elect simulate ... --out /dev/stdout | head`: no traceback when the reader goes away."""
    import subprocess
    import sys

    shell = subprocess.run(f"{sys.executable} -m leader_elect simulate paper-scenario-2 --out /dev/stdout | head -c 1",
                           shell=True, capture_output=True, text=True, timeout=120)
    assert "Traceback" not in shell.stderr and "BrokenPipeError" not in shell.stderr, shell.stderr[-500:]
