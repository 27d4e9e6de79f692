"""`cluster` and `demo`: a local cluster of real member processes from a spec."""

from __future__ import annotations

from pathlib import Path

from .common import emit, fail, load_spec, say

DEMO_SPEC = "demo"  # leader_elect/shipped/demo.toml


def cluster(spec: str, log_dir: Path, as_json: bool) -> None:
    """Start one real member process per member of SPEC, apply its events, print the leader timeline."""
    from ..ops.cluster import ClusterError, default_run_dir, print_summary, run_cluster

    parsed = load_spec(spec)
    echo = (lambda line: say(line, err=True)) if as_json else say
    try:
        summary = run_cluster(parsed, default_run_dir(parsed.name, log_dir), echo)
    except ClusterError as error:
        fail(str(error), 1)
    except KeyboardInterrupt:
        say("interrupted: every member process was stopped", err=True)
        raise SystemExit(130) from None
    if not emit(summary, as_json, indent=2):
        print_summary(summary, echo)
    raise SystemExit(0 if summary["ok"] else 1)


def demo(log_dir: Path, as_json: bool) -> None:
    """Run the shipped demo spec (leader_elect/shipped/demo.toml): 8 real members, a crash, a join, an ID
    change, a leave."""
    cluster(DEMO_SPEC, log_dir, as_json)
