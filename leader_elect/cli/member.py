"""`member` and `run`: one member daemon (with `run`, and a command that runs while it leads), without typer."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from ..core import defaults
from .common import check_name, fail

if TYPE_CHECKING:
    from ..node.settings import DaemonSettings


#: Member options kept under another name in a config file (node/settings.py, CONFIG_KEYS).
CONFIG_NAMES = {"member_id": "id", "peer": "peers"}


def settings_of(options: dict[str, Any]) -> DaemonSettings:
    """The settings of a member started with ``options`` (its command line, the environment filled in): its
    ``--config`` file's values, each replaced by an option that was given. SettingsError if refused."""
    from ..node.settings import CONFIG_KEYS, build_settings, load_config_file

    config = options.get("config")
    values = load_config_file(config) if config is not None else {}
    given = {CONFIG_NAMES.get(name, name): value for name, value in options.items()
             if CONFIG_NAMES.get(name, name) in CONFIG_KEYS and value is not None and value is not False
             and value != []}
    if ("id" in given) != ("id_from_hostname" in given):  # one way to the ID given here: it beats the file's
        values.pop("id_from_hostname" if "id" in given else "id", None)
    values.update(given)
    return build_settings(values)


def member(leader_command: list[str] | None = None, grace_s: float = 5.0, lease_ms: float | None = None,
           **options: Any) -> None:
    """One member daemon with the options of cli/commands.py (with ``leader_command``, `run`'s), until
    SIGTERM/SIGINT."""
    from ..node.daemon import MemberDaemon
    from ..node.settings import SettingsError

    try:
        settings = settings_of(options)
    except SettingsError as error:
        fail(str(error))
    log_dir, name, run_id = options["log_dir"], options["name"], options["run_id"]
    import zmq

    from ..node.systemd import Notifier

    notifier = Notifier.from_environment()  # first, so that no child of ours (`run`'s) inherits systemd's socket
    factory = None
    if not options["no_record"]:
        from ..record.writer import Recorder, recording_name

        member_name = name or f"member-{settings.election_specs()[0].member_id}"
        run = run_id or f"{time.strftime('%Y%m%d-%H%M%S')}-{member_name}"
        check_name(member_name, "--name")
        check_name(run, "--run-id")

        def factory(header: dict) -> Recorder:
            return Recorder(log_dir / run, recording_name(member_name, header), run, header,
                            retention=settings.retention)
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
            settings, quiet=options["quiet"], recorder_factory=factory, metrics=metrics, job=job, notifier=notifier,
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
