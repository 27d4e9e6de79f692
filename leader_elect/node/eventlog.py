"""The daemon's log on stderr: one line per event, as text for people or JSON for machines.

``--log-format json`` writes one JSON object per line with fixed keys (``ts`` in UTC
ISO 8601, ``level``, ``member``, ``event``, ``msg``) plus the event's own fields, so a
log shipper can index leader changes and rejects without parsing prose.
"""

from __future__ import annotations

import datetime
import json
import sys
import time
from typing import Any, TextIO

FORMATS = ("text", "json")


class EventLog:
    def __init__(self, member_id: int, log_format: str = "text", quiet: bool = False,
                 stream: TextIO | None = None) -> None:
        if log_format not in FORMATS:
            raise ValueError(f"log format {log_format!r} is not one of {', '.join(FORMATS)}")
        self.member_id = member_id
        self.format = log_format
        self.quiet = quiet
        self.stream = stream or sys.stderr

    def write(self, text: str, event: str = "log", level: str = "info", **fields: Any) -> None:
        if self.quiet:
            return
        if self.format == "json":
            now = datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")
            record = {"ts": now, "level": level, "member": self.member_id, "event": event, "msg": text, **fields}
            line = json.dumps(record, default=str)
        else:
            warning = "WARNING: " if level == "warning" else ""
            line = f"{time.strftime('%H:%M:%S')} member {self.member_id}: {warning}{text}"
        self.stream.write(line + "\n")
        self.stream.flush()
