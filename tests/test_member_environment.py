"""A member's options from the environment (LEADER_ELECT_<OPTION>) and its ID from a StatefulSet-style host
name: the command line wins over the environment, which wins over the config file, which wins over the
defaults; both command-line paths read the environment alike; real member processes show it."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_cli_declaration import typer_values

from leader_elect.cli import parse
from leader_elect.cli.commands import COMMANDS
from leader_elect.cli.spec import ENV_PREFIX
from leader_elect.node import client
from leader_elect.node.settings import SettingsError, id_from_hostname
from leader_elect.ops.ports import free_port

MEMBER = next(c for c in COMMANDS if c.words == ("member",))
RUN = next(c for c in COMMANDS if c.words == ("run",))
#: Variables the project sets or reads for other jobs: no option may be read from them.
RESERVED = {"MEMBER", "LEADER", "GENERATION", "PORTS", "REQUIRE_NETNS", "BENCH_KEEP"}


def test_every_member_option_has_a_variable_of_its_own_and_none_is_taken() -> None:
    names = [option.env_name for option in RUN.options]
    assert len(set(names)) == len(names)
    assert not {name.removeprefix(ENV_PREFIX) for name in names} & RESERVED
    assert {o.env_name for o in MEMBER.options} <= set(names)


def test_both_paths_read_the_environment_alike_and_the_command_line_wins(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in [n for n in os.environ if n.startswith(ENV_PREFIX)]:
        monkeypatch.delenv(name)
    monkeypatch.setenv("LEADER_ELECT_ID", "7")
    monkeypatch.setenv("LEADER_ELECT_PEER", "tcp://10.0.0.1:7700  tcp://10.0.0.2:7700")
    monkeypatch.setenv("LEADER_ELECT_TICK_MS", "12.5")
    monkeypatch.setenv("LEADER_ELECT_QUIET", "yes")
    monkeypatch.setenv("LEADER_ELECT_NO_RECORD", "0")
    monkeypatch.setenv("LEADER_ELECT_METRICS_PORT", "9100")
    monkeypatch.setenv("LEADER_ELECT_LOG_DIR", "/var/log/le")
    monkeypatch.setenv("LEADER_ELECT_NAME", "")  # empty: unset, as click reads it
    from_env = parse.values(MEMBER, [])
    assert from_env == typer_values(MEMBER, [])
    assert from_env is not None and from_env["member_id"] == "7" and from_env["tick_ms"] == 12.5
    assert from_env["peer"] == ["tcp://10.0.0.1:7700", "tcp://10.0.0.2:7700"] and from_env["quiet"] is True
    assert from_env["no_record"] is False and from_env["metrics_port"] == 9100 and from_env["name"] is None
    argv = ["--id", "3", "--peer", "tcp://h:1", "--tick-ms", "10", "--log-dir", "logs"]
    given = parse.values(MEMBER, argv)
    assert given == typer_values(MEMBER, argv)
    assert given is not None and (given["member_id"], given["peer"], given["tick_ms"]) == ("3", ["tcp://h:1"], 10.0)
    assert str(given["log_dir"]) == "logs"  # given on the command line, though it is the default
    ran = parse.values(RUN, [*argv, "--", "true"])
    assert ran is not None and ran["quiet"] is True and ran["command"] == ["true"]


@pytest.mark.processes  # runs the leader-elect command as a process
@pytest.mark.parametrize("name, value", [("LEADER_ELECT_TICK_MS", "fast"), ("LEADER_ELECT_QUIET", "maybe")])
def test_a_bad_value_in_the_environment_names_its_variable(name: str, value: str, tmp_path: Path) -> None:
    assert parse.values(MEMBER, []) is not None
    env = {**os.environ, name: value}
    done = subprocess.run([sys.executable, "-m", "leader_elect", "member", "--id", "3", "--no-record"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=60, env=env)
    assert done.returncode == 2 and name in done.stderr, done.stderr


@pytest.mark.parametrize("hostname, offset, expected", [("leader-elect-3", 1, 4), ("db-0.db.default.svc", 1, 1),
                                                         ("web-12", 0, 12), ("a-b-7", 100, 107)])
def test_the_id_is_a_pods_ordinal_plus_the_offset(hostname: str, offset: int, expected: int) -> None:
    assert id_from_hostname(hostname, offset) == expected


@pytest.mark.parametrize("hostname, offset, message", [("leader", 1, "does not end in -N"), ("x-0", 0, "member id"),
                                                        ("x-3", -1, "id_offset"), ("pod-3a", 1, "-N")])
def test_a_host_name_without_an_ordinal_is_refused_clearly(hostname: str, offset: int, message: str) -> None:
    with pytest.raises(SettingsError, match=message):
        id_from_hostname(hostname, offset)


def _member_parameters(tmp_path: Path, argv: list[str], env: dict[str, str]) -> tuple[int, float]:
    """Start a real member with ``argv`` and ``env``, ask it its ID and tick, stop it by its PID."""
    port = free_port()
    environment = {k: v for k, v in os.environ.items() if not k.startswith(ENV_PREFIX) or k == "LEADER_ELECT_PORTS"}
    process = subprocess.Popen([sys.executable, "-m", "leader_elect", "member", "--bind", f"tcp://127.0.0.1:{port}",
                                "--no-record", "--quiet", *argv], cwd=tmp_path, env={**environment, **env},
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                view = client.status(f"tcp://127.0.0.1:{port}", 0.2)
                return view["member"], view["parameters"]["tick_ms"]
            except client.Unreachable:
                if process.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError(f"the member did not answer: {process.stderr.read()!r}") from None
    finally:
        process.kill()
        process.wait(timeout=30)
        process.stderr.close()  # type: ignore[union-attr]


@pytest.mark.processes
def test_real_members_take_the_command_line_then_the_environment_then_the_file(tmp_path: Path) -> None:
    config = tmp_path / "member.toml"
    config.write_text("[member]\nid = 9\ntick_ms = 20.0\n")
    file_only = ["--config", str(config)]
    assert _member_parameters(tmp_path, file_only, {}) == (9, 20.0)
    env = {"LEADER_ELECT_TICK_MS": "15", "LEADER_ELECT_ID_FROM_HOSTNAME": "1", "LEADER_ELECT_ID_OFFSET": "10",
           "HOSTNAME": "leader-elect-4"}
    assert _member_parameters(tmp_path, file_only, env) == (14, 15.0)  # the environment's ID beats the file's
    assert _member_parameters(tmp_path, [*file_only, "--tick-ms", "12", "--id", "5"], env) == (5, 12.0)
