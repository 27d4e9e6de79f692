"""Reading our MCAP recordings, also truncated ones, and recovering them.

The summary-based mcap reader fails on a file that was cut (a member killed with -9);
here we stream the records from the start and keep every complete chunk, and we say
what was cut. ``recover`` rewrites such a file as a valid indexed MCAP.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import msgspec
import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from ..core.protocol import DEFAULT_ELECTION
from .writer import JOURNAL_ROUND_END, MESSAGE_RECORD, PROFILE, RECORD_HEAD, journal_path

#: How the recorder writes a received message's input: counting these in an /input record counts
#: its received messages without decoding it (inside a JSON string the quotes would be escaped).
RECEIVE_MARK = b'"kind":"receive"'


class Entry(NamedTuple):
    """One recorded message, decoded (a named tuple: reading makes one per record, and a frozen
    dataclass took 2.5 times as long to make)."""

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
    channel_counts: dict[int, int] = field(default_factory=dict)
    receives: int = 0
    last_log_time: int | None = None  # of any message kept, decoded or not (chunk end times)

    @property
    def counts(self) -> Counter[str]:
        """Messages per topic, decoded or not."""
        totals: Counter[str] = Counter()
        for channel_id, count in self.channel_counts.items():
            totals[self.channels[channel_id].topic] += count
        return totals

    def topic(self, name: str) -> list[Entry]:
        return [e for e in self.entries if e.topic == name]


def read_file(path: str | Path, topics: set[str] | None = None,
              between: tuple[int, int] | None = None) -> FileRead:
    """Stream every complete record; never trusts (or needs) the summary section.

    ``topics``: decode only these (the rest are only counted, which is what makes a long
    run quick to analyse); None decodes everything. ``between``: (first, last) log time in ns:
    chunks entirely outside are skipped without being decompressed (the first chunk is always
    read: it holds the file's /config).
    """
    result = FileRead(Path(path))
    size = result.path.stat().st_size
    first_chunk = True
    chunks_end = -1  # the last log time of every chunk, read or skipped
    with open(path, "rb") as handle:
        try:
            for record in StreamReader(handle, emit_chunks=True, record_size_limit=256 * 2**20).records:
                if isinstance(record, Chunk):
                    chunks_end = max(chunks_end, record.message_end_time)
                    outside = between is not None and (record.message_end_time < between[0] or
                                                       record.message_start_time > between[1])
                    if outside and not first_chunk:
                        continue
                    first_chunk = False
                    _scan_chunk(_decompress(record), result, topics)
                    result.last_log_time = max(result.last_log_time or 0, record.message_end_time)
                elif isinstance(record, Schema):
                    result.schemas[record.id] = record
                elif isinstance(record, Channel):
                    result.channels[record.id] = record
                elif isinstance(record, Message):
                    _add_message(result, topics, record.channel_id, record.sequence, record.log_time,
                                 record.publish_time, record.data)
                elif isinstance(record, DataEnd):
                    result.complete = True
                elif isinstance(record, Footer):
                    break
        except (McapError, struct.error, EOFError, zlib.error, ValueError, OSError, zstandard.ZstdError) as error:
            result.complete = False
            result.note = (f"cut at byte {handle.tell()} of {size} ({type(error).__name__}): kept "
                           f"{len(result.entries)} messages from the complete chunks")
    if not result.complete and not result.note:
        result.note = f"no end of data section: kept {len(result.entries)} messages"
    if not result.complete:
        _read_journal(result, topics, between, chunks_end)
    return result


def _read_journal(result: FileRead, topics: set[str] | None, between: tuple[int, int] | None,
                  chunks_end: int) -> None:
    """The records of a cut file's journal (writer.py) that its chunks do not hold: those of its whole rounds
    logged after the last chunk (a kill between a flush and the journal's emptying leaves both). Of a file
    killed before its first chunk, the journal's first round is its first chunk: it is kept whatever
    ``between`` says, as a first chunk is, for the /config it holds (which election the file records)."""
    try:
        data = journal_path(result.path).read_bytes()
    except FileNotFoundError:
        return
    kept, position, end, messages, last = bytearray(), 0, len(data), 0, 0
    round_records, round_messages, round_last = bytearray(), 0, 0
    first_round = chunks_end < 0  # no chunk was written: this round holds the /config
    while position + 9 <= end:
        opcode, length = RECORD_HEAD.unpack_from(data, position)
        if position + 9 + length > end:
            break  # a record cut by the kill
        record = data[position:position + 9 + length]
        position += 9 + length
        if record == JOURNAL_ROUND_END:  # the round is whole: keep it
            kept += round_records
            messages, last = messages + round_messages, max(last, round_last)
            round_records, round_messages, first_round = bytearray(), 0, False
            continue
        if opcode == Opcode.MESSAGE:
            log_time = MESSAGE_RECORD.unpack_from(record)[4]
            if log_time <= chunks_end or (between is not None and not first_round and
                                          not between[0] <= log_time <= between[1]):
                continue
            round_messages, round_last = round_messages + 1, max(round_last, log_time)
        round_records += record
    _scan_chunk(bytes(kept), result, topics)  # a round without its end was cut short: left out whole
    if messages:
        result.last_log_time = max(result.last_log_time or 0, last)
    result.note += f"; {messages} more from its journal ({journal_path(result.path).name})"


def first_log_time(path: str | Path) -> int | None:
    """The log time of a file's first message, from its first chunk's header (nothing decompressed)."""
    with open(path, "rb") as handle:
        try:
            for record in StreamReader(handle, emit_chunks=True, record_size_limit=256 * 2**20).records:
                if isinstance(record, Chunk | Message):
                    return record.message_start_time if isinstance(record, Chunk) else record.log_time
        except (McapError, struct.error, EOFError, ValueError, OSError):
            pass
    journal = FileRead(Path(path))  # killed before its first chunk: its journal knows
    _read_journal(journal, None, None, -1)
    return min((e.log_time for e in journal.entries), default=None)


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    if chunk.compression == "":
        return bytes(chunk.data)
    raise ValueError(f"unsupported chunk compression {chunk.compression!r}")


_MESSAGE_HEAD = struct.Struct("<HIQQ")


def _scan_chunk(data: bytes, result: FileRead, topics: set[str] | None) -> None:
    """Walk the records of a chunk by hand: a message of a topic we skip costs a header read.

    Record layout (MCAP spec): opcode u8, length u64, then the body. Message: channel id
    u16, sequence u32, log time u64, publish time u64, data. Channel: id u16, schema id u16,
    topic (u32 length + bytes), ... Schema: id u16, name, encoding, data (length-prefixed).
    """
    position, end = 0, len(data)
    counts = result.channel_counts
    heads: list[tuple[int, int, int, int]] = []  # channel, sequence, log time, publish time
    bodies: list[bytes] = []
    wanted = _wanted(result, topics)
    input_id = next((i for i, c in result.channels.items() if c.topic == "/input"), None)
    while position + 9 <= end:
        opcode, length = RECORD_HEAD.unpack_from(data, position)
        body = position + 9
        position = body + length
        if position > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == Opcode.MESSAGE:
            channel_id = data[body] | data[body + 1] << 8
            counts[channel_id] = counts.get(channel_id, 0) + 1
            if channel_id == input_id:
                result.receives += data.count(RECEIVE_MARK, body + 22, position)
            if channel_id in wanted:
                heads.append((channel_id, *_MESSAGE_HEAD.unpack_from(data, body)[1:]))
                bodies.append(data[body + 22:position])
        elif opcode == Opcode.CHANNEL:
            channel_id, schema_id, size = struct.unpack_from("<HHI", data, body)
            topic = data[body + 8:body + 8 + size].decode()
            result.channels[channel_id] = Channel(id=channel_id, schema_id=schema_id, topic=topic,
                                                  message_encoding="json", metadata={})
            wanted = _wanted(result, topics)
            input_id = next((i for i, c in result.channels.items() if c.topic == "/input"), None)
        elif opcode == Opcode.SCHEMA:
            schema_id, size = struct.unpack_from("<HI", data, body)
            name = data[body + 6:body + 6 + size].decode()
            at = body + 6 + size
            (encoding_size,) = struct.unpack_from("<I", data, at)
            encoding = data[at + 4:at + 4 + encoding_size].decode()
            at += 4 + encoding_size
            (data_size,) = struct.unpack_from("<I", data, at)
            result.schemas[schema_id] = Schema(id=schema_id, name=name, encoding=encoding,
                                               data=data[at + 4:at + 4 + data_size])
    if bodies:  # one JSON document per chunk: a parse per message cost more than the parsing itself
        records = decode_json(b"[" + b",".join(bodies) + b"]")
        topics_by_id = {i: c.topic for i, c in result.channels.items()}
        result.entries.extend(Entry(topics_by_id[channel_id], log_time, publish_time, sequence, record)
                              for (channel_id, sequence, log_time, publish_time), record
                              in zip(heads, records, strict=True))


def decode_json(document: bytes) -> Any:
    """A recorded JSON document -> its value, read by msgspec: twice as fast as the stdlib on our
    records (parsing was a third of a replay), with the same values (both parse a number to the
    nearest double, and an integer of any size exactly: tests/test_reader_json.py). What msgspec
    refuses and the stdlib reads (NaN, infinities, lone surrogates) is read by the stdlib, as before."""
    try:
        return _JSON_DECODER.decode(document)
    except msgspec.DecodeError:
        return json.loads(document)


_JSON_DECODER = msgspec.json.Decoder()


def _wanted(result: FileRead, topics: set[str] | None) -> set[int]:
    return {i for i, c in result.channels.items() if topics is None or c.topic in topics}


def _add_message(result: FileRead, topics: set[str] | None, channel_id: int, sequence: int, log_time: int,
                 publish_time: int, data: bytes) -> None:
    """A message outside a chunk (unchunked files): the same bookkeeping as in _scan_chunk."""
    channel = result.channels.get(channel_id)
    if channel is None:
        return
    result.channel_counts[channel_id] = result.channel_counts.get(channel_id, 0) + 1
    result.last_log_time = max(result.last_log_time or 0, log_time)
    if channel.topic == "/input":
        result.receives += data.count(RECEIVE_MARK)
    if topics is None or channel.topic in topics:
        result.entries.append(Entry(channel.topic, log_time, publish_time, sequence, decode_json(data)))


def numbered_inputs(records: Iterable[dict[str, Any]]) -> Iterator[tuple[int, dict[str, Any]]]:
    """Every input of these /input records with its ``seq``: a batch holds several, numbered on from
    the batch's ``seq``; a recording made before batching holds one per record, with its own. The
    inputs themselves, not copies (replay reads every one of them)."""
    for record in records:
        if "inputs" not in record:
            yield record["seq"], record
        else:
            yield from enumerate(record["inputs"], record["seq"])


def inputs(record: dict[str, Any]) -> list[dict[str, Any]]:
    """The inputs of one /input record, each a copy with its ``seq`` (``numbered_inputs``)."""
    if "inputs" not in record:
        return [record]
    return [{"seq": seq, **item} for seq, item in numbered_inputs([record])]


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


def chain_election(files: list[Path]) -> str:
    """The election a member's chain records: its first file's /config says (from the first chunk only)."""
    configs = read_file(files[0], topics={"/config"}, between=(0, 0)).topic("/config")
    return configs[0].data.get("election", DEFAULT_ELECTION) if configs else DEFAULT_ELECTION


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
