"""Soak: 16 real members for 10 minutes with churn (kill -9 and restart) and 5% message loss.

The members run the daemons' defaults (tick 10 ms, momentum excitation) with every
outgoing peer message dropped with probability ``--loss``, recording to MCAP, on a
2-connected graph (a ring with chords, so one member down never splits it). Every
``--churn-s`` seconds the harness either kills a live member with SIGKILL (every third
kill the leader, the others a random member) or restarts the one it killed. Four times a
second it asks every live member for its leader, all at once.

Printed (figures, no assertions):
- agreement: the fraction of samples in which every live member names the minimum ID of
  the live members as stable (a member just restarted and still electing counts against);
- the longest stretch without agreement, in seconds, and the time without agreement after each
  kind of churn (a kill of the leader or of another member, a restart of the minimum or of
  another member), charged to the churn before it;
- the safety ledger (leader_elect/core/safety.py): seconds with two connected members both
  claiming ``is_leader``; seconds with two live `leader-elect run` commands of connected members
  (every member is a `run` member whose command writes a pid file, counted at each sample;
  ``--no-commands``: plain members); seconds with a member stable on a departed or non-minimum leader
  after its component was unchanged for staleness + window; the longest stretch a
  component had no single stable leader;
- crashes: member processes that exited without being killed (restarted when seen);
- memory: resident set growth of each member process that lived long enough (from 330 s
  after its start, past its first file rotation, to its end, at least 120 s), in MB per
  hour: median and largest; and the resident set of every member at the end;
- spurious drops: neighbours a member dropped during the soak while they were up (more than 1 s
  from their kill and restart), as silent (``neighbour-expired``) or as a link that closed
  (``neighbour-lost``: the peer heartbeats found it silent), their count and rate per hour, from
  the members' JSON logs;
- MCAP loss on kill -9: wall time from the last record that made it into the killed
  member's file to the kill (bounded by the 1 s flush), median and largest, and
  whether every killed file was readable.

    python benchmarks/soak.py [--members 16] [--seconds 600] [--churn-s 10] [--loss 0.05] [--no-commands]
        [--setting K=V ...]
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from leader_elect.core.config import MemberConfig
from leader_elect.core.safety import SafetyLedger, components_of
from leader_elect.ops.commands import CHILD, Children
from leader_elect.ops.local import LocalCluster, LocalMember, views_at_once, wait_until
from leader_elect.record.reader import member_files, read_file

#: Memory is measured from just after a member's first file rotation (recordings rotate every 1500
#: chunks, 5 minutes): before it, the MCAP writer's chunk index grows (bounded, about 1.2 MB).
RSS_WARMUP_S = 330.0
RSS_MIN_SPAN_S = 120.0
SAMPLE_S = 0.25
#: A drop this close to the dropped member's kill or restart is not counted as spurious.
SPURIOUS_MARGIN_S = 1.0
#: The events of a member dropping a neighbour (core/member.py).
DROPS = ("neighbour-expired", "neighbour-lost")


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


@dataclass
class Life:
    """One member process from its start to its kill (or the end of the soak)."""

    member: LocalMember
    started: float
    first_rss: tuple[float, float] | None = None  # (time, MB) 30 s after the start
    last_rss: tuple[float, float] | None = None

    def sample(self, now: float) -> None:
        if self.member.process is None or now - self.started < RSS_WARMUP_S:
            return
        value = rss_mb(self.member.process.pid)
        if value is None:
            return
        if self.first_rss is None:
            self.first_rss = (now, value)
        self.last_rss = (now, value)

    def growth_mb_per_hour(self) -> float | None:
        if self.first_rss is None or self.last_rss is None or self.last_rss[0] - self.first_rss[0] < RSS_MIN_SPAN_S:
            return None
        return (self.last_rss[1] - self.first_rss[1]) / (self.last_rss[0] - self.first_rss[0]) * 3600.0


@dataclass
class Soak:
    cluster: LocalCluster
    members: list[LocalMember]
    rng: random.Random
    asking: ThreadPoolExecutor
    lives: dict[int, Life] = field(default_factory=dict)
    down: LocalMember | None = None
    kills: list[tuple[LocalMember, int, Path]] = field(default_factory=list)  # member, wall ns, active file
    down_spans: list[list] = field(default_factory=list)  # [port, wall s killed, wall s restarted or None]
    crashes: list[str] = field(default_factory=list)
    kill_count: int = 0
    edges: list[tuple[int, int]] = field(default_factory=list)  # by port
    ledger: SafetyLedger | None = None
    commands: Children | None = None  # the members' `run` commands, from their pid files
    last_event: str = "start"  # what the churn did last (``EVENTS``)
    #: Wall seconds of the soak itself: drops outside it (the start's joins, the stop's links closing as the
    #: cluster stops) are not the soak's.
    began_s: float = 0.0
    ended_s: float = 0.0

    def start_life(self, member: LocalMember) -> None:
        self.lives.setdefault(member.port, Life(member, time.monotonic()))

    def expected(self) -> int:
        return min(m.member_id for m in self.members if m is not self.down)

    def agreed(self) -> bool:
        expected = self.expected()
        views = views_at_once([m for m in self.members if m is not self.down], self.asking)
        if self.ledger is not None:  # a restarted member is in a component once it is up (LocalMember.up)
            up = [m for m in self.members if m is not self.down and m.up]
            self.ledger.observe(time.monotonic(), components_of([m.port for m in up], self.edges),
                                {m.port: m.member_id for m in up}, {m.port: views[m.port] for m in up},
                                None if self.commands is None else self.live_commands())
        return all(v is not None and v["state"] == "stable" and v["leader"] == expected for v in views.values()) \
            and sum(v["is_leader"] for v in views.values() if v is not None) == 1

    def live_commands(self) -> dict[int, int]:
        """Live commands by member port (a command's pid file names its member's ID)."""
        assert self.commands is not None
        return self.commands.by_member({m.member_id: m.port for m in self.members})

    def churn(self, ended: list[Life]) -> str:
        if self.down is None:
            self.kill_count += 1
            # Every third kill is the leader's (a failover); the others hit a random member.
            victim = min(self.members, key=lambda m: m.member_id) if self.kill_count % 3 == 0 else \
                self.rng.choice(self.members)
            chain = member_files(self.cluster.workdir / "run").get(f"m{victim.port}", [])
            ended.append(self.lives.pop(victim.port))
            self.kills.append((victim, time.time_ns(), chain[-1]))
            self.last_event = EVENTS[0] if victim.member_id == self.expected() else EVENTS[1]
            victim.signal(9)
            self.down = victim
            self.down_spans.append([victim.port, time.time(), None])
            return f"kill -9 member {victim.member_id}"
        member, self.down = self.down, None
        self.down_spans[-1][2] = time.time()
        member.start()
        self.start_life(member)
        self.last_event = EVENTS[2] if member.member_id == self.expected() else EVENTS[3]
        return f"restart member {member.member_id}"

    def check_crashes(self, ended: list[Life]) -> None:
        for member in self.members:
            if member is not self.down and member.process is not None and member.process.poll() is not None:
                self.crashes.append(f"member {member.member_id} exited with {member.process.returncode}")
                ended.append(self.lives.pop(member.port))
                member.process = None
                member.start()
                self.start_life(member)


#: What the churn did last, which the time without agreement until the next churn is charged to.
EVENTS = ("kill of the leader", "kill of another member", "restart of the minimum", "restart of another member")


def ring_with_chords(n: int) -> list[tuple[int, int]]:
    edges = [(i, (i + 1) % n) for i in range(n)]
    edges += [(i, (i + n // 4) % n) for i in range(0, n, 2)]
    return edges


@dataclass
class Observed:
    soak: Soak
    ended: list[Life]
    samples: list[bool]
    disagreement_s: dict[str, float]  # by the churn event before it (``EVENTS``)
    longest_s: float
    rss_now: list[float]


def observe(args: argparse.Namespace, workdir: Path, rng: random.Random) -> Observed:
    """Start the cluster, churn it for ``args.seconds`` while sampling; every member is stopped on return."""
    ids = rng.sample(range(1, 10 * args.members + 1), args.members)
    settings = {"tick_ms": args.tick_ms, "drop_probability": args.loss, "log_format": '"json"', **dict(args.setting)}
    pids = workdir / "pids"
    if not args.no_commands:
        pids.mkdir(parents=True, exist_ok=True)
        settings["__run__"] = [sys.executable, "-c", CHILD, str(pids)]
        settings["__grace_s__"] = 2.0
    with LocalCluster(workdir, settings) as cluster, ThreadPoolExecutor(max_workers=args.members) as asking:
        members = [cluster.add(member_id, start=False) for member_id in ids]
        for a, b in ring_with_chords(args.members):
            members[b].peers.append(members[a].endpoint)
        soak = Soak(cluster, members, rng, asking)
        soak.commands = None if args.no_commands else Children(pids, strict=False)
        soak.edges = [(members[a].port, members[b].port) for a, b in ring_with_chords(args.members)]
        for member in members:
            member.start()
            soak.start_life(member)
        wait_until(soak.agreed, timeout=300, interval=0.5, what="the first agreement")
        config = MemberConfig(1, "tcp://127.0.0.1:1")  # the defaults the members run with
        grace_s = (config.staleness_ticks + config.window) * args.tick_ms / 1000.0
        soak.ledger = SafetyLedger(grace_s)
        print(f"{args.members} members agree on {soak.expected()}; soaking {args.seconds:g} s", flush=True)
        ended: list[Life] = []
        samples: list[bool] = []
        disagreement = dict.fromkeys(EVENTS, 0.0)
        longest = current = 0.0
        start = time.monotonic()
        soak.began_s = time.time()
        next_churn = start + args.churn_s
        while (now := time.monotonic()) - start < args.seconds:
            if now >= next_churn:
                print(f"  {now - start:7.1f} s  {soak.churn(ended)}", flush=True)
                next_churn += args.churn_s
            soak.check_crashes(ended)
            ok = soak.agreed()
            samples.append(ok)
            if not ok and soak.last_event in disagreement:
                disagreement[soak.last_event] += SAMPLE_S
            current = 0.0 if ok else current + SAMPLE_S
            longest = max(longest, current)
            for life in soak.lives.values():
                life.sample(now)
            time.sleep(max(0.0, SAMPLE_S - (time.monotonic() - now)))
        soak.ended_s = time.time()
        ended.extend(soak.lives.values())
        rss_now = [v for v in (rss_mb(m.process.pid) for m in members if m.process) if v is not None]
    return Observed(soak, ended, samples, disagreement, longest, rss_now)


def spurious_drops(soak: Soak) -> list[dict]:
    """Every neighbour a member dropped (``neighbour-expired``: silent for its staleness; ``neighbour-lost``:
    its link closed, which the peer heartbeats do to a link whose far end stopped answering) while that
    neighbour was up: not within SPURIOUS_MARGIN_S of its kill or its restart, during the soak. Read from the
    members' JSON logs after the soak."""
    down: dict[int, list[tuple[float, float]]] = {}
    for port, killed_s, restarted_s in soak.down_spans:  # one still down at the end: until then
        down.setdefault(port, []).append((killed_s, soak.ended_s if restarted_s is None else restarted_s))
    found = []
    for member in soak.members:
        for record in member.log_records():
            if record["event"] not in DROPS:
                continue
            at = datetime.fromisoformat(record["ts"]).timestamp()
            if not soak.began_s <= at <= soak.ended_s:
                continue
            port = int(record["endpoint"].rsplit(":", 1)[1])
            if not any(start - SPURIOUS_MARGIN_S <= at <= end + SPURIOUS_MARGIN_S for start, end in down.get(port, ())):
                found.append({"at": record["ts"], "member": record["member"], "dropped": record["endpoint"],
                              "how": record["event"]})
    return found


def run(args: argparse.Namespace) -> dict:
    with tempfile.TemporaryDirectory() as workdir:
        seen = observe(args, Path(workdir), random.Random(args.seed))
        spurious = spurious_drops(seen.soak)
        # Read the killed files after the members stopped, so the reading competes with nobody.
        losses, unreadable = [], 0
        for _, killed_ns, path in seen.soak.kills:
            try:
                last = read_file(path, topics=set()).last_log_time  # count only: decoding is not needed
            except Exception:  # noqa: BLE001 - a file we cannot read at all is the finding
                last = None
            if last is None:
                unreadable += 1
            else:
                losses.append((killed_ns - last) / 1e9)
    growth = [g for g in (life.growth_mb_per_hour() for life in seen.ended) if g is not None]
    samples = seen.samples
    return {
        "members": args.members, "seconds": args.seconds, "settings": dict(args.setting), "loss": args.loss,
        "churn_s": args.churn_s,
        "samples": len(samples), "agreed_fraction": sum(samples) / len(samples) if samples else None,
        "longest_disagreement_s": seen.longest_s, "disagreement_s_by_event": seen.disagreement_s,
        "kills": len(seen.soak.kills),
        "leader_kills": seen.soak.kill_count // 3, "crashes": seen.soak.crashes,
        "rss_mb_median": statistics.median(seen.rss_now) if seen.rss_now else None,
        "rss_growth_mb_per_hour_median": statistics.median(growth) if growth else None,
        "rss_growth_mb_per_hour_max": max(growth) if growth else None, "lives_measured": len(growth),
        "mcap_loss_s_median": statistics.median(losses) if losses else None,
        "mcap_loss_s_max": max(losses) if losses else None, "mcap_unreadable_files": unreadable,
        "safety": seen.soak.ledger.to_dict() if seen.soak.ledger is not None else None,
        "spurious_drops": len(spurious), "spurious_drops_per_hour": len(spurious) / args.seconds * 3600.0,
        "spurious_drop_list": spurious[:20],
    }


def setting(text: str) -> tuple[str, str]:
    """KEY=TOML for --setting, checked the way a member would read it."""
    import tomllib

    key, sep, value = text.partition("=")
    key, value = key.strip(), value.strip()
    try:
        tomllib.loads(f"{key} = {value}")
    except tomllib.TOMLDecodeError as error:
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY=TOML-VALUE: {error}") from None
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{text!r} is not KEY=TOML-VALUE")
    return key, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--churn-s", type=float, default=10.0, help="Seconds between a kill and a restart.")
    parser.add_argument("--loss", type=float, default=0.05)
    parser.add_argument("--tick-ms", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-commands", action="store_true", help="plain members: no `run` commands counted")
    parser.add_argument("--setting", type=setting, action="append", default=[], metavar="KEY=TOML",
                        help="A member config key and its TOML value, to compare variants (repeatable), "
                             "e.g. listen_ticks=0 or 'h={ kind = \"constant\", amplitude = 1e-3 }'.")
    args = parser.parse_args()
    result = run(args)
    print(json.dumps(result, indent=2))
    print(f"agreement {result['agreed_fraction']:.1%} of {result['samples']} samples, longest disagreement "
          f"{result['longest_disagreement_s']:.1f} s, {result['kills']} kills, crashes {len(result['crashes'])}")
    print("time without agreement after each kind of churn: " +
          ", ".join(f"{kind} {seconds:.2f} s" for kind, seconds in result["disagreement_s_by_event"].items()))
    safety = result["safety"]
    commands = "not counted" if args.no_commands else f"{safety['two_commands_s']:.2f} s"
    print(f"safety ledger: two claims {safety['two_claims_s']:.2f} s, two run commands {commands}, "
          "stable on a departed or non-minimum "
          f"leader {safety['wrong_stable_s']:.2f} s (after {safety['grace_s']:g} s unchanged), longest without "
          f"one stable leader {safety['longest_leaderless_s']:.2f} s, {safety['samples']} samples")
    how = Counter(drop["how"] for drop in result["spurious_drop_list"])
    print(f"spurious drops of live neighbours: {result['spurious_drops']} "
          f"({result['spurious_drops_per_hour']:.1f} an hour; of the first 20: "
          f"{', '.join(f'{n} {kind}' for kind, n in how.items()) or 'none'})")


if __name__ == "__main__":
    main()
