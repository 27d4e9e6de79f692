"""What every command shares, without typer (so a command starts fast: ``parse``): errors and exit codes, the
one way a result is printed, endpoint and key checks, the control request, spec loading.

Every command that prints a result has ``--json``. Bad input ends with one line on
stderr naming the file, the member and the rule, and exit code 2.
"""


from __future__ import annotations

import json
import sys
import warnings

from ..core.errors import ScenarioError

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:  # the scenario module loads numpy: only the commands that read a spec import it
    from pathlib import Path
    from typing import Any, NoReturn

    from ..core.scenario import Scenario


EXIT_BAD_INPUT = 2


def emit(data: Any, as_json: bool, text: str | None = None, indent: int | None = None) -> bool:
    """The one way a result is printed: its JSON with ``--json``, else ``text`` (if any). True if JSON went out,
    so a command with more to say in text can ``return`` when it did."""
    if as_json:
        say(json.dumps(data, indent=indent))
    elif text is not None:
        say(text)
    return as_json


def version_line() -> str:
    from .. import __version__

    return f"leader-elect {__version__}"


def say(text: str, err: bool = False) -> None:
    print(text, file=sys.stderr if err else sys.stdout, flush=err)


def fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    say(f"error: {message}", err=True)
    raise SystemExit(code)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    say(f"warning: {message}", err=True)


warnings.showwarning = _show_warning


def check_name(value: str, option: str) -> None:
    """File-name parts: letters, digits, '-', '_' and '.', so a run's files sort and stay put."""
    if not value or not all(c.isalnum() or c in "-_." for c in value) or value.startswith("."):
        fail(f"{option} {value!r} may hold only letters, digits, '-', '_' and '.'")


def client_keys(endpoint: str, keys: Path | None, key_name: str | None):  # noqa: ANN202
    """Check the endpoint; with --keys, the operator's key pair and that member's server key."""
    from ..node.endpoints import SettingsError, check_endpoint

    try:
        check_endpoint(endpoint, "--connect")
    except SettingsError as error:
        fail(str(error))
    if keys is None:
        return None  # and the keys module (zmq.auth, datetime) stays unloaded: most requests carry no key
    from ..node.keys import KeyFileError, keys_for_client

    try:
        return keys_for_client(keys, endpoint, key_name)
    except KeyFileError as error:
        fail(str(error))


def control_request(endpoint: str, message, timeout: float, keys: Path | None, key_name: str | None):  # noqa: ANN001, ANN202
    from ..node.client import Unreachable, request

    curve = client_keys(endpoint, keys, key_name)
    try:
        reply = request(endpoint, message, timeout, curve)
    except Unreachable as error:
        fail(str(error), 1)
    if reply.kind == "error" and reply.data.get("reason") == "election":  # not in it: say so, whatever was asked
        fail(reply.data["error"], 1)
    return reply


def leader_line(view: dict) -> str:
    leader = view.get("leader")
    who = f"leader {leader}" if leader is not None else "no leader yet"
    me = f" (this member leads, generation {view.get('generation')})" if view.get("is_leader") else ""
    value = f", at {view['leader_value']}" if view.get("leader_value") else ""
    election = view.get("election", "default")
    where = "" if election == "default" else f" in {election}"
    role = "relay" if view.get("relay") else "member"
    quorum = view.get("quorum")
    why = f" ({quorum['reason']})" if quorum and quorum.get("reason") else ""
    return f"{role} {view['member']}{where}: {who}{value}, {view['state']}{why}, estimate {view['estimate']:.6g}{me}"


def load_spec(spec: str) -> Scenario:
    """A scenario or cluster spec from a file, or shipped with the package by name; exit 2 if bad."""
    from ..shipped import resolve

    try:
        with resolve(spec) as path:
            from ..core.scenario import load_scenario

            return load_scenario(path)
    except ScenarioError as error:
        fail(str(error))


def with_progress(job, total: int, label: str, at_least: int = 20000):  # noqa: ANN001, ANN202
    """Run ``job(progress)`` with a progress bar on stderr (kept off stdout so --json stays clean) when
    stderr is a terminal and the job is ``at_least`` long in its units; ``progress(done, total)``,
    or None without a bar."""
    if total < at_least or not sys.stderr.isatty():
        return job(None)
    from rich.progress import Progress

    with Progress(transient=True) as bar:
        task = bar.add_task(label, total=total)
        return job(lambda done, _total: bar.update(task, completed=done))
