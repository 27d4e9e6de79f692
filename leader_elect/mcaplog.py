"""Reading our MCAP recordings, also truncated ones, and recovering them.

The summary-based mcap reader fails on a file that was cut (a member killed with -9);
here we stream the records from the start and keep every complete chunk, and we say
what was cut. ``recover`` rewrites such a file as a valid indexed MCAP.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from .recording import PROFILE


@dataclass(frozen=True)
class Entry:
    topic: str
    log_time: int
    publish_time: int
    sequence: int
    data: dict[str, Any]


@dataclass
class FileRead:
    path: Path
    entries: list[Entry] = field(default_factory=list)
    complete: bool = False
    note: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)

    def topic(self, name: str) -> list[Entry]:
        return [e for e in self.entries if e.topic == name]


def read_file(path: str | Path) -> FileRead:
    """Stream every complete record; never trusts (or needs) the summary section."""
    result = FileRead(Path(path))
    size = result.path.stat().st_size
    with open(path, "rb") as handle:
        try:
            for record in StreamReader(handle, record_size_limit=256 * 2**20).records:
                if isinstance(record, Schema):
                    result.schemas[record.id] = record
                elif isinstance(record, Channel):
                    result.channels[record.id] = record
                elif isinstance(record, Message):
                    channel = result.channels.get(record.channel_id)
                    if channel is None:
                        continue
                    result.entries.append(Entry(channel.topic, record.log_time, record.publish_time,
                                                record.sequence, json.loads(record.data)))
                elif isinstance(record, DataEnd):
                    result.complete = True
                elif isinstance(record, Footer):
                    break
        except (McapError, struct.error, EOFError, zlib.error, ValueError, OSError) as error:
            result.complete = False
            result.note = (f"cut at byte {handle.tell()} of {size} ({type(error).__name__}): kept "
                           f"{len(result.entries)} messages from the complete chunks")
    if not result.complete and not result.note:
        result.note = f"no end of data section: kept {len(result.entries)} messages"
    return result


def member_files(path: str | Path) -> dict[str, list[Path]]:
    """A run folder or one file -> {member: its file chain in order}."""
    target = Path(path)
    files = [target] if target.is_file() else sorted(target.glob("*.mcap"))
    chains: dict[str, list[Path]] = {}
    for file in files:
        parts = file.name.rsplit(".", 2)
        member = parts[0] if len(parts) == 3 and parts[1].isdigit() else file.stem
        chains.setdefault(member, []).append(file)
    for chain in chains.values():
        chain.sort()
    return chains


def iter_chain(files: list[Path]) -> Iterator[FileRead]:
    for file in files:
        yield read_file(file)


def recover(path: str | Path, out: str | Path) -> dict[str, Any]:
    """Rewrite the readable part of ``path`` as a valid, indexed MCAP at ``out``."""
    read = read_file(path)
    with open(out, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library="leader_elect recover")
        schema_ids = {old: writer.register_schema(s.name, s.encoding, s.data) for old, s in read.schemas.items()}
        channel_ids = {}
        for channel in read.channels.values():
            channel_ids[channel.topic] = writer.register_channel(channel.topic, channel.message_encoding,
                                                                 schema_ids.get(channel.schema_id, 0),
                                                                 dict(channel.metadata))
        for entry in read.entries:
            writer.add_message(channel_ids[entry.topic], entry.log_time,
                               json.dumps(entry.data, separators=(",", ":")).encode(), entry.publish_time,
                               entry.sequence)
        writer.finish()
    return {"source": str(path), "out": str(out), "messages": len(read.entries), "source_complete": read.complete,
            "note": read.note or "the source was complete"}
