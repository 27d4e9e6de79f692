"""An MCAP file written record by record from bytes the recorder already built: the hot path of recording.

The mcap library's ``Writer`` builds a ``Message`` object, field by field through its record builder, for
each record (about 13 µs, most of a record's cost; benchmarks/round_cost.py). The recorder already
packs every message record for its journal (writer.MESSAGE_RECORD), so here those bytes go into the
chunk as they are, and this module writes the rest of the file as the library's Writer does with the
options the recorder used (zstd chunks of at most ``chunk_size`` bytes, the schemas and channels in the
first chunk, chunk indexes, statistics, the schemas and channels repeated in the summary, summary
offsets, summary CRC): the same bytes, record for record (tests/test_mcap_file.py compares them).
"""

from __future__ import annotations

import struct
import zlib
from typing import BinaryIO

MAGIC = struct.pack("<8B", 137, 77, 67, 65, 80, 48, 13, 10)


class McapFile:
    """One MCAP file on ``stream``: ``add`` message records (whole: head and data), ``flush`` closes the
    chunk in progress, ``finish`` writes the summary and the footer (it does not close ``stream``)."""

    def __init__(self, stream: BinaryIO, profile: str, library: str, chunk_size: int) -> None:
        # Imported here, as the recorder does: a member run --no-record needs neither.
        from mcap.data_stream import RecordBuilder
        from mcap.records import Header

        self._stream = stream
        self._chunk_size = chunk_size
        self._builder = RecordBuilder()
        self._chunk = bytearray()  # the records of the chunk in progress
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._schemas: list[bytes] = []  # their records, for the summary
        self._channels: list[bytes] = []
        self._chunk_indexes: list = []  # the file's times and message count are its chunks'
        self._counts: dict[int, int] = {}  # messages per channel
        stream.write(MAGIC)
        Header(profile, library).write(self._builder)
        stream.write(self._builder.end())

    def register(self, schema_id: int, schema_name: str, schema: bytes, channel_id: int, topic: str) -> bytes:
        """A JSON schema and its JSON channel, in the chunk in progress as the library's Writer puts them;
        their records, which the journal also opens with."""
        from mcap.records import Channel, Schema

        Schema(id=schema_id, name=schema_name, encoding="jsonschema", data=schema).write(self._builder)
        self._schemas.append(self._builder.end())
        Channel(id=channel_id, topic=topic, message_encoding="json", schema_id=schema_id,
                metadata={}).write(self._builder)
        self._channels.append(self._builder.end())
        records = self._schemas[-1] + self._channels[-1]
        self._chunk += records
        return records

    def add(self, record: bytes, channel: int, log_time: int) -> None:
        """One whole message record of ``channel`` logged at ``log_time``."""
        if self._chunk_messages == 0:
            self._chunk_start = self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        elif log_time > self._chunk_end:
            self._chunk_end = log_time
        self._chunk_messages += 1
        self._counts[channel] = self._counts.get(channel, 0) + 1
        self._chunk += record
        if len(self._chunk) > self._chunk_size:
            self._finish_chunk()

    def _finish_chunk(self) -> None:
        """The chunk in progress, compressed, and its index; a chunk without messages is not written."""
        if self._chunk_messages == 0:
            return
        import zstandard
        from mcap.records import Chunk, ChunkIndex

        data = bytes(self._chunk)
        compressed = zstandard.compress(data)
        start = self._stream.tell()
        Chunk(compression="zstd", data=compressed, message_start_time=self._chunk_start,
              message_end_time=self._chunk_end, uncompressed_crc=zlib.crc32(data),
              uncompressed_size=len(data)).write(self._builder)
        record = self._builder.end()
        self._stream.write(record)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end, chunk_start_offset=start,
            chunk_length=len(record), message_index_offsets={}, message_index_length=0, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))
        self._chunk.clear()
        self._chunk_messages = 0

    def flush(self) -> None:
        self._finish_chunk()
        self._stream.flush()

    def finish(self) -> None:
        """The last chunk, the data's end, the summary (schemas, channels, statistics, chunk indexes, the
        offsets of those groups) and the footer, as the library's Writer ends a file."""
        from mcap.opcode import Opcode
        from mcap.records import DataEnd, Footer, Statistics, SummaryOffset

        self._finish_chunk()
        builder = self._builder
        DataEnd(0).write(builder)
        self._stream.write(builder.end())
        summary_start = self._stream.tell()
        groups: list[tuple[int, bytes]] = [(Opcode.SCHEMA, b"".join(self._schemas)),
                                           (Opcode.CHANNEL, b"".join(self._channels))]
        chunks = self._chunk_indexes
        Statistics(attachment_count=0, channel_count=len(self._channels), channel_message_counts=self._counts,
                   chunk_count=len(chunks), message_count=sum(self._counts.values()), metadata_count=0,
                   message_start_time=min((c.message_start_time for c in chunks), default=0),
                   message_end_time=max((c.message_end_time for c in chunks), default=0),
                   schema_count=len(self._schemas)).write(builder)
        groups.append((Opcode.STATISTICS, builder.end()))
        for index in self._chunk_indexes:
            index.write(builder)
        groups.append((Opcode.CHUNK_INDEX, builder.end()))
        summary = bytearray()
        for opcode, group in groups:
            SummaryOffset(group_opcode=opcode, group_start=summary_start + len(summary),
                          group_length=len(group)).write(builder)
            summary += group
        offsets_start = summary_start + len(summary)
        summary += builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, offsets_start), crc)
        self._stream.write(summary)
        Footer(summary_start=summary_start, summary_offset_start=offsets_start, summary_crc=crc).write(builder)
        self._stream.write(builder.end())
        self._stream.write(MAGIC)

