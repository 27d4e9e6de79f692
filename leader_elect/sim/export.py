"""``simulate --mcap``: an array simulation's trajectory as MCAP /tick records, which ``analyze`` reads as
it reads a real run's (one file, every member's records in it, named by ``member``)."""

from __future__ import annotations

import json
import math
from collections import deque
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer

from ..core import defaults
from ..core.news import steady_candidate
from ..core.outputs import NO_LEADER, STABLE, Readout, TickRecord
from ..record.records import SCHEMAS, tick_record
from ..record.writer import PROFILE


def write_trajectory(trajectory: Any, scenario: Any, path: Path, tick_ms: float = defaults.TICK_MS) -> int:
    """simulate --mcap: one file, /tick records per member and iteration (t -> t * tick_ms)."""
    specs = {m.name: m for m in scenario.all_members()}
    # Each member's readout by the daemons' rule (a steady window of the default length), so that
    # `analyze` reads a simulated run as it reads a real one.
    windows: dict[str, deque] = {name: deque(maxlen=defaults.WINDOW) for name in trajectory.names}
    count = 0
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library="leader_elect simulate")
        schema = SCHEMAS["/tick"]
        channel = writer.register_channel("/tick", "json", writer.register_schema(
            schema["title"], "jsonschema", json.dumps(schema).encode()))
        for t in range(trajectory.horizon):
            for i, name in enumerate(trajectory.names):
                x = trajectory.x[t, i]
                if math.isnan(x):
                    windows[name].clear()  # absent: its readout starts again when it returns
                    continue
                spec = specs[name]
                previous = trajectory.x[t - 1, i] if t else x
                if math.isnan(previous):
                    previous = x
                # h in force at iteration t (applied to x^t); adaptive designs read x^t and x^(t-1).
                h = spec.h.h(t, float(x), float(previous))
                window = windows[name]
                window.append((float(x), defaults.candidate(x), h))
                leader = steady_candidate(window) if len(window) == window.maxlen else None
                law = TickRecord(t, float(previous), float(x), float(trajectory.M[t, i]), spec.mu,
                                 spec.k if spec.k is not None else -1.0, h, ())
                readout = NO_LEADER if leader is None else Readout(leader, STABLE, False)
                record = {"member": name, **tick_record(t, law, readout)}
                del record["input_seq"]  # no inputs: an array simulation
                stamp = int(t * tick_ms * 1e6)
                writer.add_message(channel, stamp, json.dumps(record, separators=(",", ":")).encode(), stamp, count)
                count += 1
        writer.finish()
    return count
