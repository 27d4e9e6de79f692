"""Prometheus endpoint for one member daemon (``--metrics-port``).

prometheus-client serves HTTP from its own thread. That thread never touches the
member: the daemon's loop publishes a plain snapshot dict every few ticks (one
attribute assignment, atomic under the GIL) and the collector reads only that. So a
scrape costs the election nothing and can never see a half-updated member.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any
from urllib.parse import parse_qs
from wsgiref.simple_server import WSGIRequestHandler, make_server

from prometheus_client import CollectorRegistry, make_wsgi_app
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily
from prometheus_client.exposition import ThreadingWSGIServer
from prometheus_client.registry import Collector

PREFIX = "leader_elect_"

#: Gauges of each election, labelled ``election``.
ELECTION_GAUGES = {
    "member_id": "This member's ID (M_i) in the election.",
    "estimate": "This member's estimate x_i of the minimum ID.",
    "leader": "The leader this member reads out (0 while electing).",
    "stable": "1 when the readout is stable, 0 while electing.",
    "is_leader": "1 when this member is the leader it reads out (and holds the claim: docs/SAFETY.md).",
    "generation": "The fencing generation of the stable leader's claim (0 while unknown).",
    "claim_waiting": "Other members' claims that this member, the stable leader, waits to end before it claims.",
    "neighbours": "Neighbours heard from within the staleness timeout.",
    "duplicate_ids": "Neighbours that claim this member's own ID.",
    "pace_ticks": "Ticks between the election's rounds at this member: 1, or its rest while it rests.",
    "relay": "1 when this member only relays the election (it never leads it).",
}
#: Gauges of the daemon (all its elections share them).
GAUGES = {
    "watchers": "Control clients subscribed to leader changes.",
    "tick_lag_seconds": "How late the last tick ran after its scheduled time.",
    "allowed_keys": "Keys on the CURVE allowlist (0 without --keys).",
    "recording_paused": "1 while recording is paused by a write error (a full disk), else 0.",
    "quorum_members": "--expect: members of this member's component counted from fresh news (itself included).",
    "quorum_expect": "--expect: the members the cluster is meant to have.",
    "quorum_majority": "--expect: 1 while the count is more than half of expect (and at most expect), else 0.",
}
COUNTERS = {
    "ticks": "Ticks run since start.",
    "messages_in": "Valid messages received (peer and control).",
    "messages_out": "Messages sent (peer and replies).",
    "send_drops": "Messages not sent because a peer's queue was full or unreachable.",
    "injected_drops": "Outgoing messages dropped by fault injection.",
    "late_ticks": "Times the loop fell more than 5 ticks behind and skipped ahead.",
    "overloaded_rounds": "Rounds run while overloaded (a tick ran late lately): elections only following moving "
                         "estimates ran at their rest.",
    "control_requests": "Control requests answered.",
    "other_elections": "Parts of messages about elections this member is not in, dropped.",
    "records_lost": "Records that could not be written (disk full, log directory unwritable).",
    "log_files_removed": "Recording files removed by --log-max-bytes / --log-max-age.",
    "quorum_refused": "--expect: frames whose membership was not counted (another expect, or none).",
}


class SnapshotCollector(Collector):
    """Turns the daemon's latest snapshot into metric families at scrape time."""

    def __init__(self) -> None:
        self.snapshot: dict[str, Any] = {}

    def collect(self) -> Iterator[GaugeMetricFamily | CounterMetricFamily]:
        snapshot = self.snapshot
        elections = snapshot.get("elections", {})
        for name, help_text in ELECTION_GAUGES.items():
            family = GaugeMetricFamily(PREFIX + name, help_text, labels=["election"])
            for election, values in elections.items():
                family.add_metric([election], float(values[name]))
            yield family
        for name, help_text in GAUGES.items():
            if name in snapshot:
                yield GaugeMetricFamily(PREFIX + name, help_text, value=float(snapshot[name]))
        for name, help_text in COUNTERS.items():
            if name in snapshot:
                yield CounterMetricFamily(PREFIX + name, help_text, value=float(snapshot[name]))
        info = GaugeMetricFamily(PREFIX + "leader_value", "The stable leader's advertised value (--advertise), "
                                 "as a label; absent while unknown.", labels=["election", "value"])
        for election, values in elections.items():
            if values["leader_value"] is not None:
                info.add_metric([election, values["leader_value"]], 1.0)
        yield info
        rejects = CounterMetricFamily(PREFIX + "rejects", "Inputs refused, by reason (protocol, auth, identity).",
                                      labels=["reason"])
        for reason, count in sorted(snapshot.get("rejects", {}).items()):
            rejects.add_metric([reason], float(count))
        yield rejects


class MetricsServer:
    """HTTP on ``--metrics-port``: ``/metrics`` (Prometheus), ``/healthz`` and ``/leader`` (JSON).

    ``/healthz``: 200 while the member's loop publishes (every 10 ticks), 503 once it has not
    for STALE_S (a stuck or overloaded member). ``/leader`` (``?election=NAME``, default the member's
    first election): this member's view of that election as JSON, with status 200 only on the stable
    leader and 503 elsewhere, so that an HTTP readiness probe (a load balancer's, Kubernetes') routes
    to the leader; 404 for an election the member is not in. With ``--expect`` the view has ``quorum`` (the
    count, expect, and why a minority names no leader) as LEADER? has.
    """

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.collector = SnapshotCollector()
        registry = CollectorRegistry(auto_describe=False)
        registry.register(self.collector)
        self.published_at = time.monotonic()
        metrics_app = make_wsgi_app(registry)

        def app(environ: dict[str, Any], start_response: Callable[..., Any]) -> list[bytes]:
            path = environ.get("PATH_INFO", "/")
            if path == "/healthz":
                age = time.monotonic() - self.published_at
                fresh = age < STALE_S
                return _json(start_response, 200 if fresh else 503,
                             {"ok": fresh, "snapshot_age_s": round(age, 3)})
            if path == "/leader":
                elections = self.collector.snapshot.get("elections", {})
                asked = parse_qs(environ.get("QUERY_STRING", "")).get("election")
                name = asked[-1] if asked else next(iter(elections), None)
                values = elections.get(name)
                if values is None:
                    return _json(start_response, 404, {"error": f"this member is not in election {name!r}",
                                                       "elections": sorted(elections)})
                view = {"election": name, "member": values["member_id"], "leader": values["leader"] or None,
                        "state": "stable" if values["stable"] else "electing",
                        "is_leader": bool(values["is_leader"]), "estimate": values["estimate"],
                        "generation": values["generation"] or None,
                        **({} if values.get("quorum") is None else {"quorum": values["quorum"]})}
                return _json(start_response, 200 if view["is_leader"] else 503, view)
            return metrics_app(environ, start_response)

        class Server(ThreadingWSGIServer):
            address_family = socket.AF_INET6 if ":" in host else socket.AF_INET

        self.server = make_server(host, port, app, Server, handler_class=_QuietHandler)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def publish(self, snapshot: dict[str, Any]) -> None:
        self.collector.snapshot = snapshot
        self.published_at = time.monotonic()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


STALE_S = 5.0


class _QuietHandler(WSGIRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
        pass


_REASONS = {200: "OK", 404: "Not Found", 503: "Service Unavailable"}


def _json(start_response: Callable[..., Any], status: int, body: dict[str, Any]) -> list[bytes]:
    data = json.dumps(body).encode()
    start_response(f"{status} {_REASONS[status]}",
                   [("Content-Type", "application/json"), ("Content-Length", str(len(data)))])
    return [data]
