"""The control commands (`leader`, `is-leader`, `status`, `step-down`, `set-id`, `join-election`,
`leave-election`, `watch`: docs/PROTOCOL.md), without typer. Each asks about one election (``--election``,
the default one unless named)."""

from __future__ import annotations

import json
import sys
import time

from .common import client_keys, control_request, emit, fail, leader_line, say

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:
    from pathlib import Path

WAIT_POLL_S = 0.1
WAIT_TIMEOUT_S = 30.0
DEFAULT_TIMEOUT_S = 2.0
EXIT_NOT_LEADER = 1
EXIT_UNREACHABLE = 3


def leader(endpoint: str, as_json: bool, timeout: float | None, wait: bool, keys: Path | None,
           key_name: str | None, election: str = "default") -> None:
    from ..core.wire import LeaderRequest

    if not wait:
        view = control_request(endpoint, LeaderRequest(election), timeout or DEFAULT_TIMEOUT_S, keys, key_name).data
        emit(view, as_json, leader_line(view))
        return
    deadline = time.monotonic() + (timeout if timeout is not None else WAIT_TIMEOUT_S)
    while True:
        remaining = deadline - time.monotonic()
        view = control_request(endpoint, LeaderRequest(election), max(0.1, min(2.0, remaining)), keys, key_name).data
        if view["state"] == "stable":
            emit(view, as_json, leader_line(view))
            return
        if remaining <= 0:
            fail(f"no stable leader at {endpoint} within {timeout if timeout is not None else WAIT_TIMEOUT_S:g} s "
                 f"({leader_line(view)})", 1)
        time.sleep(min(WAIT_POLL_S, max(0.0, remaining)))


def is_leader(endpoint: str, timeout: float, keys: Path | None, key_name: str | None, quiet: bool,
              election: str = "default") -> None:
    from ..core.wire import LeaderRequest
    from ..node.client import Unreachable, request

    curve = client_keys(endpoint, keys, key_name)
    try:
        reply = request(endpoint, LeaderRequest(election), timeout, curve)
    except Unreachable as error:
        if not quiet:
            say(f"error: {error}", err=True)
        raise SystemExit(EXIT_UNREACHABLE) from None
    if reply.kind != "leader":
        fail(reply.data.get("error", "refused"))
    view = reply.data
    if not quiet:
        say(leader_line(view))
    raise SystemExit(0 if view["is_leader"] else EXIT_NOT_LEADER)


def status(endpoint: str, as_json: bool, timeout: float, keys: Path | None, key_name: str | None) -> None:
    from ..core.wire import StatusRequest

    view = control_request(endpoint, StatusRequest(), timeout, keys, key_name).data
    if emit(view, as_json, indent=2):
        return
    say(leader_line(view))
    say(f"  endpoint {view['endpoint']}, tick {view['tick']}, uptime {view['uptime_s']:.1f} s")
    if view.get("joining"):  # older members do not report it
        say("  joining quietly: waiting for a neighbour's estimate to start from (docs/OPERATIONS.md)")
    if view.get("pace_ticks", 1) > 1:  # older members do not report it
        say(f"  resting: a round every {view['pace_ticks']} ticks until something moves (docs/OPERATIONS.md)")
    elif view.get("awake_for") == "lost-messages":
        say(f"  awake: messages were lost lately, no rest for {view['lost_messages_ticks_left']} more ticks "
            "(docs/OPERATIONS.md, \"Rest\")")
    elif view.get("awake_for"):
        say(f"  awake: {view['awake_for']} (docs/OPERATIONS.md, \"Rest\")")
    if view.get("overloaded"):  # older members do not report it
        say("  overloaded: its ticks ran late lately; elections only following moving estimates run at their "
            "rest (docs/OPERATIONS.md, \"Rest\")")
    dns = view.get("peers_dns")  # older members do not report it
    if dns is not None:
        say(f"  seeds from DNS {dns['name']} (every {dns['every_s']:g} s, {dns['lookups']} lookups)"
            + (f": {dns['error']}" if dns["error"] else ""))
    if view.get("seeds"):
        say(f"  seeds: {', '.join(view['seeds'])}")
    membership = view.get("membership")  # --expect only
    if membership is not None:
        say(f"  --expect {membership['expect']}: {membership['members']} member(s) counted in this component, "
            f"{membership['refused']} frame(s) of another expect not counted")
    for n in view["neighbours"]:
        estimate = "-" if n["estimate"] is None else f"{n['estimate']:.6g}"
        say(f"  neighbour {n['id']:>6} at {n['endpoint']}: estimate {estimate}, age {n['age_ms']:.0f} ms")
    for name, election in view.get("elections", {}).items():
        if len(view["elections"]) > 1 or name != "default":
            say(f"  election {name}: {leader_line(election)}, {len(election['neighbours'])} neighbour(s)")
    p, c = view["parameters"], view["counters"]
    say(f"  parameters: h {p['excitation']}, kappa {p['kappa']}, k {p['k']:.4g}, mu {p['mu']}, "
        f"tick {p['tick_ms']:g} ms, staleness {p['staleness_ticks']} ticks, window {p['window']} ticks")
    say(f"  messages in {c['messages_in']}, out {c['messages_out']}, send drops {c['send_drops']}, "
        f"rejects {c['rejects_total']} {c['rejects'] or ''}")


def step_down(endpoint: str, for_s: float, as_json: bool, timeout: float, keys: Path | None,
              key_name: str | None, election: str = "default") -> None:
    from ..core.wire import MAX_STEP_DOWN_S, StepDownRequest

    if not 0 < for_s <= MAX_STEP_DOWN_S:
        fail(f"--for must be in (0, {MAX_STEP_DOWN_S:g}] seconds, got {for_s!r}")
    reply = control_request(endpoint, StepDownRequest(for_s, election), timeout, keys, key_name)
    if reply.kind != "ok":
        fail(reply.data.get("error", "refused"), 1)
    emit(reply.data, as_json, f"member at {endpoint} steps down in {election} for {for_s:g} s, then takes id "
                              f"{reply.data['id']} back")


def set_id(new_id: str, endpoint: str, as_json: bool, timeout: float, keys: Path | None,
           key_name: str | None, election: str = "default") -> None:
    from ..core.wire import SetIdRequest
    from ..node.endpoints import SettingsError, parse_id

    try:
        value = parse_id(new_id)
    except SettingsError as error:
        fail(str(error))
    reply = control_request(endpoint, SetIdRequest(value, election), timeout, keys, key_name)
    if reply.kind != "ok":
        fail(reply.data.get("error", "refused"), 1)
    emit(reply.data, as_json, f"member at {endpoint} now has id {value}" +
         ("" if election == "default" else f" in {election}"))


def join_election(election: str, new_id: str, relay: bool, endpoint: str, as_json: bool, timeout: float,
                  keys: Path | None, key_name: str | None) -> None:
    from ..core.wire import JoinElectionRequest, ProtocolError, check_election
    from ..node.endpoints import SettingsError, parse_id

    try:
        check_election(election)
        value = parse_id(new_id)
    except (ProtocolError, SettingsError) as error:
        fail(str(error))
    reply = control_request(endpoint, JoinElectionRequest(election, value, relay), timeout, keys, key_name)
    if reply.kind != "ok":
        fail(reply.data.get("error", "refused"), 1)
    emit(reply.data, as_json, f"member at {endpoint} now {'relays' if relay else 'stands in'} election {election}"
                              f"{'' if relay else f' with id {value}'}")


def leave_election(election: str, endpoint: str, as_json: bool, timeout: float, keys: Path | None,
                   key_name: str | None) -> None:
    from ..core.wire import LeaveElectionRequest, ProtocolError, check_election

    try:
        check_election(election)
    except ProtocolError as error:
        fail(str(error))
    reply = control_request(endpoint, LeaveElectionRequest(election), timeout, keys, key_name)
    if reply.kind != "ok":
        fail(reply.data.get("error", "refused"), 1)
    emit(reply.data, as_json, f"member at {endpoint} left election {election}")




def watch(endpoint: str, as_json: bool, timeout: float, count: int, keys: Path | None, key_name: str | None,
          election: str = "default") -> None:
    from ..node.client import Unreachable
    from ..node.client import watch as subscribe

    curve = client_keys(endpoint, keys, key_name)
    seen = 0
    try:
        for reply in subscribe(endpoint, timeout, curve, election):
            if reply.kind == "error":
                fail(reply.data.get("error", "refused"), 1)
            say(json.dumps({"kind": reply.kind, **reply.data}) if as_json else
                f"{time.strftime('%H:%M:%S')} {leader_line(reply.data)}")
            sys.stdout.flush()
            if reply.kind == "leader-changed":
                seen += 1
                if count and seen >= count:
                    return
    except Unreachable as error:
        fail(str(error), 1)
    except KeyboardInterrupt:
        return
