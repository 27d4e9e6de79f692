"""`member` and `run`: one member daemon (with `run`, and a command that runs while it leads), without typer."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..core import defaults
from .common import check_name, fail

if TYPE_CHECKING:
    from ..node.settings import DaemonSettings


def member(member_id: str | None, id_from_hostname: bool, id_offset: int | None, bind: str | None,
           peer: list[str], peers_dns: str | None, peers_dns_server: str | None, peers_dns_every_s: float | None,
           tick_ms: float | None, detect_ms: float | None, rest_ms: float | None,
           config: Path | None, log_dir: Path,
           state_dir: Path | None, no_record: bool, run_id: str | None, name: str | None, quiet: bool,
           drop_probability: float | None, delay_ms: float | None, keys: Path | None, log_max_bytes: str | None,
           log_max_age: str | None, advertise: str | None, metrics_port: int | None, metrics_host: str | None,
           log_format: str | None, leader_command: list[str] | None = None, grace_s: float = 5.0,
           lease_ms: float | None = None) -> None:
    """One member daemon (with ``leader_command``, `run`'s), until SIGTERM/SIGINT."""
    from ..node.daemon import MemberDaemon
    from ..node.settings import SettingsError, build_settings, load_config_file

    try:
        values = load_config_file(config) if config is not None else {}
        overrides = {"id": member_id, "id_from_hostname": id_from_hostname or None, "id_offset": id_offset,
                     "bind": bind, "peers_dns": peers_dns, "peers_dns_server": peers_dns_server,
                     "peers_dns_every_s": peers_dns_every_s, "tick_ms": tick_ms, "detect_ms": detect_ms,
                     "rest_ms": rest_ms, "peers": peer or None,
                     "drop_probability": drop_probability, "delay_ms": delay_ms, "keys": keys,
                     "metrics_port": metrics_port, "metrics_host": metrics_host, "log_format": log_format,
                     "log_max_bytes": log_max_bytes, "log_max_age": log_max_age, "advertise": advertise,
                     "state_dir": state_dir}
        if (member_id is not None) != bool(id_from_hostname):  # one way to the ID given here: it beats the file's
            values.pop("id_from_hostname" if member_id is not None else "id", None)
        values.update({k: v for k, v in overrides.items() if v is not None})
        settings = build_settings(values)
    except SettingsError as error:
        fail(str(error))
    import zmq

    from ..node.systemd import Notifier

    notifier = Notifier.from_environment()  # first, so that no child of ours (`run`'s) inherits systemd's socket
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

        if not grace_s > 0:
            fail(f"--grace-s must be > 0, got {grace_s!r}")
        settings = _with_lease(settings, lease_ms)
        lease_s = settings.config.work_lease_ticks * settings.tick_ms / 1000.0
        job = LeaderJob(leader_command, grace_s, lambda text, event="job", level="info", **fields: None,
                        lease_s=lease_s)

    metrics = None
    try:
        if settings.metrics_port is not None:  # prometheus-client only for a member that serves metrics
            from ..node.metrics import MetricsServer

            metrics = MetricsServer(settings.metrics_port, settings.metrics_host)
        daemon = MemberDaemon.from_settings(
            settings, quiet=quiet, recorder_factory=factory, metrics=metrics, job=job, notifier=notifier,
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
    raise SystemExit(daemon.run())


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


RUN_USAGE = "usage: leader-elect run [member options] -- CMD [ARGS...]"


def run(command: list[str] | None, grace_s: float, lease_ms: float | None, **member_options: Any) -> None:
    """`run`: a member with a command after ``--`` (None when there was no ``--``)."""
    if command is None:
        fail(RUN_USAGE)
    if not command:
        fail(f"{RUN_USAGE}: the command is missing, for example: -- /usr/bin/my-scheduler --flag")
    member(**member_options, leader_command=command, grace_s=grace_s, lease_ms=lease_ms)
