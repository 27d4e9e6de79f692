"""Replay: rebuild each member from its recorded configuration, feed it the recorded
inputs in their recorded order, and compare every recomputed output with the record.

A member's recording is split into processes (a restart writes a new ``/config`` with a
new ``process`` id; a rotation continues the same process). For every input the replayed
Member must produce the same tick record (bit-exact floats) and the same sent messages.
The first difference is reported with its tick. An input whose outputs were cut off by a
kill -9 (the tail after the last flush) is not counted as a difference.
"""

from __future__ import annotations

import gc
import os
from collections import defaultdict
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.config import MemberConfig
from ..core.driver import Driver
from ..core.inputs import read_input
from ..core.member import Member
from ..core.outputs import Step, TickRecord
from ..core.protocol import Message
from .reader import Entry, member_files, numbered_inputs, read_file
from .records import TICK_FIELDS, recorded_body, recorded_event, recorded_readout, recorded_tick, sent_records


@dataclass
class MemberReplay:
    member: str
    processes: int = 0
    ticks: int = 0
    inputs: int = 0
    messages_compared: int = 0
    difference: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"member": self.member, "processes": self.processes, "ticks_replayed": self.ticks,
                "inputs": self.inputs, "messages_compared": self.messages_compared,
                "match": self.difference is None, "first_difference": self.difference, "notes": self.notes}


def _starts_a_segment(current: dict[str, Any] | None, config: dict[str, Any]) -> bool:
    """A /config begins a new segment of a member's recording unless it continues the current
    process (a rotation); a file that resumed recording after a write error (its /config has
    ``records_lost``) starts one of its own."""
    return current is None or current.get("process") != config.get("process") or bool(config.get("records_lost"))


def _resumes_after_a_hole(previous: dict[str, Any] | None, header: dict[str, Any]) -> bool:
    """A segment that a process began after records were lost: its state there is not in the recording
    (also when nothing of that process before the hole reached the disk at all)."""
    if not header.get("records_lost"):
        return False
    return previous is None or previous.get("process") == header.get("process")


def replay_member(member: str, files: list[Path]) -> MemberReplay:
    """Replay one member's chain, with the cyclic garbage collector paused: reading and replaying make
    millions of short-lived objects, none in a cycle, and its passes over the chain's records cost a
    tenth of the replay (measured)."""
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _replay_member(member, files)
    finally:
        if collecting:
            gc.enable()


def _replay_member(member: str, files: list[Path]) -> MemberReplay:
    """One file at a time, so that memory holds one file's records, not the chain's (an hour of a
    member took 90 times its size on disk): a file holds the outputs of the inputs it holds, since
    the batch of inputs is written before a file is rotated."""
    report = MemberReplay(member)
    # Whether any file was cut decides how a process's last inputs are judged: found first, cheaply
    # (chunks are skipped, not decompressed).
    cut = not all(read_file(file, topics={"/config"}, between=(0, 0)).complete for file in files)
    file_notes: list[str] = []
    header: dict[str, Any] | None = None  # of the current segment
    process: _ProcessReplay | None = None  # None: a segment not replayed (after a hole)
    going = True
    for file in files:
        read = read_file(file)
        if not read.complete:
            file_notes.append(f"{file.name}: {read.note}")
        if not going:
            continue  # a difference was found: the rest is read only for its notes
        piece: list[Entry] = []
        for entry in read.entries:
            if entry.topic != "/config":
                if header is not None:
                    piece.append(entry)
                continue
            if not _starts_a_segment(header, entry.data):
                continue
            if process is not None:
                going = process.feed(piece) and process.finish(cut or _resumes_after_a_hole(header, entry.data))
            piece, previous, header = [], header, entry.data
            process = None
            if not going:
                break
            if _resumes_after_a_hole(previous, header):
                report.notes.append(f"recording resumed after {header['records_lost']} records could not be "
                                    "written (a full disk?): the rest of that process is not replayed")
            else:
                report.processes += 1
                process = _ProcessReplay(report, header)
        if going and process is not None:
            going = process.feed(piece)
    if going and process is not None:
        process.finish(cut)
    report.notes[:0] = file_notes
    return report


@dataclass
class _Recorded:
    """What a process recorded as the outputs of its inputs, by input ``seq``."""

    ticks: dict[int, dict[str, Any]] = field(default_factory=dict)
    sends: dict[int, list[dict[str, Any]]] = field(default_factory=lambda: defaultdict(list))
    #: None: events not compared (``_ProcessReplay.compare_events``).
    events: dict[int, list[tuple[str, Any]]] | None = None

    def last_seq(self) -> int:
        return max([*self.ticks, *self.sends, *(self.events or ()), 0])


class _ProcessReplay:
    """One process of a member, replayed file by file: its state machine, the outputs recorded so far,
    and the inputs held back because no output recorded yet comes after them (``finish`` judges
    those: outputs cut off by a kill -9, or inputs to replay)."""

    def __init__(self, report: MemberReplay, header: dict[str, Any]) -> None:
        self.report = report
        self.member = Member(MemberConfig.from_dict(header["config"]), tuple(header["seeds"]))
        self.driver = Driver(self.member)  # the daemon's way in, without a recording
        self.legacy = self.member.config.rules < 3
        #: Events are compared from rules 3 on: members of rules 1 and 2 were recorded before a
        #: neighbour's expiry was reported as an event (tests/data/rules1-run).
        self.compare_events = self.member.config.rules >= 3
        self.last_output = 0  # the latest input seq that any output recorded so far names
        self.held: list[tuple[int, dict[str, Any], _Recorded]] = []

    def feed(self, body: list[Entry]) -> bool:
        """The records of one file; False at the first difference (``report.difference``)."""
        recorded = _Recorded(events=defaultdict(list) if self.compare_events else None)
        batches: list[dict[str, Any]] = []
        for entry in body:
            topic, data = entry.topic, entry.data
            if topic == "/input":
                batches.append(data)
            elif topic == "/tick":
                recorded.ticks[data["input_seq"]] = data
            elif topic == "/sent":
                recorded.sends[data["input_seq"]].append(data)
            elif topic == "/events" and recorded.events is not None:
                if "input_seq" in data:
                    recorded.events[data["input_seq"]].append(recorded_event(data))
                else:  # the oldest recordings' events name no input: not compared
                    recorded.events = None
                    self.compare_events = False
        self.last_output = max(self.last_output, recorded.last_seq())
        held, self.held = self.held, []
        for seq, record, its_recorded in held:
            if seq > self.last_output:
                self.held.append((seq, record, its_recorded))
            elif not self._replay(seq, record, its_recorded):
                return False
        for seq, record in numbered_inputs(batches):
            if self.held or seq > self.last_output:
                self.held.append((seq, record, recorded))
            elif not self._replay(seq, record, recorded):
                return False
        return True

    def finish(self, allow_cut_tail: bool) -> bool:
        """The end of the process: the inputs after its last recorded output were cut off with their
        outputs (``allow_cut_tail``: a file of the chain was cut, or recording stopped at a hole), or
        else are replayed, and must have had none."""
        if self.held and allow_cut_tail:
            self.report.notes.append(f"stopped at input {self.held[0][0]}: its outputs were after the last flush")
            return True
        held, self.held = self.held, []
        return all(self._replay(seq, record, recorded) for seq, record, recorded in held)

    def _replay(self, seq: int, record: dict[str, Any], recorded: _Recorded) -> bool:
        """One input, fed and compared; False at a difference."""
        member, report = self.member, self.report
        kind = record["kind"]
        try:
            step: Step | None = self.driver.feed(read_input(record, self.legacy))
        except ValueError:
            step = None  # e.g. a refused set-id: it was refused when recorded too
        report.inputs += 1
        if kind == "tick":
            report.ticks += 1
        elif (step is None or not (step.sends or step.events)) and seq not in recorded.sends and \
                (recorded.events is None or seq not in recorded.events):
            return True  # most messages: they change the state only, and nothing was recorded of them either
        difference = _difference(member, seq, kind, step, recorded)
        if difference is not None:
            report.difference = difference
            return False
        report.messages_compared += 0 if step is None else len(step.sends)
        return True


def _difference(member: Member, seq: int, kind: str, step: Step | None, recorded: _Recorded) -> dict[str, Any] | None:
    """The first output of input ``seq`` that is not what was recorded, or None."""
    if kind == "tick":
        tick = recorded.ticks.get(seq)
        replayed = None if step is None else step.tick
        if (tick is None) != (replayed is None) or (replayed is not None and recorded_tick(tick) != replayed):  # type: ignore[arg-type]
            return _tick_difference(seq, tick, replayed)
        # neither: a listening tick (member.py), which applies no law and records none
        readout = None if tick is None else recorded_readout(tick)
        if readout is not None and step is not None and readout != (step.readout.leader, step.readout.state):
            key, value = ("leader", readout[0]) if readout[0] != step.readout.leader else ("state", readout[1])
            return {"input_seq": seq, "tick": recorded_tick(tick).tick, "field": key, "recorded": value,  # type: ignore[arg-type]
                    "replayed": getattr(step.readout, key)}
    if recorded.events is not None and ((step is not None and step.events) or seq in recorded.events):
        events = recorded.events.get(seq, [])
        replayed_events = [] if step is None else [(e.kind, e.data) for e in step.events]
        if replayed_events != events:
            return {"input_seq": seq, "tick": member.ticks, "field": "events", "recorded": events[:3],
                    "replayed": replayed_events[:3]}
    sends = recorded.sends.get(seq, [])
    replayed_sends = [] if step is None else step.sends
    if not _same_sends(replayed_sends, sends):
        return _sent_difference(member, seq, sends, sent_records(seq, replayed_sends))
    return None


def _same_sends(sends: list[tuple[str, Message]], groups: list[dict[str, Any]]) -> bool:
    """The sends are the recorded /sent groups (``records.sent_records``: one per message, with every
    recipient), compared without regrouping them: each group is a run of sends of one message. A
    message's fields are its instance dict (a frozen dataclass has no other attributes), which is
    what its recorded ``body`` decodes to."""
    at = 0
    for group in groups:
        recipients = group["to"]
        run = sends[at:at + len(recipients)]
        if len(run) != len(recipients) or not run:
            return False
        message, body = run[0][1], recorded_body(group)
        if message.type.decode() != group["type"] or vars(message) != body:
            return False
        for (endpoint, sent), recipient in zip(run, recipients, strict=True):
            if endpoint != recipient or (sent is not message and sent != message):
                return False
        at += len(recipients)
    return at == len(sends)


def _tick_difference(seq: int, recorded: dict[str, Any] | None, replayed: TickRecord | None) -> dict[str, Any]:
    was = None if recorded is None else recorded_tick(recorded)
    key = next((k for k in TICK_FIELDS if was is not None and replayed is not None and
                getattr(was, k) != getattr(replayed, k)), "tick")
    return {"input_seq": seq, "tick": replayed.tick if replayed else None, "field": key,
            "recorded": getattr(was, key) if was else None, "replayed": getattr(replayed, key) if replayed else None}


def _sent_difference(member: Member, seq: int, recorded: list[dict[str, Any]], replayed: list[dict[str, Any]]) \
        -> dict[str, Any]:
    def shown(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return [{k: group[k] for k in ("to", "type", "body")} for group in records[:3]]
    return {"input_seq": seq, "tick": member.ticks, "field": "sent", "recorded": shown(recorded),
            "replayed": shown(replayed)}


def replay(path: str | Path, progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Every member of a run folder (or one file), replayed; ``progress(bytes done, bytes in all)`` is
    called as each member's chain is done."""
    chains = member_files(path)
    if not chains:
        raise FileNotFoundError(f"no .mcap files at {path}")
    sizes = {member: sum(f.stat().st_size for f in files) for member, files in chains.items()}
    # The longest chains first, so that no core is left with a long one at the end (and idle meanwhile).
    jobs = sorted(chains.items(), key=lambda job: -sizes[job[0]])
    workers = min(len(jobs), os.cpu_count() or 1)
    reports: list[MemberReplay] = []
    total, replayed = sum(sizes.values()), 0

    def done(report: MemberReplay) -> None:
        nonlocal replayed
        reports.append(report)
        replayed += sizes[report.member]
        if progress is not None:
            progress(replayed, total)

    if workers > 1:  # members replay independently: one process per core
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for future in as_completed([pool.submit(replay_member, member, files) for member, files in jobs]):
                done(future.result())
    else:
        for member, files in jobs:
            done(replay_member(member, files))
    reports.sort(key=lambda report: report.member)
    return {"path": str(path), "members": [r.to_dict() for r in reports],
            "match": all(r.difference is None for r in reports),
            "ticks_replayed": sum(r.ticks for r in reports)}
