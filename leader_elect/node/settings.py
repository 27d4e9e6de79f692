"""Member settings: built-in defaults < config file (TOML) < environment (LEADER_ELECT_<OPTION>) < command-line
flags (the CLI merges the last two: cli/parse.py).

The defaults are justified by simulation in docs/OPERATIONS.md (``leader-elect tune``
reproduces them); every value is checked here so a bad setting stops the daemon at
start with one clear line.
"""

from __future__ import annotations

import math
import re
import socket
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..core import defaults
from ..core.config import MemberConfig
from ..core.errors import ParameterError
from ..core.excitation import DEFAULT_MOMENTUM, Excitation, excitation_from_dict
from ..core.wire import DEFAULT_ELECTION, MAX_ELECTIONS, ProtocolError, check_advert, check_election
from ..record.writer import DEFAULT_MAX_AGE_S, DEFAULT_MAX_BYTES, Retention
from .endpoints import SettingsError, check_endpoint, parse_id
from .faults import FaultInjector

DEFAULT_TICK_MS = defaults.TICK_MS
DEFAULT_EXCITATION: Excitation = DEFAULT_MOMENTUM
DEFAULT_KAPPA = defaults.KAPPA
DEFAULT_MU = defaults.MU
DEFAULT_STALENESS_TICKS = defaults.STALENESS_TICKS
DEFAULT_WINDOW = defaults.WINDOW
DEFAULT_LISTEN_TICKS = defaults.LISTEN_TICKS

CONFIG_KEYS = {
    "id", "bind", "peers", "tick_ms", "mu", "kappa", "h", "staleness_ticks", "detect_ms", "window", "hello_every",
    "initial_estimate", "listen_ticks", "isolation_ticks", "drop_probability", "delay_ms", "fault_seed",
    "keys", "metrics_port", "metrics_host", "log_format", "log_max_bytes", "log_max_age", "advertise", "rest_ms",
    "state_dir", "id_from_hostname", "id_offset", "peers_dns", "peers_dns_server", "peers_dns_every_s",
    "elections", "relays", "advertise_in", "run_election", "expect",
}

#: A StatefulSet's pod names: NAME-ORDINAL (the host name's first label).
_ORDINAL = re.compile(r"^.+-([0-9]+)$")



@dataclass(frozen=True)
class ElectionSpec:
    """One election a member takes part in: its name, the member's ID in it, whether it only relays it, and
    what it advertises while it leads it."""

    name: str
    member_id: int
    relay: bool = False
    advertise: str | None = None


@dataclass(frozen=True)
class DaemonSettings:
    #: The configuration every election's member shares; its ID is the first election's (``election_config``).
    config: MemberConfig
    bind: str
    peers: tuple[str, ...]
    tick_ms: float
    faults: FaultInjector
    keys: Path | None = None
    metrics_port: int | None = None
    metrics_host: str = "127.0.0.1"
    log_format: str = "text"
    retention: Retention = Retention()
    #: Where the member keeps its highest fencing generation between processes (node/state.py); None: not kept.
    state_dir: Path | None = None
    #: Seeds from DNS (node/discovery.py): the name and the port its A records are reached at; None: none.
    peers_dns: tuple[str, int] | None = None
    #: The DNS server to ask (address, port); None: the system's (/etc/resolv.conf).
    peers_dns_server: tuple[str, int] | None = None
    peers_dns_every_s: float = defaults.PEERS_DNS_EVERY_S
    #: The elections, the default one (``--id``) first; empty: the default election with ``config``'s ID.
    elections: tuple[ElectionSpec, ...] = ()
    #: The election whose leader runs `run`'s command (None: the first).
    run_election: str | None = None

    def election_specs(self) -> tuple[ElectionSpec, ...]:
        return self.elections or (ElectionSpec(DEFAULT_ELECTION, self.config.member_id, False, self.config.advertise),)

    def election_config(self, spec: ElectionSpec) -> MemberConfig:
        """The member configuration of one election."""
        return replace(self.config, member_id=spec.member_id, relay=spec.relay, advertise=spec.advertise)


SIZE_UNITS = {"": 1, "K": 1024, "M": 1024**2, "G": 1024**3, "T": 1024**4}
AGE_UNITS = {"": 1.0, "s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}


def parse_limit(value: Any, units: dict[str, float], what: str, example: str) -> float | None:
    """'8G', '500M', '48h', '2d', a plain number, or 0 / 'none' for no limit."""
    text = "" if isinstance(value, bool) else str(value).strip()
    if text.lower() in ("0", "none", "off"):
        return None
    match = re.fullmatch(r"([0-9]*\.?[0-9]+)\s*([A-Za-z]?)", text)
    unit = next((u for u in (match[2], match[2].upper(), match[2].lower()) if u in units), None) if match else None
    if match is None or unit is None or float(match[1]) <= 0:
        raise SettingsError(f"{what} must be a number with an optional unit ({example}) or 0, got {value!r}")
    return float(match[1]) * units[unit]


def load_config_file(path: str | Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except FileNotFoundError:
        raise SettingsError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as error:
        raise SettingsError(f"{path}: TOML syntax error: {error}") from None
    table = data.get("member", data)
    unknown = sorted(set(table) - CONFIG_KEYS)
    if unknown:
        raise SettingsError(f"{path}: unknown key(s) {unknown}; allowed: {sorted(CONFIG_KEYS)}")
    return dict(table)


def staleness_from(values: dict[str, Any], tick_ms: float) -> Any:
    """Failure detection: ``detect_ms`` (milliseconds of silence before a neighbour is dropped, rounded
    up to whole ticks) or ``staleness_ticks``; not both."""
    detect_ms = values.get("detect_ms")
    if detect_ms is None:
        return values.get("staleness_ticks", DEFAULT_STALENESS_TICKS)
    if "staleness_ticks" in values:
        raise SettingsError("give detect_ms or staleness_ticks, not both")
    if isinstance(detect_ms, bool) or not isinstance(detect_ms, (int, float)) or not detect_ms > 0:
        raise SettingsError(f"detect_ms must be a positive number of milliseconds, got {detect_ms!r}")
    return max(1, math.ceil(detect_ms / tick_ms - 1e-9))


def rest_from(values: dict[str, Any], tick_ms: float) -> int | None:
    """Ticks between rounds at rest from ``rest_ms`` (rounded to whole ticks; 0 or one tick: never rest),
    or None for the default (``defaults.rest_ticks_for`` the staleness)."""
    rest_ms = values.get("rest_ms")
    if rest_ms is None:
        return None
    if isinstance(rest_ms, bool) or not isinstance(rest_ms, (int, float)) or not rest_ms >= 0:
        raise SettingsError(f"rest_ms must be a number of milliseconds >= 0, got {rest_ms!r}")
    return max(1, round(rest_ms / tick_ms))


def host_name() -> str:
    """This host's name as a pod sees its own: $HOSTNAME (Kubernetes sets it), else the system's."""
    import os

    return os.environ.get("HOSTNAME") or socket.gethostname()


def id_from_hostname(hostname: str, offset: Any) -> int:
    """A StatefulSet pod's ID: the ordinal N of NAME-N (first label of the host name) plus ``offset``."""
    if isinstance(offset, bool) or not isinstance(offset, int) or offset < 0:
        raise SettingsError(f"id_offset must be an integer >= 0, got {offset!r}")
    match = _ORDINAL.match(hostname.split(".", 1)[0])
    if match is None:
        raise SettingsError(f"--id-from-hostname: host name {hostname!r} does not end in -N (a StatefulSet pod's "
                            "ordinal, for example leader-elect-3)")
    return parse_id(str(int(match[1]) + offset))


def member_id_from(values: dict[str, Any]) -> int | None:
    """The ID in the default election: ``id``, or from the host name with ``id_from_hostname`` (not both);
    None for a member only in named elections."""
    given = values.get("id") is not None
    if values.get("id_from_hostname"):
        if given:
            raise SettingsError("give --id or --id-from-hostname, not both")
        return id_from_hostname(host_name(), values.get("id_offset", 1))
    if values.get("id_offset") is not None:
        raise SettingsError("--id-offset goes with --id-from-hostname")
    if not given:
        if values.get("elections") or values.get("relays"):
            return None
        raise SettingsError("a member needs --id, --id-from-hostname or --election NAME=ID (or id in its config file)")
    return parse_id(values["id"])


def _pairs(value: Any, what: str, example: str) -> list[tuple[str, Any]]:
    """NAME=VALUE items: a TOML table, or the strings of a repeatable option."""
    if isinstance(value, dict):
        return list(value.items())
    if isinstance(value, str):
        value = value.split()
    if not isinstance(value, (list, tuple)):
        raise SettingsError(f"{what} must be a table or NAME=VALUE items ({example}), got {value!r}")
    pairs = []
    for item in value:
        name, equals, rest = str(item).partition("=")
        if not equals or not rest:
            raise SettingsError(f"{what} takes NAME=VALUE ({example}), got {item!r}")
        pairs.append((name.strip(), rest.strip()))
    return pairs


def _name(name: Any, what: str) -> str:
    try:
        return check_election(name)
    except ProtocolError as error:
        raise SettingsError(f"{what}: {error.detail}") from None


def elections_from(values: dict[str, Any], default_id: int | None) -> tuple[ElectionSpec, ...]:
    """The elections: the default one with ``default_id``, ``elections`` (NAME=ID) and ``relays`` (NAME=ID,
    the ID naming the relay only), each with its ``advertise_in`` value (NAME=VALUE) or ``advertise``."""
    specs: dict[str, tuple[int, bool]] = {}
    if default_id is not None:
        specs[DEFAULT_ELECTION] = (default_id, False)
    for key, relay, option in (("elections", False, "--election"), ("relays", True, "--relay")):
        for name, id_text in _pairs(values.get(key) or [], option, f"{option} backups=3"):
            name = _name(name, option)
            if name in specs:
                why = " (the default election is --id's)" if name == DEFAULT_ELECTION and default_id else ""
                raise SettingsError(f"{option}: election {name!r} is given twice{why}")
            specs[name] = (parse_id(str(id_text)), relay)
    if len(specs) > MAX_ELECTIONS:
        raise SettingsError(f"at most {MAX_ELECTIONS} elections in one member, got {len(specs)}")
    advertised = {}
    for name, value in _pairs(values.get("advertise_in") or [], "--advertise-in", "--advertise-in db=tcp://db-1:5432"):
        name = _name(name, "--advertise-in")
        if name not in specs:
            raise SettingsError(f"--advertise-in: this member is not in election {name!r}")
        try:
            advertised[name] = check_advert(value)
        except ProtocolError as error:
            raise SettingsError(f"--advertise-in {name}: {error.detail}") from None
    run_election = values.get("run_election")
    if run_election is not None and run_election not in specs:
        raise SettingsError(f"--run-election: this member is not in election {run_election!r} "
                            f"(its elections: {sorted(specs)})")
    advertise = values.get("advertise")
    return tuple(ElectionSpec(name, id_, relay, None if relay else advertised.get(name, advertise))
                 for name, (id_, relay) in specs.items())


_DNS_NAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9_]([A-Za-z0-9_-]{0,62})(\.[A-Za-z0-9_]([A-Za-z0-9_-]{0,62}))*\.?$")


def _port_of(text: str, what: str, example: str) -> int:
    if not text.isdigit() or not 0 < int(text) < 65536:
        raise SettingsError(f"{what}: the port must be in 1..65535 ({example}), got {text!r}")
    return int(text)


def dns_from(values: dict[str, Any], bind: str) -> tuple[tuple[str, int] | None, tuple[str, int] | None, float]:
    """``peers_dns`` NAME[:PORT] (the port defaults to our own), ``peers_dns_server`` IPv4[:PORT] (default 53)
    and ``peers_dns_every_s``, checked."""
    every = values.get("peers_dns_every_s", defaults.PEERS_DNS_EVERY_S)
    if isinstance(every, bool) or not isinstance(every, (int, float)) or not 0.1 <= every <= 3600:
        raise SettingsError(f"peers_dns_every_s must be a number of seconds in [0.1, 3600], got {every!r}")
    text = values.get("peers_dns")
    server_text = values.get("peers_dns_server")
    if text is None:
        if server_text is not None:
            raise SettingsError("--peers-dns-server goes with --peers-dns")
        return None, None, float(every)
    name, _, port = str(text).partition(":")
    if not _DNS_NAME.match(name):
        raise SettingsError(f"peers_dns must be NAME[:PORT], a DNS name (example: leader-elect.default.svc:7700), "
                            f"got {text!r}")
    peers = name, _port_of(port, "peers_dns", "leader-elect.default.svc:7700") if port else int(bind.rpartition(":")[2])
    server = None
    if server_text is not None:
        address, _, server_port = str(server_text).partition(":")
        try:
            socket.inet_aton(address)
        except OSError:
            raise SettingsError(f"peers_dns_server must be IPv4[:PORT], got {server_text!r}") from None
        server = address, _port_of(server_port, "peers_dns_server", "10.0.0.10:53") if server_port else 53
    return peers, server, float(every)


def build_settings(values: dict[str, Any]) -> DaemonSettings:
    """Merge, check and freeze the settings of one member."""
    elections = elections_from(values, member_id_from(values))
    member_id = elections[0].member_id
    if not values.get("bind"):
        raise SettingsError("a member needs --bind tcp://HOST:PORT (or bind in its config file)")
    bind = check_endpoint(values["bind"], "--bind")
    peers = tuple(check_endpoint(p, "--peer") for p in values.get("peers") or ())
    tick_ms = values.get("tick_ms", DEFAULT_TICK_MS)
    if isinstance(tick_ms, bool) or not isinstance(tick_ms, (int, float)) or not 0.1 <= tick_ms <= 60_000:
        raise SettingsError(f"tick_ms must be a number in [0.1, 60000], got {tick_ms!r}")
    staleness_ticks = staleness_from(values, float(tick_ms))
    try:
        h = values.get("h", DEFAULT_EXCITATION)
        excitation = h if isinstance(h, Excitation) else excitation_from_dict(h)
        config = MemberConfig(
            member_id=member_id,
            endpoint=bind,
            mu=float(values.get("mu", DEFAULT_MU)),
            kappa=float(values.get("kappa", DEFAULT_KAPPA)),
            excitation=excitation,
            staleness_ticks=staleness_ticks,
            window=values.get("window", DEFAULT_WINDOW),
            hello_every=values.get("hello_every", 20),
            initial_estimate=values.get("initial_estimate"),
            listen_ticks=values.get("listen_ticks", DEFAULT_LISTEN_TICKS),
            isolation_ticks=values.get("isolation_ticks", defaults.ISOLATION_TICKS),
            advertise=values.get("advertise"),
            rest_ticks=rest_from(values, float(tick_ms)),
            expect=values.get("expect"),
        )
    except (ParameterError, ValueError, TypeError) as error:
        raise SettingsError(str(error)) from None
    try:
        faults = FaultInjector(float(values.get("drop_probability", 0.0)), float(values.get("delay_ms", 0.0)),
                               values.get("fault_seed"))
    except (ValueError, TypeError) as error:
        raise SettingsError(f"fault injection: {error}") from None
    keys = values.get("keys")
    if keys is not None and not Path(keys).is_dir():
        raise SettingsError(f"keys {keys!r} is not a directory (make one with leader-elect keys generate)")
    metrics_port = values.get("metrics_port")
    if metrics_port is not None and (isinstance(metrics_port, bool) or not isinstance(metrics_port, int)
                                     or not 0 < metrics_port < 65536):
        raise SettingsError(f"metrics_port must be a port in 1..65535, got {metrics_port!r}")
    log_format = values.get("log_format", "text")
    if log_format not in ("text", "json"):
        raise SettingsError(f"log_format must be text or json, got {log_format!r}")
    max_bytes = parse_limit(values.get("log_max_bytes", DEFAULT_MAX_BYTES), SIZE_UNITS, "log_max_bytes",
                            "8G, 500M, bytes")
    max_age = parse_limit(values.get("log_max_age", DEFAULT_MAX_AGE_S), AGE_UNITS, "log_max_age", "48h, 2d, seconds")
    retention = Retention(int(max_bytes) if max_bytes is not None else None, max_age)
    state_dir = values.get("state_dir")
    if state_dir is not None and (not isinstance(state_dir, (str, Path)) or not str(state_dir)):
        raise SettingsError(f"state_dir must be a directory path, got {state_dir!r}")
    peers_dns, dns_server, dns_every = dns_from(values, bind)
    return DaemonSettings(config, bind, peers, float(tick_ms), faults, Path(keys) if keys is not None else None,
                          metrics_port, str(values.get("metrics_host", "127.0.0.1")), log_format, retention,
                          Path(state_dir) if state_dir is not None else None, peers_dns, dns_server, dns_every,
                          elections, values.get("run_election"))
