"""The ``leader-elect`` command line: a thin typer edge over the pure core.

Every command that prints a result has ``--json``. Bad input ends with one line on
stderr naming the file, the member and the rule, and exit code 2.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path
from typing import NoReturn

import typer

from .core import defaults
from .core.errors import ScenarioError
from .core.scenario import Scenario, load_scenario

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Dynamic leader election by minimum sharing.")

EXIT_BAD_INPUT = 2


@app.callback()
def _root() -> None:
    """Dynamic leader election by minimum sharing (the paper's excited update)."""


def fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
    typer.echo(f"warning: {message}", err=True)


warnings.showwarning = _show_warning


@app.command()
def simulate(
    scenario: str = typer.Argument(..., help="Scenario TOML file (docs/SCENARIOS.md), or a shipped one by name: "
                                   "paper-scenario-1, paper-scenario-2, demo."),
    law: str = typer.Option("excited", "--law", help="excited (the paper's eq. s.xi) or max-consensus."),
    out: Path | None = typer.Option(None, "--out", help="Write the trajectory as CSV (t,member,x,M,mstar)."),
    plot: Path | None = typer.Option(None, "--plot", help="Write a PNG of the estimates with M* dashed."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
    mcap: Path | None = typer.Option(None, "--mcap", help="Write the trajectory as MCAP /tick records "
                                     "(iteration t at t * 10 ms) for leader-elect analyze."),
) -> None:
    """Run a scenario in the synchronous simulator."""
    from .sim.arrays import LAWS
    from .sim.arrays import simulate as run
    from .sim.report import write_csv, write_plot
    from .sim.settling import summary

    if law not in LAWS:
        fail(f"--law {law!r} is not one of {', '.join(LAWS)}")
    parsed = _load_spec(scenario)
    trajectory = _with_progress(lambda progress: run(parsed, law, progress=progress), parsed.horizon, as_json)  # type: ignore[arg-type]
    result = summary(trajectory)
    if out is not None:
        rows = write_csv(trajectory, out)
        result["csv"] = {"path": str(out), "rows": rows}
    if plot is not None:
        write_plot(trajectory, plot, parsed.name)
        result["plot"] = str(plot)
    if mcap is not None:
        from .record.writer import write_trajectory

        result["mcap"] = {"path": str(mcap), "messages": write_trajectory(trajectory, parsed, mcap)}
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    typer.echo(f"{parsed.name}: {trajectory.horizon} iterations, {len(trajectory.names)} members, law {law}")
    for change in result["changes"]:  # type: ignore[union-attr]
        settle = change["settle_iterations"]
        settled = f"within 1% after {settle}" if settle is not None else "never within 1%"
        readout = change["readout_iterations"]
        reads = f"readout right after {readout}" if readout is not None else "readout wrong at the end"
        typer.echo(f"  [{change['network']}] t={change['start']:>7}  M*={change['mstar']:g}  {settled}, {reads}, "
                   f"final error {change['final_error']:.3g}")
    for key in ("csv", "plot"):
        if key in result:
            typer.echo(f"  wrote {result[key]['path'] if key == 'csv' else result[key]}")  # type: ignore[index]


@app.command()
def member(
    member_id: str | None = typer.Option(None, "--id", help="This member's ID: an integer >= 1 (lowest leads)."),
    bind: str | None = typer.Option(None, "--bind", help="Endpoint to serve peers and clients, tcp://HOST:PORT."),
    peer: list[str] = typer.Option([], "--peer", help="A current member to join through (repeatable)."),
    tick_ms: float | None = typer.Option(None, "--tick-ms",
                                         help=f"Tick period in milliseconds (default {defaults.TICK_MS:g})."),
    config: Path | None = typer.Option(None, "--config", help="Member config TOML (services/member.example.toml)."),
    log_dir: Path = typer.Option(Path("logs"), "--log-dir", help="Record to LOG_DIR/RUN_ID/NAME.NNNN.mcap."),
    no_record: bool = typer.Option(False, "--no-record", help="Do not record (recording is on by default)."),
    run_id: str | None = typer.Option(None, "--run-id", help="Run id shared by a cluster's members (default: "
                                      "start time and member id)."),
    name: str | None = typer.Option(None, "--name", help="Member name in file names (default: member-ID)."),
    quiet: bool = typer.Option(False, "--quiet", help="Do not log events to stderr."),
    drop_probability: float | None = typer.Option(None, "--drop-probability",
                                                  help="Fault injection: drop each outgoing peer message with P."),
    delay_ms: float | None = typer.Option(None, "--delay-ms", help="Fault injection: delay outgoing peer messages."),
    keys: Path | None = typer.Option(None, "--keys", help="CurveZMQ key directory: our secret key and the "
                                     "allowlist (docs/SECURITY.md)."),
    log_max_bytes: str | None = typer.Option(None, "--log-max-bytes", help="Keep at most this much of this "
                                             "member's recording, oldest files first (default 8G; 0: no limit)."),
    log_max_age: str | None = typer.Option(None, "--log-max-age", help="Remove this member's recording files "
                                           "older than this (default 48h; 0: no limit)."),
    metrics_port: int | None = typer.Option(None, "--metrics-port", help="Serve Prometheus metrics on this port."),
    metrics_host: str | None = typer.Option(None, "--metrics-host", help="Address for --metrics-port "
                                            "(default 127.0.0.1)."),
    log_format: str | None = typer.Option(None, "--log-format", help="text (default) or json: one object a line."),
    leader_command: str | None = typer.Option(None, "--leader-command", hidden=True,
                                              help="JSON list: the command of `leader-elect run`."),
    grace_s: float = typer.Option(5.0, "--grace-s", hidden=True, help="See `leader-elect run`."),
) -> None:
    """Run one member daemon until SIGTERM/SIGINT (then BYE to every neighbour, exit 0)."""
    from .node.daemon import MemberDaemon
    from .node.settings import SettingsError, build_settings, load_config_file

    try:
        values = load_config_file(config) if config is not None else {}
        overrides = {"id": member_id, "bind": bind, "tick_ms": tick_ms, "peers": peer or None,
                     "drop_probability": drop_probability, "delay_ms": delay_ms, "keys": keys,
                     "metrics_port": metrics_port, "metrics_host": metrics_host, "log_format": log_format,
                     "log_max_bytes": log_max_bytes, "log_max_age": log_max_age}
        values.update({k: v for k, v in overrides.items() if v is not None})
        settings = build_settings(values)
    except SettingsError as error:
        fail(str(error))
    import zmq

    factory = None
    if not no_record:
        from .record.writer import Recorder

        member_name = name or f"member-{settings.config.member_id}"
        run = run_id or f"{time.strftime('%Y%m%d-%H%M%S')}-{member_name}"
        _check_name(member_name, "--name")
        _check_name(run, "--run-id")

        def factory(header: dict) -> Recorder:
            return Recorder(log_dir / run, member_name, run, header, retention=settings.retention)
    from .node.keys import KeyFileError
    from .node.metrics import MetricsServer

    job = None
    if leader_command is not None:
        from .node.job import LeaderJob

        command = json.loads(leader_command)
        if not command or not all(isinstance(part, str) for part in command):
            fail("leader-elect run needs a command after --, for example: -- /usr/bin/my-scheduler --flag")
        if not grace_s > 0:
            fail(f"--grace-s must be > 0, got {grace_s!r}")
        job = LeaderJob(command, grace_s, lambda text, event="job", level="info", **fields: None)

    metrics = None
    try:
        if settings.metrics_port is not None:
            metrics = MetricsServer(settings.metrics_port, settings.metrics_host)
        daemon = MemberDaemon(settings.config, settings.bind, settings.peers, settings.tick_ms, quiet=quiet,
                              recorder_factory=factory, faults=settings.faults, keys=settings.keys,
                              log_format=settings.log_format, metrics=metrics, job=job)
        if job is not None:
            job.log = daemon._log  # the member's own log says what happened to the command
    except KeyFileError as error:
        fail(str(error))
    except zmq.ZMQError as error:
        fail(f"cannot bind {settings.bind}: {error}", 1)
    except OSError as error:
        where = f"metrics port {settings.metrics_port}" if metrics is None and settings.metrics_port else log_dir
        fail(f"cannot use {where}: {error}", 1)
    raise typer.Exit(daemon.run())


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def run(ctx: typer.Context,
        grace_s: float = typer.Option(5.0, "--grace-s", help="Seconds between SIGTERM and SIGKILL when the "
                                      "command must stop.")) -> None:
    """A member (options as for `member`) that runs `-- CMD ARGS...` only while it is the stable leader.

    Started when it becomes the stable leader, SIGTERM (then SIGKILL after --grace-s) when it
    stops being the leader, leaves or is stopped; started again when leadership returns. The
    command gets LEADER_ELECT_MEMBER and LEADER_ELECT_LEADER; it dies with the member, even on
    kill -9. The member exits 0, or 1 if the command had to be killed after the grace period.
    """
    # Click drops the "--" that ends the member's options, so the split is read off argv itself.
    argv = sys.argv[sys.argv.index("run") + 1:] if "run" in sys.argv else list(ctx.args)
    if "--" not in argv:
        fail("usage: leader-elect run [member options] -- CMD [ARGS...]")
    split = argv.index("--")
    member_args: list[str] = []
    skip = False
    for arg in argv[:split]:  # everything but our own --grace-s goes to the member
        if skip or arg == "--grace-s" or arg.startswith("--grace-s="):
            skip = arg == "--grace-s"
            continue
        member_args.append(arg)
    command = argv[split + 1:]
    if not command:
        fail("usage: leader-elect run [member options] -- CMD [ARGS...]: the command is missing")
    group = typer.main.get_command(app)
    member_command = group.commands["member"]  # type: ignore[attr-defined]
    member_command.main([*member_args, "--leader-command", json.dumps(command), "--grace-s", str(grace_s)],
                        prog_name="leader-elect member", standalone_mode=True)


def _check_name(value: str, option: str) -> None:
    """File-name parts: letters, digits, '-', '_' and '.', so a run's files sort and stay put."""
    if not value or not all(c.isalnum() or c in "-_." for c in value) or value.startswith("."):
        fail(f"{option} {value!r} may hold only letters, digits, '-', '_' and '.'")


def _client_keys(endpoint: str, keys: Path | None, key_name: str | None):  # noqa: ANN202
    """Check the endpoint; with --keys, the operator's key pair and that member's server key."""
    from .node.keys import KeyFileError, keys_for_client
    from .node.settings import SettingsError, check_endpoint

    try:
        check_endpoint(endpoint, "--connect")
        return keys_for_client(keys, endpoint, key_name) if keys is not None else None
    except (SettingsError, KeyFileError) as error:
        fail(str(error))


def _control(endpoint: str, message, timeout: float, keys: Path | None, key_name: str | None):  # noqa: ANN001, ANN202
    from .node.client import Unreachable, request

    curve = _client_keys(endpoint, keys, key_name)
    try:
        return request(endpoint, message, timeout, curve)
    except Unreachable as error:
        fail(str(error), 1)


CONNECT = typer.Option(..., "--connect", help="A member's endpoint, tcp://HOST:PORT.")
TIMEOUT = typer.Option(2.0, "--timeout", help="Seconds to wait for the member's reply.")
JSON = typer.Option(False, "--json", help="Print JSON.")
KEYS = typer.Option(None, "--keys", help="Key directory (members run with --keys): our client key and the "
                    "members' public keys.")
KEY_NAME = typer.Option(None, "--key-name", help="Which client key in --keys (default: the only one).")


def _leader_line(view: dict) -> str:
    leader = view.get("leader")
    who = f"leader {leader}" if leader is not None else "no leader yet"
    me = " (this member leads)" if view.get("is_leader") else ""
    return f"member {view['member']}: {who}, {view['state']}, estimate {view['estimate']:.6g}{me}"


WAIT_POLL_S = 0.1
WAIT_TIMEOUT_S = 30.0
EXIT_NOT_LEADER = 1
EXIT_UNREACHABLE = 3


@app.command()
def leader(endpoint: str = CONNECT, as_json: bool = JSON,
           timeout: float | None = typer.Option(None, "--timeout", help="Seconds to wait for the member's reply "
                                                "(default 2), or with --wait for a stable leader (default 30)."),
           wait: bool = typer.Option(False, "--wait", help="Block until the member reports a stable leader "
                                     "(exit 1 if it does not within --timeout)."),
           keys: Path | None = KEYS, key_name: str | None = KEY_NAME) -> None:
    """Print the leader as the member at ENDPOINT sees it."""
    from .core.protocol import LeaderRequest

    if not wait:
        view = _control(endpoint, LeaderRequest(), timeout or 2.0, keys, key_name).data
        typer.echo(json.dumps(view) if as_json else _leader_line(view))
        return
    deadline = time.monotonic() + (timeout if timeout is not None else WAIT_TIMEOUT_S)
    while True:
        remaining = deadline - time.monotonic()
        view = _control(endpoint, LeaderRequest(), max(0.1, min(2.0, remaining)), keys, key_name).data
        if view["state"] == "stable":
            typer.echo(json.dumps(view) if as_json else _leader_line(view))
            return
        if remaining <= 0:
            fail(f"no stable leader at {endpoint} within {timeout if timeout is not None else WAIT_TIMEOUT_S:g} s "
                 f"({_leader_line(view)})", 1)
        time.sleep(min(WAIT_POLL_S, max(0.0, remaining)))


@app.command("is-leader")
def is_leader(endpoint: str = CONNECT, timeout: float = TIMEOUT, keys: Path | None = KEYS,
              key_name: str | None = KEY_NAME,
              quiet: bool = typer.Option(False, "--quiet", help="Print nothing; the exit code says it.")) -> None:
    """Exit 0 if the member at ENDPOINT is the stable leader, 1 if it is not, 2 for bad input, 3 if unreachable."""
    from .core.protocol import LeaderRequest
    from .node.client import Unreachable, request

    curve = _client_keys(endpoint, keys, key_name)
    try:
        view = request(endpoint, LeaderRequest(), timeout, curve).data
    except Unreachable as error:
        if not quiet:
            typer.echo(f"error: {error}", err=True)
        raise typer.Exit(EXIT_UNREACHABLE) from None
    if not quiet:
        typer.echo(_leader_line(view))
    raise typer.Exit(0 if view["is_leader"] else EXIT_NOT_LEADER)


@app.command()
def status(endpoint: str = CONNECT, as_json: bool = JSON, timeout: float = TIMEOUT, keys: Path | None = KEYS,
           key_name: str | None = KEY_NAME) -> None:
    """Neighbours with their last estimates and ages, parameters, message and reject counts."""
    from .core.protocol import StatusRequest

    view = _control(endpoint, StatusRequest(), timeout, keys, key_name).data
    if as_json:
        typer.echo(json.dumps(view, indent=2))
        return
    typer.echo(_leader_line(view))
    typer.echo(f"  endpoint {view['endpoint']}, tick {view['tick']}, uptime {view['uptime_s']:.1f} s")
    if view.get("joining"):  # older members do not report it
        typer.echo("  joining quietly: waiting for a neighbour's estimate to start from (docs/OPERATIONS.md)")
    for n in view["neighbours"]:
        estimate = "-" if n["estimate"] is None else f"{n['estimate']:.6g}"
        typer.echo(f"  neighbour {n['id']:>6} at {n['endpoint']}: estimate {estimate}, age {n['age_ms']:.0f} ms")
    p, c = view["parameters"], view["counters"]
    typer.echo(f"  parameters: h {p['excitation']}, kappa {p['kappa']}, k {p['k']:.4g}, mu {p['mu']}, "
               f"tick {p['tick_ms']:g} ms, staleness {p['staleness_ticks']} ticks, window {p['window']} ticks")
    typer.echo(f"  messages in {c['messages_in']}, out {c['messages_out']}, send drops {c['send_drops']}, "
               f"rejects {c['rejects_total']} {c['rejects'] or ''}")


@app.command("set-id")
def set_id(new_id: str = typer.Argument(..., help="The new ID, an integer >= 1."), endpoint: str = CONNECT,
           as_json: bool = JSON, timeout: float = TIMEOUT, keys: Path | None = KEYS,
           key_name: str | None = KEY_NAME) -> None:
    """Change the ID of the member at ENDPOINT at run time."""
    from .core.protocol import SetIdRequest
    from .node.settings import SettingsError, parse_id

    try:
        value = parse_id(new_id)
    except SettingsError as error:
        fail(str(error))
    reply = _control(endpoint, SetIdRequest(value), timeout, keys, key_name)
    if reply.kind != "ok":
        fail(reply.data.get("error", "refused"), 1)
    typer.echo(json.dumps(reply.data) if as_json else f"member at {endpoint} now has id {value}")


@app.command()
def watch(endpoint: str = CONNECT, as_json: bool = JSON, timeout: float = TIMEOUT,
          count: int = typer.Option(0, "--count", help="Stop after this many changes (0: until interrupted)."),
          keys: Path | None = KEYS, key_name: str | None = KEY_NAME) -> None:
    """Stream leader changes of the member at ENDPOINT until interrupted."""
    from .node.client import Unreachable
    from .node.client import watch as subscribe

    curve = _client_keys(endpoint, keys, key_name)
    seen = 0
    try:
        for reply in subscribe(endpoint, timeout, curve):
            line = json.dumps({"kind": reply.kind, **reply.data}) if as_json else \
                f"{time.strftime('%H:%M:%S')} {_leader_line(reply.data)}"
            typer.echo(line)
            sys.stdout.flush()
            if reply.kind == "leader-changed":
                seen += 1
                if count and seen >= count:
                    return
    except Unreachable as error:
        fail(str(error), 1)
    except KeyboardInterrupt:
        return


DEMO_SPEC = "demo"  # leader_elect/shipped/demo.toml


def _load_spec(spec: str) -> Scenario:
    """A scenario or cluster spec from a file, or shipped with the package by name; exit 2 if bad."""
    from .shipped import resolve

    try:
        with resolve(spec) as path:
            return load_scenario(path)
    except ScenarioError as error:
        fail(str(error))


@app.command()
def cluster(
    spec: str = typer.Argument(..., help="Cluster spec: a scenario TOML with time in ticks, or `demo`."),
    log_dir: Path = typer.Option(Path("logs"), "--log-dir", help="Folder for this run's member configs and logs."),
    as_json: bool = JSON,
) -> None:
    """Start one real member process per member of SPEC, apply its events, print the leader timeline."""
    from .ops.cluster import ClusterError, default_run_dir, print_summary, run_cluster

    parsed = _load_spec(spec)
    echo = (lambda line: typer.echo(line, err=True)) if as_json else typer.echo
    try:
        summary = run_cluster(parsed, default_run_dir(parsed.name, log_dir), echo)
    except ClusterError as error:
        fail(str(error), 1)
    except KeyboardInterrupt:
        typer.echo("interrupted: every member process was stopped", err=True)
        raise typer.Exit(130) from None
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
    else:
        print_summary(summary, echo)
    raise typer.Exit(0 if summary["ok"] else 1)


@app.command()
def demo(
    log_dir: Path = typer.Option(Path("logs"), "--log-dir", help="Folder for the run's member configs and logs."),
    as_json: bool = JSON,
) -> None:
    """Run the shipped demo spec (leader_elect/shipped/demo.toml): 8 real members, a crash, a join, an ID
    change, a leave."""
    cluster(DEMO_SPEC, log_dir, as_json)


@app.command()
def tune(
    members: int = typer.Option(..., "--members", help="Number of members N."),
    diameter: int = typer.Option(..., "--diameter", help="Largest hop distance between two members."),
    max_id: int = typer.Option(..., "--max-id", help="Largest member ID in use."),
    kappa: float = typer.Option(defaults.KAPPA, "--kappa", help="k_i = kappa / |N_i|."),
    tick_ms: float = typer.Option(defaults.TICK_MS, "--tick-ms", help="Tick period, to express failover in seconds."),
    target: float = typer.Option(0.5, "--target-error", help="Largest settled error allowed, in IDs (< 1)."),
    design: str = typer.Option("momentum", "--design", help="momentum (adaptive, the default) or constant."),
    as_json: bool = JSON,
) -> None:
    """Find by simulation an excitation for a cluster, with its settled error and failover time."""
    from .sim.tuning import DESIGNS
    from .sim.tuning import tune as find

    if design not in DESIGNS:
        fail(f"--design {design!r} is not one of {', '.join(DESIGNS)}")

    if not 0 < target < 1:
        fail("--target-error must be in (0, 1): the readout needs an error under one ID")
    try:
        result = find(members, diameter, max_id, kappa, target, design=DESIGNS[design],
                      progress=None if as_json else (lambda line: typer.echo(f"  {line}", err=True)))
    except ValueError as error:
        fail(str(error))
    data = result.to_dict()
    data["tick_ms"] = tick_ms
    data["failover_s"] = None if result.failover_rounds is None else result.failover_rounds * tick_ms / 1000.0
    if as_json:
        typer.echo(json.dumps(data, indent=2))
        return
    failover = "did not settle in the simulated horizon" if result.failover_rounds is None else \
        f"{result.failover_rounds} rounds = {data['failover_s']:.1f} s at {tick_ms:g} ms ticks"
    typer.echo(f"h = {result.excitation}, kappa = {kappa}")
    typer.echo(f"  settled error {result.settled_error:.3g} IDs (target {target}), failover 1 -> 2: {failover}")
    typer.echo(f"  config: h = {json.dumps(result.excitation)}")


keys_app = typer.Typer(no_args_is_help=True, help="CurveZMQ keys for --keys (docs/SECURITY.md).")
app.add_typer(keys_app, name="keys")


@keys_app.command("generate")
def keys_generate(
    directory: Path = typer.Argument(..., help="Key directory (made if missing)."),
    name: str = typer.Option(..., "--name", help="Key name: files NAME.key and NAME.key_secret."),
    endpoint: str | None = typer.Option(None, "--endpoint", help="A member key: the endpoint that member binds. "
                                        "Without it, a client key for operators' CLI calls."),
    as_json: bool = JSON,
) -> None:
    """Write a key pair. Copy every NAME.key to every member's key directory; keep NAME.key_secret private."""
    from .node.keys import KeyFileError, generate
    from .node.settings import SettingsError, check_endpoint

    try:
        if endpoint is not None:
            check_endpoint(endpoint, "--endpoint")
        public, secret = generate(directory, name, endpoint)
    except (SettingsError, KeyFileError) as error:
        fail(str(error))
    role = "member" if endpoint else "client"
    result = {"name": name, "role": role, "endpoint": endpoint, "public": str(public), "secret": str(secret)}
    typer.echo(json.dumps(result) if as_json else f"wrote {role} key {public} and {secret} (mode 0600)")


logs_app = typer.Typer(no_args_is_help=True, help="Inspect and mend MCAP recordings.")
app.add_typer(logs_app, name="logs")


@logs_app.command("recover")
def logs_recover(
    path: Path = typer.Argument(..., help="A (possibly truncated) recording."),
    out: Path | None = typer.Option(None, "--out", help="Where to write (default: PATH with .recovered.mcap)."),
    as_json: bool = JSON,
) -> None:
    """Rewrite a truncated recording as a valid indexed MCAP with every complete message."""
    from .record.reader import recover

    if not path.is_file():
        fail(f"{path}: no such file")
    target = out or path.with_name(path.name.removesuffix(".mcap") + ".recovered.mcap")
    try:
        result = recover(path, target)
    except Exception as error:  # noqa: BLE001 - a file we cannot read at all
        fail(f"{path}: cannot recover: {error}", 1)
    typer.echo(json.dumps(result) if as_json else
               f"wrote {result['out']}: {result['messages']} messages ({result['note']})")


@app.command()
def replay(path: Path = typer.Argument(..., help="A run folder or one member's .mcap file."),
           as_json: bool = JSON) -> None:
    """Re-run every recorded member from its inputs; exit 0 only if every output matches bit for bit."""
    from .record.replay import replay as run

    if not path.exists():
        fail(f"{path}: no such file or folder")
    try:
        result = run(path)
    except FileNotFoundError as error:
        fail(str(error))
    if as_json:
        typer.echo(json.dumps(result, indent=2))
    else:
        for member in result["members"]:
            verdict = "matches" if member["match"] else f"DIFFERS: {member['first_difference']}"
            typer.echo(f"{member['member']}: {member['ticks_replayed']} ticks, {member['inputs']} inputs, "
                       f"{member['messages_compared']} sent messages compared: {verdict}")
            for note in member["notes"]:
                typer.echo(f"  note: {note}")
    raise typer.Exit(0 if result["match"] else 1)


@app.command()
def analyze(
    path: Path = typer.Argument(..., help="A run folder, one member's .mcap, or a simulate --mcap file."),
    plot: Path | None = typer.Option(None, "--plot", help="PNG of every estimate over time, M* dashed."),
    csv_out: Path | None = typer.Option(None, "--csv", help="Long CSV: t_s,member,x,M,mstar,leader,stable."),
    as_json: bool = JSON,
) -> None:
    """Merge a run's members on one time axis: leader timeline, time to agree, errors, counts."""
    from .record.analysis import analyze as run
    from .record.analysis import write_csv, write_plot

    if not path.exists():
        fail(f"{path}: no such file or folder")
    try:
        result = run(path)
    except ValueError as error:
        fail(str(error))
    if plot is not None:
        write_plot(result, plot)
    if csv_out is not None:
        write_csv(result, csv_out)
    result.pop("_series")
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    typer.echo(f"{result['path']}: {len(result['members'])} members over {result['duration_s']:.1f} s, "
               f"all agreed on the right leader {result['agreed_fraction']:.1%} of the time")
    for change in result["changes"]:
        agreed = change["agreed_after_s"]
        took = f"all agreed after {agreed:.2f} s, residual error {change['residual_error']:.3g}" \
            if agreed is not None else "never all agreed"
        typer.echo(f"  {change['t_s']:8.2f} s  M* = {change['mstar']:g}: {took}")
    for member, counts in result["counts"].items():
        typer.echo(f"  {member}: {counts['ticks']} ticks, {counts['received']} received, {counts['sent']} sent, "
                   f"{counts['rejects']} rejects")
    for note in result["notes"]:
        typer.echo(f"  note: {note}")


def _with_progress(job, total: int, quiet: bool):  # noqa: ANN001, ANN202
    """Run a long job with a progress bar on stderr (kept off stdout so --json stays clean)."""
    if total < 20000 or not sys.stderr.isatty():
        return job(None)
    from rich.progress import Progress

    with Progress(transient=True) as bar:
        task = bar.add_task("simulating", total=total)
        return job(lambda done, _total: bar.update(task, completed=done))


def main() -> None:
    app()


if __name__ == "__main__":
    main()
