"""record/mcap_file.py writes, from the message records the recorder packs, the bytes the mcap library's
Writer writes for the same messages and flushes (the options the recorder used with it), and the
library's own reader reads them back."""

from __future__ import annotations

import io
import json

from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from leader_elect.record.mcap_file import McapFile
from leader_elect.record.records import SCHEMAS
from leader_elect.record.writer import CHUNK_BYTES, MESSAGE_RECORD, PROFILE

TOPICS = list(SCHEMAS)


def script(flush_every: int, count: int) -> list[tuple[int, int, int, int, bytes] | None]:
    """(channel, sequence, log time, publish time, data) per message, None for a flush; log times that
    sometimes go back (a caller's own clock), and one record larger than a chunk."""
    steps: list[tuple[int, int, int, int, bytes] | None] = []
    sequences = dict.fromkeys(range(1, len(TOPICS) + 1), 0)
    for i in range(count):
        channel = 1 + (i * 7) % len(TOPICS)
        sequences[channel] += 1
        log = 1_000_000 + i * 997 - (5_000 if i % 13 == 0 else 0)
        size = CHUNK_BYTES + 10 if i == count // 2 else 20 + (i * 31) % 400
        data = json.dumps({"i": i, "pad": "x" * size}).encode()
        steps.append((channel, sequences[channel], log, log - i, data))
        if i % flush_every == flush_every - 1:
            steps.append(None)
    return steps


def with_the_library(steps) -> bytes:  # noqa: ANN001
    out = io.BytesIO()
    writer = Writer(out, compression=CompressionType.ZSTD, chunk_size=CHUNK_BYTES, index_types=IndexType.CHUNK)
    writer.start(profile=PROFILE, library="leader_elect")
    for topic, schema in SCHEMAS.items():
        schema_id = writer.register_schema(schema["title"], "jsonschema", json.dumps(schema).encode())
        writer.register_channel(topic, "json", schema_id)
    for step in steps:
        if step is None:
            writer.flush()
        else:
            channel, sequence, log, publish, data = step
            writer.add_message(channel, log_time=log, data=data, publish_time=publish, sequence=sequence)
    writer.finish()
    return out.getvalue()


def with_mcap_file(steps) -> bytes:  # noqa: ANN001
    out = io.BytesIO()
    file = McapFile(out, PROFILE, "leader_elect", CHUNK_BYTES)
    for number, (topic, schema) in enumerate(SCHEMAS.items(), start=1):
        file.register(number, schema["title"], json.dumps(schema).encode(), number, topic)
    for step in steps:
        if step is None:
            file.flush()
        else:
            channel, sequence, log, publish, data = step
            file.add(MESSAGE_RECORD.pack(Opcode.MESSAGE, 22 + len(data), channel, sequence, log, publish) + data,
                     channel, log)
    file.finish()
    return out.getvalue()


def test_the_file_is_the_librarys_byte_for_byte_and_reads_back_in_its_reader() -> None:
    for flush_every, count in ((1, 5), (10, 200), (1000, 300)):
        steps = script(flush_every, count)
        ours = with_mcap_file(steps)
        assert ours == with_the_library(steps), (flush_every, count)
        reader = make_reader(io.BytesIO(ours))
        read = [(channel.id, message.sequence, message.log_time, message.publish_time, message.data)
                for _, channel, message in reader.iter_messages(log_time_order=False)]
        assert read == [step for step in steps if step is not None]
        assert reader.get_summary().statistics.message_count == count


def test_a_file_of_no_messages_is_the_librarys_too() -> None:
    assert with_mcap_file([]) == with_the_library([])
    assert with_mcap_file([None]) == with_the_library([None])
