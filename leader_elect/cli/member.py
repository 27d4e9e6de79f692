"""`member` and `run`: one member daemon (with `run`, and a command that runs while it leads)."""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from ..core import defaults
from .app import app
from .common import check_name, fail

if TYPE_CHECKING:
    from ..node.settings import DaemonSettings


@app.command()
def member(
    member_id: str | None = typer.Option(None, "--id", help="This member's ID: an integer >= 1 (lowest leads)."),
    bind: str | None = typer.Option(None, "--bind", help="Endpoint to serve peers and clients, tcp://HOST:PORT."),
    peer: list[str] = typer.Option([], "--peer", help="A current member to join through (repeatable)."),
    tick_ms: float | None = typer.Option(None, "--tick-ms",
                                         help=f"Tick period in milliseconds (default {defaults.TICK_MS:g})."),
    detect_ms: float | None = typer.Option(None, "--detect-ms", help="Failure detection: drop a neighbour "
                                           "silent this many milliseconds (default staleness_ticks x tick, 250)."),
    rest_ms: float | None = typer.Option(None, "--rest-ms", help="At rest (nothing moving, leader stable) run a "
                                         f"round only this often (default {defaults.REST_TICKS} ticks, shorter "
                                         "when --detect-ms is short; 0: never rest)."),
    config: Path | None = typer.Option(None, "--config", help="Member config TOML (services/member.example.toml)."),
    log_dir: Path = typer.Option(Path("logs"), "--log-dir", help="Record to LOG_DIR/RUN_ID/NAME.NNNN.mcap."),
    state_dir: Path | None = typer.Option(None, "--state-dir", help="Keep the highest fencing generation heard of "
                                          "here, across restarts (default: LOG_DIR/state for `run`, none "
                                          "for `member`)."),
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
    advertise: str | None = typer.Option(None, "--advertise", help="A short string every member shows as the "
                                         "leader's value while this member leads (e.g. http://db-1:8080)."),
    metrics_port: int | None = typer.Option(None, "--metrics-port", help="Serve Prometheus metrics on this port."),
    metrics_host: str | None = typer.Option(None, "--metrics-host", help="Address for --metrics-port "
                                            "(default 127.0.0.1)."),
    log_format: str | None = typer.Option(None, "--log-format", help="text (default) or json: one object a line."),
    leader_command: str | None = typer.Option(None, "--leader-command", hidden=True,
                                              help="JSON list: the command of `leader-elect run`."),
    grace_s: float = typer.Option(5.0, "--grace-s", hidden=True, help="See `leader-elect run`."),
    lease_ms: float | None = typer.Option(None, "--lease-ms", hidden=True, help="See `leader-elect run`."),
) -> None:
    """Run one member daemon until SIGTERM/SIGINT (then BYE to every neighbour, exit 0)."""
    from ..node.daemon import MemberDaemon
    from ..node.settings import SettingsError, build_settings, load_config_file

    try:
        values = load_config_file(config) if config is not None else {}
        overrides = {"id": member_id, "bind": bind, "tick_ms": tick_ms, "detect_ms": detect_ms, "rest_ms": rest_ms,
                     "peers": peer or None,
                     "drop_probability": drop_probability, "delay_ms": delay_ms, "keys": keys,
                     "metrics_port": metrics_port, "metrics_host": metrics_host, "log_format": log_format,
                     "log_max_bytes": log_max_bytes, "log_max_age": log_max_age, "advertise": advertise,
                     "state_dir": state_dir}
        values.update({k: v for k, v in overrides.items() if v is not None})
        settings = build_settings(values)
    except SettingsError as error:
        fail(str(error))
    import zmq

    factory = None
    if not no_record:
        from ..record.writer import Recorder

        member_name = name or f"member-{settings.config.member_id}"
        run = run_id or f"{time.strftime('%Y%m%d-%H%M%S')}-{member_name}"
        check_name(member_name, "--name")
        check_name(run, "--run-id")

        def factory(header: dict) -> Recorder:
            return Recorder(log_dir / run, member_name, run, header, retention=settings.retention)
    from ..node.keys import KeyFileError

    job = None
    if leader_command is not None:
        from ..node.job import LeaderJob

        command = json.loads(leader_command)
        if not command or not all(isinstance(part, str) for part in command):
            fail("leader-elect run needs a command after --, for example: -- /usr/bin/my-scheduler --flag")
        if not grace_s > 0:
            fail(f"--grace-s must be > 0, got {grace_s!r}")
        settings = _with_lease(settings, lease_ms)
        lease_s = settings.config.work_lease_ticks * settings.tick_ms / 1000.0
        job = LeaderJob(command, grace_s, lambda text, event="job", level="info", **fields: None, lease_s=lease_s)

    metrics = None
    try:
        if settings.metrics_port is not None:  # prometheus-client only for a member that serves metrics
            from ..node.metrics import MetricsServer

            metrics = MetricsServer(settings.metrics_port, settings.metrics_host)
        daemon = MemberDaemon.from_settings(
            settings, quiet=quiet, recorder_factory=factory, metrics=metrics, job=job,
            state_dir=settings.state_dir or (log_dir / "state" if job is not None else None))
        if job is not None:
            job.log = daemon._log  # the member's own log says what happened to the command
    except (KeyFileError, ValueError) as error:  # ValueError: a generation file that is not one (node/state.py)
        fail(str(error))
    except zmq.ZMQError as error:
        fail(f"cannot bind {settings.bind}: {error}", 1)
    except OSError as error:
        where = f"metrics port {settings.metrics_port}" if metrics is None and settings.metrics_port else log_dir
        fail(f"cannot use {where}: {error}", 1)
    raise typer.Exit(daemon.run())


def _with_lease(settings: DaemonSettings, lease_ms: float | None) -> DaemonSettings:
    """The settings of a `run` member: its command's lease in ticks (``--lease-ms``, or the default derived
    from failure detection), refused when it cannot keep the command alive between two renewals."""
    config, tick_ms = settings.config, settings.tick_ms
    if lease_ms is None:
        ticks = defaults.lease_ticks_for(config.staleness_ticks)
    elif not math.isfinite(lease_ms) or lease_ms <= 0:
        fail(f"--lease-ms must be a positive number of milliseconds, got {lease_ms!r}")
    else:
        ticks = max(1, math.ceil(lease_ms / tick_ms - 1e-9))
    least = defaults.LEASE_MIN_RESTS * config.rest
    if ticks < least:
        fail(f"--lease-ms {ticks * tick_ms:g} is too short: the member renews its command's lease at every round, "
             f"{config.rest * tick_ms:g} ms apart at rest, and the lease must span {defaults.LEASE_MIN_RESTS} of them "
             f"(at least {least * tick_ms:g} ms), or a resting leader would lose its command")
    try:
        return replace(settings, config=replace(config, work_lease_ticks=ticks))
    except ValueError as error:
        fail(f"--lease-ms: {error}")
        raise


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def run(ctx: typer.Context,
        grace_s: float = typer.Option(5.0, "--grace-s", help="Seconds between SIGTERM and SIGKILL when the "
                                      "command must stop."),
        lease_ms: float | None = typer.Option(None, "--lease-ms", help="The command's lease: its supervisor "
                                              "kills it unless this member renews it within this many ms (default "
                                              f"{defaults.LEASE_OF_STALENESS:g} x --detect-ms, 100).")) -> None:
    """A member (options as for `member`) that runs `-- CMD ARGS...` only while it is the stable leader.

    Started when it becomes the stable leader and no earlier leader's command can still be alive,
    SIGTERM (then SIGKILL after --grace-s) when it stops being the leader, leaves or is stopped;
    started again when leadership returns. Its supervisor kills it if this member stalls for longer
    than --lease-ms. The command gets LEADER_ELECT_MEMBER, LEADER_ELECT_LEADER and
    LEADER_ELECT_GENERATION (a fencing token); it dies with the member, even on kill -9. The member
    exits 0, or 1 if the command had to be killed.
    """
    # Click drops the "--" that ends the member's options, so the split is read off argv itself.
    argv = sys.argv[sys.argv.index("run") + 1:] if "run" in sys.argv else list(ctx.args)
    if "--" not in argv:
        fail("usage: leader-elect run [member options] -- CMD [ARGS...]")
    split = argv.index("--")
    member_args: list[str] = []
    skip = False
    for arg in argv[:split]:  # everything but our own --grace-s and --lease-ms goes to the member
        if skip or arg in ("--grace-s", "--lease-ms") or arg.startswith(("--grace-s=", "--lease-ms=")):
            skip = arg in ("--grace-s", "--lease-ms")
            continue
        member_args.append(arg)
    command = argv[split + 1:]
    if not command:
        fail("usage: leader-elect run [member options] -- CMD [ARGS...]: the command is missing")
    group = typer.main.get_command(app)
    member_command = group.commands["member"]  # type: ignore[attr-defined]
    lease = [] if lease_ms is None else ["--lease-ms", str(lease_ms)]
    member_command.main([*member_args, "--leader-command", json.dumps(command), "--grace-s", str(grace_s), *lease],
                        prog_name="leader-elect member", standalone_mode=True)
