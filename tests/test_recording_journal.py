"""The journal beside a recording file (record/writer.py): what a kill -9 leaves of the chunk in progress.

Real Recorders writing real MCAP files and journals, "killed" by being dropped unclosed (what a kill -9
leaves on disk is what the process wrote: nothing of it is lost by the OS), read back by the reader.
"""

from __future__ import annotations

from pathlib import Path

from leader_elect.core.config import MemberConfig
from leader_elect.record.reader import first_log_time, read_file, recover
from leader_elect.record.writer import JOURNAL_ROUND_END, Recorder, Retention, chain_files, journal_path

HEADER = {"config": MemberConfig(3, "tcp://127.0.0.1:1").to_dict(), "seeds": [], "tick_ms": 10.0,
          "bind": "tcp://127.0.0.1:1", "process": "test"}
NEVER_MS = 1e9  # a flush that is never due within a test


def _event(recorder: Recorder, n: int) -> None:
    recorder.write("/events", {"input_seq": n, "kind": "id-changed", "data": {"old": n, "new": n + 1}})


def _seqs(path: Path) -> list[int]:
    return [e.data["input_seq"] for e in read_file(path).topic("/events")]


def test_a_member_killed_before_its_first_flush_leaves_every_round_it_journalled(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path, "m", "run", HEADER, flush_ms=NEVER_MS, retention=Retention(None, None))
    for n in range(5):
        _event(recorder, n)
        recorder.maybe_flush()  # the end of a round: its records reach the journal
    _event(recorder, 99)  # written in a round the kill cut short: lost, as the round was
    read = read_file(recorder.path)
    assert not read.complete and "6 more from its journal" in read.note, read.note  # /config and the five
    assert [e.data["input_seq"] for e in read.topic("/events")] == [0, 1, 2, 3, 4]
    assert read.topic("/config")[0].data["member"] == "m"  # the journal opens with the schemas and channels
    assert first_log_time(recorder.path) == read.entries[0].log_time
    recorder.abandon()


def test_a_round_whose_write_was_cut_short_is_left_out_whole(tmp_path: Path) -> None:
    """A full disk's short write (or a kill between pages) can end the journal after some whole records of
    a round: read, that round would lack its /sent or /tick and replay would differ where the member did not."""
    recorder = Recorder(tmp_path, "m", "run", HEADER, flush_ms=NEVER_MS, retention=Retention(None, None))
    for n in range(3):
        _event(recorder, n)
        recorder.maybe_flush()
    journal = journal_path(recorder.path)
    whole = journal.stat().st_size
    _event(recorder, 3)
    _event(recorder, 4)
    recorder.maybe_flush()
    cut_short = journal.read_bytes()[:-len(JOURNAL_ROUND_END)]  # both records whole, the round's end not
    assert len(cut_short) > whole
    journal.write_bytes(cut_short)
    assert _seqs(recorder.path) == [0, 1, 2]
    journal.write_bytes(cut_short[:whole + 30])  # cut inside the round's first record
    assert _seqs(recorder.path) == [0, 1, 2]
    recorder.abandon()


def test_a_full_disk_counts_as_lost_only_what_the_journal_does_not_hold(tmp_path: Path) -> None:
    """Rounds written to the journal reached the OS and are read back from the cut file, so when the chunk's
    flush fails (a full disk) only the round in progress is counted lost (``records_lost``), not every
    record since the last flush."""
    import errno

    from leader_elect.record.sink import RecordingSink

    recorder = Recorder(tmp_path, "m", "run", HEADER, flush_ms=NEVER_MS, retention=Retention(None, None))
    sink = RecordingSink(lambda extra: recorder, lambda line: None)
    for n in range(3):
        sink.control(b"STATUS?", {"n": n}, "ok", {})
        sink.maybe_flush()  # the end of a round: its record is in the journal
    assert recorder.unflushed == 0
    sink.control(b"STATUS?", {"n": 3}, "ok", {})
    sink.control(b"STATUS?", {"n": 4}, "ok", {})
    assert recorder.unflushed == 2

    def full(*_: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    recorder._file.flush = full  # the chunk's flush fails as a full disk does
    recorder.flush_ns = 0
    sink.maybe_flush()
    assert sink.state == "paused" and sink.records_lost == 2
    assert [e.data["request"]["n"] for e in read_file(recorder.path).topic("/control")] == [0, 1, 2]


def test_a_flush_empties_the_journal_and_every_record_is_read_once(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path, "m", "run", HEADER, flush_ms=NEVER_MS, retention=Retention(None, None))
    for n in range(3):
        _event(recorder, n)
        recorder.maybe_flush()
    journal = journal_path(recorder.path)
    before = journal.read_bytes()
    recorder.flush_ns = 0  # due: the chunk is written and the journal starts again from its head
    _event(recorder, 3)
    recorder.maybe_flush()
    assert journal.stat().st_size == 0
    recorder.flush_ns = round(NEVER_MS * 1e6)
    for n in range(4, 6):
        _event(recorder, n)
        recorder.maybe_flush()
    assert _seqs(recorder.path) == [0, 1, 2, 3, 4, 5]
    # Killed between the flush and the journal's emptying: the chunk and the journal both hold 0-2.
    after = journal.read_bytes()
    journal.write_bytes(before)
    assert _seqs(recorder.path) == [0, 1, 2, 3]
    journal.write_bytes(after + after[-40:-20])  # and a record cut by the kill at the end: left out
    assert _seqs(recorder.path) == [0, 1, 2, 3, 4, 5]
    out = tmp_path / "recovered.mcap"
    assert recover(recorder.path, out)["messages"] == len(read_file(recorder.path).entries)
    assert [e.data["input_seq"] for e in read_file(out).topic("/events")] == [0, 1, 2, 3, 4, 5]
    recorder.abandon()


def test_a_finished_file_has_no_journal_and_a_simulation_keeps_none(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path, "m", "run", HEADER, flush_ms=NEVER_MS, retention=Retention(None, None))
    _event(recorder, 0)
    recorder.maybe_flush()
    assert journal_path(recorder.path).exists()
    recorder.close()
    assert not journal_path(recorder.path).exists() and read_file(recorder.path).complete
    assert _seqs(recorder.path) == [0]
    simulated = Recorder(tmp_path / "sim", "m", "run", HEADER, clock_ns=lambda: 5, retention=Retention(None, None))
    _event(simulated, 0)
    simulated.maybe_flush()
    assert not journal_path(simulated.path).exists()
    simulated.close()


def test_rotation_and_retention_take_a_file_s_journal_with_it(tmp_path: Path) -> None:
    cut = Recorder(tmp_path, "m", "run", HEADER, flush_ms=NEVER_MS, retention=Retention(None, None))
    _event(cut, 0)
    cut.maybe_flush()
    cut.abandon()  # a cut file and its journal, then a restart that keeps one file: both go
    assert journal_path(cut.path).exists()
    restarted = Recorder(tmp_path, "m", "run", HEADER, flush_ms=0, rotate_chunks=1, retention=Retention(1, None))
    for n in range(3):
        _event(restarted, n)
        restarted.maybe_flush()  # every flush rotates: each finished file's journal is removed with it
    assert not journal_path(cut.path).exists() and not cut.path.exists()
    assert [p for p in tmp_path.iterdir() if p.name.endswith(".tail")] == [journal_path(restarted.path)]
    assert chain_files(tmp_path, "m") == [restarted.path]
    restarted.close()


def test_a_file_killed_before_its_first_flush_still_says_which_election_it_records(tmp_path: Path) -> None:
    """A named election's file cut before its first chunk holds nothing but its journal; its /config (which
    election) is read from the journal's first round also when only the first chunk is asked for, as a run's
    files are sorted by election (reader.chain_election; a member killed within a second of its start)."""
    from leader_elect.record.reader import chain_election

    recorder = Recorder(tmp_path, "m.backups", "run", {**HEADER, "election": "backups"}, flush_ms=NEVER_MS,
                        retention=Retention(None, None))
    for n in range(3):
        _event(recorder, n)
        recorder.maybe_flush()
    assert recorder.path.stat().st_size == 0  # nothing but the journal
    assert chain_election([recorder.path]) == "backups"
    window = read_file(recorder.path, between=(0, 0))
    assert window.topic("/config")[0].data["election"] == "backups"
    recorder.abandon()
