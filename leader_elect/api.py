"""Leader election inside a Python application: a member in a thread of its own, with callbacks.

    from leader_elect import LeaderElection

    with LeaderElection(3, "tcp://10.0.0.3:7700", peers=["tcp://10.0.0.5:7700"],
                        on_started_leading=start_scheduler, on_stopped_leading=stop_scheduler,
                        on_new_leader=lambda leader: print("leader is", leader)) as election:
        election.wait_for_leader(timeout=10)
        ...  # election.is_leader(), election.leader()

The member is the same daemon as ``leader-elect member`` (same protocol, same defaults,
other members may be processes), run in a daemon thread with its own ZeroMQ context. The
callbacks run in a second thread, in order, one at a time, so a slow callback never delays
the election: ``on_new_leader(leader_id)`` when the stable leader it reads out changes,
``on_started_leading()`` when this member becomes the stable leader, ``on_stopped_leading()``
when it stops being it (also on ``stop()``). An exception in a callback is logged and the
next event still comes. ``stop()`` says BYE to the neighbours and returns when both threads
have ended.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zmq

from .core.protocol import DEFAULT_ELECTION
from .node.daemon import MemberDaemon
from .node.settings import SettingsError, build_settings
from .record.writer import Recorder, recording_name

log = logging.getLogger("leader_elect")
_STOP = object()


class LeaderElection:
    def __init__(self, member_id: int, bind: str, peers: Sequence[str] = (), *,
                 on_started_leading: Callable[[], Any] | None = None,
                 on_stopped_leading: Callable[[], Any] | None = None,
                 on_new_leader: Callable[[int], Any] | None = None,
                 record_to: str | Path | None = None, name: str | None = None,
                 settings: dict[str, Any] | None = None, quiet: bool = True,
                 election: str = DEFAULT_ELECTION) -> None:
        """``member_id``: this member's ID in ``election`` (the one this object follows; the daemon may take part
        in more, from ``settings``' ``elections`` and ``relays``). ``settings``: any key of a member config file
        (docs/OPERATIONS.md), e.g. ``{"tick_ms": 10}``; ``record_to``: a directory to record into
        (``RECORD_TO/NAME.NNNN.mcap``, and ``NAME.ELECTION.NNNN.mcap`` for a named election), or None."""
        values = {**(settings or {}), "bind": bind, "peers": list(peers)}
        if election == DEFAULT_ELECTION:
            values["id"] = member_id
        else:
            others = dict(values.get("elections") or {})
            if election in others:
                raise SettingsError(f"election {election!r} is given twice: as election= and in settings' elections")
            values["elections"] = {election: member_id, **others}
        self.election = election
        self.settings = build_settings(values)  # SettingsError (a ValueError) for bad input, before any thread
        self._callbacks = (on_started_leading, on_stopped_leading, on_new_leader)
        self._record_to = Path(record_to) if record_to is not None else None
        self._name = name or f"member-{self.settings.config.member_id}"
        self._quiet = quiet
        self._view: dict[str, Any] = {"leader": None, "state": "electing", "is_leader": False}
        self._changed = threading.Condition()
        self._events: queue.Queue[Any] = queue.Queue()
        self._daemon: MemberDaemon | None = None
        self._threads: list[threading.Thread] = []

    # --- life ---------------------------------------------------------------------

    def start(self) -> LeaderElection:
        if self._daemon is not None:
            raise RuntimeError("this election was started already")
        factory = None
        if self._record_to is not None:
            directory, name = self._record_to, self._name

            def factory(header: dict) -> Recorder:
                return Recorder(directory, recording_name(name, header), directory.name, header,
                                retention=self.settings.retention)

        self._context = zmq.Context()
        settings = self.settings
        self._daemon = MemberDaemon.from_settings(settings, context=self._context, quiet=self._quiet,
                                                  recorder_factory=factory, on_leader_change=self._on_change)
        self._threads = [threading.Thread(target=self._daemon.run, kwargs={"install_signals": False},
                                          name=f"leader-elect {self._name}", daemon=True),
                         threading.Thread(target=self._deliver, name=f"leader-elect {self._name} callbacks",
                                          daemon=True)]
        for thread in self._threads:
            thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> None:
        """Leave (BYE to every neighbour), end both threads, release the sockets."""
        if self._daemon is None:
            return
        self._daemon.request_stop()
        self._threads[0].join(timeout)
        self._on_change({"leader": None, "state": "electing", "is_leader": False})  # we no longer lead
        self._events.put(_STOP)
        self._threads[1].join(timeout)
        self._context.term()
        self._daemon = None

    def __enter__(self) -> LeaderElection:
        return self.start()

    def __exit__(self, *_: object) -> None:
        self.stop()

    # --- what the application asks ---------------------------------------------------

    def is_leader(self) -> bool:
        """This member is the stable leader now."""
        with self._changed:
            return bool(self._view["is_leader"])

    def generation(self) -> int | None:
        """The fencing generation of this member's claim while it leads (docs/OPERATIONS.md, "Fencing"): pass
        it with every write to a store that refuses lower ones. None while it does not lead."""
        with self._changed:
            return self._view.get("generation") if self._view["is_leader"] else None

    def leader(self) -> int | None:
        """The stable leader this member reads out, or None while electing."""
        with self._changed:
            return self._view["leader"] if self._view["state"] == "stable" else None

    def wait_for_leader(self, timeout: float | None = None) -> int | None:
        """Block until this member reads out a stable leader (its ID), or None after ``timeout`` seconds."""
        with self._changed:
            self._changed.wait_for(lambda: self._view["state"] == "stable", timeout)
            return self._view["leader"] if self._view["state"] == "stable" else None

    # --- the member's thread and the callbacks' thread ---------------------------------

    def _on_change(self, view: dict[str, Any]) -> None:
        """Called in the member's thread at every change of a readout: note this election's, hand it on."""
        if view.get("election", self.election) != self.election:
            return
        with self._changed:
            self._view = {key: view.get(key) for key in ("leader", "state", "is_leader", "generation")}
            self._changed.notify_all()
        self._events.put(dict(self._view))

    def _deliver(self) -> None:
        started, stopped, new_leader = self._callbacks
        leading, last_leader = False, None
        while (view := self._events.get()) is not _STOP:
            calls: list[tuple[Callable[..., Any] | None, tuple[Any, ...]]] = []
            stable_leader = view["leader"] if view["state"] == "stable" else None
            if stable_leader is not None and stable_leader != last_leader:
                last_leader = stable_leader
                calls.append((new_leader, (stable_leader,)))
            if view["is_leader"] and not leading:
                calls.append((started, ()))
            if leading and not view["is_leader"]:
                calls.append((stopped, ()))
            leading = bool(view["is_leader"])
            for callback, args in calls:
                if callback is None:
                    continue
                try:
                    callback(*args)
                except Exception:  # noqa: BLE001 - an application's callback must not end the election
                    log.exception("leader_elect callback %s raised", getattr(callback, "__name__", callback))
