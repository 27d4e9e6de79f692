"""Local clusters: one real member process per member of a spec, driven by its events.

A cluster spec is a scenario file (docs/SCENARIOS.md) with time in ticks and an
optional ``[cluster]`` table (tick_ms, staleness_ticks, window, hello_every). Events
map onto real actions: ``join`` starts a process (a second join of a member that left
restarts it on the same endpoint), ``crash`` kills it with SIGKILL, ``leave`` stops it
with SIGTERM (a graceful BYE), ``set`` with ``M`` changes its ID through the control
API. Members talk ZeroMQ on 127.0.0.1 on ports chosen free at start; every process
started here is stopped here, also on Ctrl-C or an error.

Signals: SIGINT and SIGTERM only set a flag, which the run checks at safe points (between
two starts, two polls, two events). An exception raised by a signal handler could land
anywhere, for example between starting a process and noting its PID, and leave a member
nobody stops; a flag cannot. Members also get a parent-death signal (Linux), so even a
launcher killed with -9 leaves no member behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core import defaults
from ..core.protocol import SetIdRequest
from ..core.safety import one_stable_leader
from ..core.scenario import Event, MemberSpec, Phase, Scenario
from ..node import client
from ..node.keys import ClientKeys, generate, keys_for_client
from .ports import free_port
from .processes import STOP_TIMEOUT_S, member_command, spawn, stop_all, toml_value, write_member_config

CLUSTER_KEYS = {"tick_ms", "staleness_ticks", "window", "hello_every", "keys"}
OPERATOR_KEY = "operator"
POLL_INTERVAL_S = 0.1
POLL_TIMEOUT_S = 0.5
#: How often a member is asked at the end, for the verdict, before no answer counts against agreement.
FINAL_ASKS = 3
START_TIMEOUT_S = 30.0


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM reached the launcher; raised at a safe point, never from the handler."""


class ClusterError(RuntimeError):
    """The spec cannot run as a real cluster, or a member would not start."""


def member_config(spec: MemberSpec, bind: str, peers: list[str], settings: dict[str, Any]) -> dict[str, str]:
    """The config of one member process, as TOML values (processes.write_member_config)."""
    if spec.kappa is None:
        raise ClusterError(f"member {spec.name!r}: cluster members use kappa (k = kappa/|N_i|), not a fixed k")
    if float(spec.M) != int(spec.M) or spec.M < 1:
        raise ClusterError(f"member {spec.name!r}: M = {spec.M!r} is not an ID (an integer >= 1)")
    values = {"id": str(int(spec.M)), "bind": toml_value(bind), "peers": toml_value(peers),
              "mu": repr(spec.mu), "kappa": repr(spec.kappa), "h": spec.h.to_toml()}
    if spec.x0 is not None:
        values["initial_estimate"] = repr(spec.x0)
    values.update((key, toml_value(value)) for key, value in sorted(settings.items()))
    return values


@dataclass
class Agreement:
    """One stretch of the timeline: from ``start_s`` the cluster's view was ``view``."""

    start_s: float
    view: str
    leader: int | None


@dataclass
class ClusterRun:
    spec: Scenario
    run_dir: Path
    echo: Callable[[str], None] = print
    record: bool = True
    processes: dict[str, subprocess.Popen] = field(default_factory=dict)
    timeline: list[Agreement] = field(default_factory=list)
    interrupted: int | None = None  # the signal that asked us to stop, set by on_signal

    def __post_init__(self) -> None:
        unknown = sorted(set(self.spec.cluster) - CLUSTER_KEYS)
        if unknown:
            raise ClusterError(f"{self.spec.source}: unknown key(s) {unknown} in [cluster]; "
                               f"allowed {sorted(CLUSTER_KEYS)}")
        for event in self.spec.events:
            if event.kind == "topology":
                raise ClusterError(f"{self.spec.source}: topology events cannot run on a real cluster "
                                   "(members discover links through HELLO)")
            if event.kind == "set" and set(event.changes) != {"M"}:
                raise ClusterError(f"{self.spec.source}: a real cluster can only change M (the ID) at run time")
        self.tick_s = float(self.spec.cluster.get("tick_ms", defaults.TICK_MS)) / 1000.0
        self.settings = {k: v for k, v in self.spec.cluster.items() if k not in ("tick_ms", "keys")} | {
            "tick_ms": self.tick_s * 1000.0}
        self.phases = self.spec.phases()
        self.endpoints = {m.name: f"tcp://127.0.0.1:{free_port()}" for m in self.spec.all_members()}
        self.current_id: dict[str, int] = {}
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.key_dir: Path | None = None
        self.client_keys: dict[str, ClientKeys] = {}
        keyed = self.spec.cluster.get("keys", False)
        if not isinstance(keyed, bool):
            raise ClusterError(f"{self.spec.source}: [cluster] keys must be true or false, got {keyed!r}")
        if keyed:
            self._make_keys()

    def _make_keys(self) -> None:
        """[cluster] keys = true: a member key per endpoint and an operator key, in RUN_DIR/keys."""
        self.key_dir = self.run_dir / "keys"
        for name, endpoint in self.endpoints.items():
            generate(self.key_dir, name, endpoint)
        generate(self.key_dir, OPERATOR_KEY)
        self.settings["keys"] = str(self.key_dir)

    def _client_keys(self, name: str) -> ClientKeys | None:
        if self.key_dir is None:
            return None
        if name not in self.client_keys:  # read once: the run polls every member ten times a second
            self.client_keys[name] = keys_for_client(self.key_dir, self.endpoints[name], OPERATOR_KEY)
        return self.client_keys[name]

    # --- processes ------------------------------------------------------------

    def start(self, spec: MemberSpec, phase: Phase) -> None:
        peers = sorted(self.endpoints[j] for j in phase.structure[spec.name])
        config = self.run_dir / f"{spec.name}.toml"
        write_member_config(config, member_config(spec, self.endpoints[spec.name], peers, self.settings))
        command = member_command(config, spec.name, self.run_dir.name, self.run_dir.parent, self.record)
        # Its own session, so a Ctrl-C in the terminal reaches only us (we stop the members
        # in order); the parent-death signal covers a launcher that dies without cleaning up.
        self.processes[spec.name] = spawn(command, self.run_dir / f"{spec.name}.log", own_session=True,
                                          die_with_parent=True)
        self.current_id[spec.name] = int(spec.M)
        self._write_pids()

    def _write_pids(self) -> None:
        """run_dir/pids.json: which process is which member, for operators and tests."""
        pids = {name: process.pid for name, process in self.processes.items()}
        partial = self.run_dir / "pids.json.tmp"
        partial.write_text(json.dumps(pids, sort_keys=True))
        os.replace(partial, self.run_dir / "pids.json")  # atomic: a reader never sees half a file

    def stop(self, name: str, graceful: bool) -> int | None:
        process = self.processes.pop(name, None)
        if process is None:
            return None
        if process.poll() is None:
            process.send_signal(signal.SIGTERM if graceful else signal.SIGKILL)
            try:
                process.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(STOP_TIMEOUT_S)
        return process.returncode

    def stop_all(self) -> None:
        """SIGTERM to every member at once, then SIGKILL to any still running after STOP_TIMEOUT_S."""
        processes = list(self.processes.values())
        self.processes.clear()
        stop_all(processes, graceful=True, timeout_s=STOP_TIMEOUT_S)

    def on_signal(self, signum: int, _frame: Any) -> None:
        self.interrupted = signum

    def check_interrupt(self) -> None:
        if self.interrupted is not None:
            raise Interrupted(signal.Signals(self.interrupted).name)

    def wait_until_up(self, names: list[str]) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        waiting = set(names)
        while waiting and time.monotonic() < deadline:
            self.check_interrupt()
            for name in sorted(waiting):
                process = self.processes[name]
                if process.poll() is not None:
                    raise ClusterError(f"member {name} exited with {process.returncode}; "
                                       f"see {self.run_dir / (name + '.log')}")
                try:
                    client.leader(self.endpoints[name], POLL_TIMEOUT_S, self._client_keys(name))
                    waiting.discard(name)
                except client.Unreachable:
                    pass
        if waiting:
            raise ClusterError(f"members {sorted(waiting)} did not answer within {START_TIMEOUT_S:g} s")

    # --- the run --------------------------------------------------------------

    def apply(self, event: Event, phase: Phase) -> str:
        name = event.member or (event.spec.name if event.spec else "")
        if event.kind == "join":
            assert event.spec is not None
            self.start(event.spec, phase)
            return f"start {name} (id {int(event.spec.M)})"
        if event.kind == "crash":
            self.stop(name, graceful=False)
            return f"kill -9 {name} (id {self.current_id.get(name)})"
        if event.kind == "leave":
            code = self.stop(name, graceful=True)
            return f"stop {name} (id {self.current_id.get(name)}, exit {code})"
        if event.kind == "set":
            new = int(event.changes["M"])
            reply = client.request(self.endpoints[name], SetIdRequest(new), 2.0, self._client_keys(name))
            old, self.current_id[name] = self.current_id.get(name), new
            return f"set-id {name} {old} -> {new} ({reply.kind})"
        raise ClusterError(f"cannot apply {event.kind}")  # pragma: no cover - refused in __post_init__

    def views(self) -> dict[str, dict | None]:
        return {name: self.view_of(name) for name in sorted(self.processes)}

    def view_of(self, name: str) -> dict | None:
        """One member's LEADER? reply; None if it gave none within POLL_TIMEOUT_S."""
        try:
            return client.leader(self.endpoints[name], POLL_TIMEOUT_S, self._client_keys(name))
        except client.Unreachable:
            return None

    @staticmethod
    def describe(views: dict[str, dict | None]) -> tuple[str, int | None]:
        if one_stable_leader(views.values()):
            leader = next(v["leader"] for v in views.values() if v is not None)
            claim = next(n for n, v in views.items() if v is not None and v["is_leader"])
            return f"leader {leader} (all {len(views)} agree, {claim} leads)", leader
        parts = [f"{n}={'?' if v is None else (v['leader'] if v['state'] == 'stable' else '..')}"
                 for n, v in views.items()]
        return "electing: " + " ".join(parts), None

    def run(self) -> dict[str, Any]:
        horizon_s = self.spec.horizon * self.tick_s
        first = self.phases[0]
        for spec in first.members.values():
            self.check_interrupt()
            self.start(spec, first)
        self.wait_until_up(list(first.members))
        started = time.monotonic()
        self.echo(f"cluster {self.spec.name}: {len(first.members)} members up, run of {horizon_s:g} s "
                  f"({self.spec.horizon} ticks of {self.tick_s * 1000:g} ms), logs in {self.run_dir}")
        pending = list(self.phases[1:])
        marks: list[dict[str, Any]] = [{"t_s": 0.0, "action": "start", "expected_leader": _expected(first)}]
        while True:
            self.check_interrupt()
            elapsed = time.monotonic() - started
            while pending and pending[0].start * self.tick_s <= elapsed:
                phase = pending.pop(0)
                for event in (e for e in self.spec.events if e.t == phase.start):
                    self.check_interrupt()
                    action = self.apply(event, phase)
                    self.echo(f"{elapsed:8.2f} s  {action}")
                    marks.append({"t_s": round(elapsed, 3), "action": action, "expected_leader": _expected(phase)})
            if elapsed >= horizon_s:
                break
            view, leader = self.describe(self.views())
            if not self.timeline or self.timeline[-1].view != view:
                self.timeline.append(Agreement(round(elapsed, 3), view, leader))
                self.echo(f"{elapsed:8.2f} s  {view}")
            time.sleep(POLL_INTERVAL_S)
        final_view, final_leader = self.final(horizon_s)
        return self._summary(marks, final_view, final_leader, horizon_s)

    def final(self, horizon_s: float) -> tuple[str, int | None]:
        """The verdict at the end: every member asked, one that gave no answer in time (a loaded machine) asked
        again up to FINAL_ASKS times in all (no answer is not a disagreement); shown if it is not the last line."""
        final = self.views()
        for _ in range(FINAL_ASKS - 1):
            missing = [name for name, v in final.items() if v is None]
            if not missing:
                break
            final.update({name: self.view_of(name) for name in missing})
        final_view, final_leader = self.describe(final)
        if not self.timeline or self.timeline[-1].view != final_view:
            self.timeline.append(Agreement(round(horizon_s, 3), final_view, final_leader))
            self.echo(f"{horizon_s:8.2f} s  {final_view} (at the end)")
        return final_view, final_leader

    def _summary(self, marks: list[dict[str, Any]], final_view: str, final_leader: int | None,
                 horizon_s: float) -> dict[str, Any]:
        led = []
        for i, stretch in enumerate(self.timeline):
            end = self.timeline[i + 1].start_s if i + 1 < len(self.timeline) else horizon_s
            if stretch.leader is not None:
                led.append({"leader": stretch.leader, "from_s": stretch.start_s, "to_s": round(end, 3)})
        for i, mark in enumerate(marks):
            end = marks[i + 1]["t_s"] if i + 1 < len(marks) else horizon_s
            agreed = next((s["from_s"] for s in led if s["leader"] == mark["expected_leader"]
                           and mark["t_s"] <= s["from_s"] < end), None)
            mark["agreed_after_s"] = None if agreed is None else round(agreed - mark["t_s"], 3)
        expected = marks[-1]["expected_leader"]
        return {"spec": self.spec.name, "run_dir": str(self.run_dir), "events": marks, "who_led": led,
                "final": final_view, "final_leader": final_leader, "expected_final_leader": expected,
                "ok": final_leader == expected}


def _expected(phase: Phase) -> int:
    return int(min(m.M for m in phase.members.values()))


def run_cluster(spec: Scenario, run_dir: Path, echo: Callable[[str], None] = print) -> dict[str, Any]:
    """Run a spec end to end; every process is stopped before this returns or raises."""
    cluster = ClusterRun(spec, run_dir, echo)
    handled = (signal.SIGINT, signal.SIGTERM)
    previous = {signum: signal.signal(signum, cluster.on_signal) for signum in handled}
    try:
        return cluster.run()
    finally:
        cluster.stop_all()  # a signal now only sets the flag again: the clean-up runs to its end
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def print_summary(summary: dict[str, Any], echo: Callable[[str], None] = print) -> None:
    echo("who led when:")
    for stretch in summary["who_led"]:
        echo(f"  {stretch['from_s']:8.2f} s .. {stretch['to_s']:8.2f} s  leader {stretch['leader']}")
    echo("events:")
    for mark in summary["events"]:
        agreed = mark["agreed_after_s"]
        took = f"agreed on {mark['expected_leader']} after {agreed:.2f} s" if agreed is not None else \
            f"never agreed on {mark['expected_leader']}"
        echo(f"  {mark['t_s']:8.2f} s  {mark['action']}: {took}")
    verdict = "all members agree on" if summary["ok"] else "NOT all members agree on"
    echo(f"end: {verdict} leader {summary['expected_final_leader']} ({summary['final']})")


def default_run_dir(spec_name: str, base: str | os.PathLike = "logs") -> Path:
    return Path(base) / f"{time.strftime('%Y%m%d-%H%M%S')}-{spec_name}-{os.getpid()}"

