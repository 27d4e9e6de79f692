"""Every command of ``leader-elect`` and every option, written once (see ``spec``): what they are
called, their types, defaults and help, and which typer-free function runs each."""

from __future__ import annotations

from ..core import defaults
from .spec import REQUIRED, Command, Opt

CONNECT = Opt("endpoint", "--connect", "str", REQUIRED, "A member's endpoint, tcp://HOST:PORT.")
TIMEOUT = Opt("timeout", "--timeout", "float", 2.0, "Seconds to wait for the member's reply.")
JSON = Opt("as_json", "--json", "bool", False, "Print JSON.")
KEYS = Opt("keys", "--keys", "Path", None, "Key directory (members run with --keys): our client key and the "
           "members' public keys.")
KEY_NAME = Opt("key_name", "--key-name", "str", None, "Which client key in --keys (default: the only one).")
CLIENT = (CONNECT, KEYS, KEY_NAME)
ELECTION = Opt("election", "--election", "str", "default", "The election to ask about (a member may take part in "
               "several: `status` lists them).")
LOG_DIR = Opt("log_dir", "--log-dir", "Path", "logs", "Folder for the run's member configs and logs.")

CONTROL = (
    Command(("leader",), "asking:leader", "Print the leader as the member at ENDPOINT sees it.", (
        *CLIENT, ELECTION, JSON,
        Opt("timeout", "--timeout", "float", None, "Seconds to wait for the member's reply (default 2), or with "
            "--wait for a stable leader (default 30)."),
        Opt("wait", "--wait", "bool", False, "Block until the member reports a stable leader (exit 1 if it does "
            "not within --timeout)."))),
    Command(("is-leader",), "asking:is_leader", "Exit 0 if the member at ENDPOINT is the stable leader, 1 if it is "
            "not, 2 for bad input, 3 if unreachable.", (
                *CLIENT, ELECTION, TIMEOUT,
                Opt("quiet", "--quiet", "bool", False, "Print nothing; the exit code says it."))),
    Command(("status",), "asking:status", "Neighbours with their last estimates and ages, parameters, message and "
            "reject counts.", (*CLIENT, JSON, TIMEOUT)),
    Command(("step-down",), "asking:step_down", "Make the member at ENDPOINT give up leadership for a while without "
            "leaving; then it returns.", (
                *CLIENT, ELECTION, JSON, TIMEOUT,
                Opt("for_s", "--for", "float", 30.0, "Seconds to stay out of the lead (at most a day)."))),
    Command(("set-id",), "asking:set_id", "Change the ID of the member at ENDPOINT at run time.", (
        Opt("new_id", None, "str", REQUIRED, "The new ID, an integer >= 1."), *CLIENT, ELECTION, JSON, TIMEOUT)),
    Command(("join-election",), "asking:join_election", "Make the member at ENDPOINT take part in election NAME "
            "from now on, with ID (or as a relay: it carries the election's news, never leads it).", (
                Opt("election", None, "str", REQUIRED, "The election's name."),
                Opt("new_id", None, "str", REQUIRED, "The member's ID in it, an integer >= 1 (a relay's only "
                    "names it)."),
                Opt("relay", "--relay", "bool", False, "Only relay the election."), *CLIENT, JSON, TIMEOUT)),
    Command(("leave-election",), "asking:leave_election", "Make the member at ENDPOINT leave election NAME (its "
            "claim released, BYE in it to every neighbour) and keep its other elections.", (
                Opt("election", None, "str", REQUIRED, "The election's name."), *CLIENT, JSON, TIMEOUT)),
    Command(("watch",), "asking:watch", "Stream leader changes of the member at ENDPOINT until interrupted.", (
        *CLIENT, ELECTION, JSON, TIMEOUT,
        Opt("count", "--count", "int", 0, "Stop after this many changes (0: until interrupted)."))),
)

MEMBER_OPTIONS = (
    Opt("member_id", "--id", "str", None, "This member's ID: an integer >= 1 (lowest leads).",
        excludes=("id_from_hostname", "id_offset")),
    Opt("elections", "--election", "str", None, "Take part in election NAME with ID, NAME=ID (repeatable; --id is "
        "the ID in the election named default): each election elects its own minimum over the same links.",
        many=True),
    Opt("relays", "--relay", "str", None, "Relay election NAME, NAME=ID (repeatable): carry its news, never lead "
        "it; the ID only names this member in it.", many=True),
    Opt("advertise_in", "--advertise-in", "str", None, "What to advertise while leading election NAME, NAME=VALUE "
        "(repeatable; --advertise is for every election).", many=True),
    Opt("id_from_hostname", "--id-from-hostname", "bool", False, "Take the ID from this host's name as a "
        "StatefulSet names its pods, NAME-N: N + --id-offset ($HOSTNAME, else the system's host name).",
        excludes=("member_id",)),
    Opt("id_offset", "--id-offset", "int", None, "Added to the N of --id-from-hostname (default 1: pod 0 gets ID "
        "1), so the priority order stays yours."),
    Opt("bind", "--bind", "str", None, "Endpoint to serve peers and clients, tcp://HOST:PORT."),
    Opt("peer", "--peer", "str", None, "A current member to join through (repeatable).", many=True),
    Opt("peers_dns", "--peers-dns", "str", None, "More seeds from DNS, NAME[:PORT]: NAME's A records (or, for "
        "_service._proto.NAME, its SRV records), looked up again every --peers-dns-every-s (a headless Service; "
        "PORT defaults to --bind's)."),
    Opt("peers_dns_server", "--peers-dns-server", "str", None, "The DNS server to ask, IPv4[:PORT] (default: the "
        "system's, /etc/resolv.conf)."),
    Opt("peers_dns_every_s", "--peers-dns-every-s", "float", None,
        f"Seconds between DNS lookups (default {defaults.PEERS_DNS_EVERY_S:g})."),
    Opt("tick_ms", "--tick-ms", "float", None, f"Tick period in milliseconds (default {defaults.TICK_MS:g})."),
    Opt("detect_ms", "--detect-ms", "float", None, "Failure detection: drop a neighbour silent this many "
        "milliseconds (default staleness_ticks x tick, 250)."),
    Opt("expect", "--expect", "int", None, "The members the cluster is meant to have: name a leader and claim only "
        "while this member counts more than half of them in its component (docs/SAFETY.md; default: each "
        "connected component elects its own leader)."),
    Opt("rest_ms", "--rest-ms", "float", None, "At rest (nothing moving, leader stable) run a round only this "
        f"often (default {defaults.REST_TICKS} ticks, shorter when --detect-ms is short; 0: never rest)."),
    Opt("config", "--config", "Path", None, "Member config TOML (services/member.example.toml)."),
    Opt("log_dir", "--log-dir", "Path", "logs", "Record to LOG_DIR/RUN_ID/NAME.NNNN.mcap."),
    Opt("state_dir", "--state-dir", "Path", None, "Keep the highest fencing generation heard of here, across "
        "restarts (default: LOG_DIR/state for `run`, none for `member`)."),
    Opt("no_record", "--no-record", "bool", False, "Do not record (recording is on by default)."),
    Opt("run_id", "--run-id", "str", None, "Run id shared by a cluster's members (default: start time and member "
        "id)."),
    Opt("name", "--name", "str", None, "Member name in file names (default: member-ID)."),
    Opt("quiet", "--quiet", "bool", False, "Do not log events to stderr."),
    Opt("drop_probability", "--drop-probability", "float", None, "Fault injection: drop each outgoing peer message "
        "with P."),
    Opt("delay_ms", "--delay-ms", "float", None, "Fault injection: delay outgoing peer messages."),
    Opt("keys", "--keys", "Path", None, "CurveZMQ key directory: our secret key and the allowlist "
        "(docs/SECURITY.md)."),
    Opt("log_max_bytes", "--log-max-bytes", "str", None, "Keep at most this much of this member's recording, "
        "oldest files first (default 8G; 0: no limit)."),
    Opt("log_max_age", "--log-max-age", "str", None, "Remove this member's recording files older than this "
        "(default 48h; 0: no limit)."),
    Opt("advertise", "--advertise", "str", None, "A short string every member shows as the leader's value while "
        "this member leads (e.g. http://db-1:8080)."),
    Opt("metrics_port", "--metrics-port", "int", None, "Serve Prometheus metrics on this port."),
    Opt("metrics_host", "--metrics-host", "str", None, "Address for --metrics-port (default 127.0.0.1)."),
    Opt("log_format", "--log-format", "str", None, "text (default) or json: one object a line."),
)

RUN_OPTIONS = (
    Opt("run_election", "--run-election", "str", None, "The election whose leader runs the command (default: the "
        "default election, or the first --election)."),
    Opt("grace_s", "--grace-s", "float", 5.0, "Seconds between SIGTERM and SIGKILL when the command must stop."),
    Opt("lease_ms", "--lease-ms", "float", None, "The command's lease: its supervisor kills it unless this member "
        f"renews it within this many ms (default {defaults.LEASE_OF_STALENESS:g} x --detect-ms, 100)."),
)

MEMBERS = (
    Command(("member",), "member:member", "Run one member daemon until SIGTERM/SIGINT (then BYE to every "
            "neighbour, exit 0). Every option can also come from the environment, LEADER_ELECT_<OPTION> "
            "(LEADER_ELECT_TICK_MS): the command line wins over the environment, which wins over --config.",
            MEMBER_OPTIONS, env=True),
    Command(("run",), "member:run", "A member that runs `-- CMD ARGS...` only while it is the stable leader.\n\n"
            "Started when it becomes the stable leader and no earlier leader's command can still be alive, SIGTERM "
            "(then SIGKILL after --grace-s) when it stops being the leader, leaves or is stopped; started again when "
            "leadership returns. Its supervisor kills it if this member stalls for longer than --lease-ms. The "
            "command gets LEADER_ELECT_MEMBER, LEADER_ELECT_LEADER and LEADER_ELECT_GENERATION (a fencing token); "
            "it dies with the member, even on kill -9. The member exits 0, or 1 if the command had to be killed.",
            (*RUN_OPTIONS, *MEMBER_OPTIONS), after_dashes=True, env=True),
)

CLUSTERS = (
    Command(("cluster",), "cluster:cluster", "Start one real member process per member of SPEC, apply its events, "
            "print the leader timeline.", (
                Opt("spec", None, "str", REQUIRED, "Cluster spec: a scenario TOML with time in ticks, or `demo`."),
                LOG_DIR, JSON)),
    Command(("demo",), "cluster:demo", "Run the shipped demo spec (leader_elect/shipped/demo.toml): 8 real members, "
            "a crash, a join, an ID change, a leave.", (LOG_DIR, JSON)),
)

KEY_COMMANDS = (
    Command(("keys", "generate"), "keys:generate", "Write a key pair. Copy every NAME.key to every member's key "
            "directory; keep NAME.key_secret private.", (
                Opt("directory", None, "Path", REQUIRED, "Key directory (made if missing)."),
                Opt("name", "--name", "str", REQUIRED, "Key name: files NAME.key and NAME.key_secret."),
                Opt("endpoint", "--endpoint", "str", None, "A member key: the endpoint that member binds. Without "
                    "it, a client key for operators' CLI calls."),
                JSON)),
)

RECORDINGS = (
    Command(("logs", "recover"), "record:recover", "Rewrite a truncated recording as a valid indexed MCAP with "
            "every complete message.", (
                Opt("path", None, "Path", REQUIRED, "A (possibly truncated) recording."),
                Opt("out", "--out", "Path", None, "Where to write (default: PATH with .recovered.mcap)."), JSON)),
    Command(("replay",), "record:replay", "Re-run every recorded member from its inputs; exit 0 only if every "
            "output matches bit for bit.", (
                Opt("path", None, "Path", REQUIRED, "A run folder or one member's .mcap file."), JSON)),
    Command(("analyze",), "record:analyze", "Merge a run's members on one time axis: leader timeline, time to "
            "agree, the safety ledger, counts.", (
                Opt("path", None, "Path", REQUIRED, "A run folder, one member's .mcap, or a simulate --mcap file."),
                Opt("plot", "--plot", "Path", None, "PNG: every estimate over time, M* dashed, and a row per member "
                    "coloured by the leader it named."),
                Opt("csv_out", "--csv", "Path", None, "Long CSV: t_s,member,x,M,mstar,leader,stable."),
                Opt("start", "--from", "str", None, "Start of the window: seconds from the run's first record, or "
                    "an ISO time."),
                Opt("end", "--to", "str", None, "End of the window (as --from)."),
                Opt("election", "--election", "str", None, "The election to report on (default: the default one; "
                    "a run of several also gets every other's leader timeline)."),
                JSON)),
)

SIMULATION = (
    Command(("simulate",), "sim:simulate", "Run a scenario in the synchronous simulator.", (
        Opt("scenario", None, "str", REQUIRED, "Scenario TOML file (docs/SCENARIOS.md), or a shipped one by name: "
            "paper-scenario-1, paper-scenario-2, demo."),
        Opt("law", "--law", "str", "excited", "excited (the paper's eq. s.xi) or max-consensus."),
        Opt("out", "--out", "Path", None, "Write the trajectory as CSV (t,member,x,M,mstar)."),
        Opt("plot", "--plot", "Path", None, "Write a PNG of the estimates with M* dashed."),
        Opt("as_json", "--json", "bool", False, "Print the summary as JSON."),
        Opt("mcap", "--mcap", "Path", None, "Write the trajectory as MCAP /tick records (iteration t at t * 10 ms) "
            "for leader-elect analyze."))),
    Command(("tune",), "sim:tune", "Find by simulation an excitation for a cluster, with its settled error and "
            "failover time.", (
                Opt("members", "--members", "int", REQUIRED, "Number of members N."),
                Opt("diameter", "--diameter", "int", REQUIRED, "Largest hop distance between two members."),
                Opt("max_id", "--max-id", "int", REQUIRED, "Largest member ID in use."),
                Opt("kappa", "--kappa", "float", defaults.KAPPA, "k_i = kappa / |N_i|."),
                Opt("tick_ms", "--tick-ms", "float", defaults.TICK_MS, "Tick period, to express failover in "
                    "seconds."),
                Opt("target", "--target-error", "float", 0.5, "Largest settled error allowed, in IDs (< 1)."),
                Opt("design", "--design", "str", "momentum", "momentum (adaptive, the default) or constant."),
                JSON)),
    Command(("explore",), "sim:explore", "Run seeded random schedules of real members on the virtual-time network "
            "and check every promise of a leader election (leader_elect/sim/schedules.py); exit 1 if any schedule "
            "broke one.", (
                Opt("seeds", "--seeds", "int", 200, "How many schedules, seeds FIRST .. FIRST + SEEDS - 1.",
                    minimum=1),
                Opt("first", "--first", "int", 0, "The first seed.", minimum=0),
                Opt("seed", "--seed", "int", None, "Run this one schedule (a failing seed's replay).", minimum=0),
                Opt("verbose", "--verbose", "bool", False, "Print every event and violation of each schedule."),
                JSON)),
)

#: Every command, in the order ``--help`` lists them.
COMMANDS: tuple[Command, ...] = (*CONTROL, *MEMBERS, *CLUSTERS, *KEY_COMMANDS, *RECORDINGS, *SIMULATION)

#: The command groups (``keys generate``) and their help.
GROUPS = {"keys": "CurveZMQ keys for --keys (docs/SECURITY.md).", "logs": "Inspect and mend MCAP recordings."}


def find(argv: list[str]) -> Command | None:
    """The command ``argv`` starts with, if any."""
    for command in COMMANDS:
        if tuple(argv[:len(command.words)]) == command.words:
            return command
    return None
