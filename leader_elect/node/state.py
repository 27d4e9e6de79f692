"""What a member keeps on disk between its processes: the highest fencing generation it has heard of.

Why on disk: a store that accepted generation 7 must never meet a new leader holding 3, also after
every member restarted at once (docs/OPERATIONS.md, "Fencing"). Every member keeps the highest it
heard of, so any one of them that survives with its disk carries it into the new cluster, and a new
leader's generation is above it. The file is written whole and renamed into place in the loop, once
per leadership change (in the page cache: a process that restarts reads it back), and made durable by a
thread of its own: an fsync in the loop, behind the recordings' dirty pages, took up to hundreds of
milliseconds under load and held a new leader's first estimates back by as much (a failover of 16
members went from 0.40 to 0.70 s in some runs). What acts on a generation outside the process, `run`'s
command, waits until ``durable`` has reached it.
"""

from __future__ import annotations

import os
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

MAX_GENERATION = 2**53


class GenerationFile:
    """One member's generation file, named after its endpoint (IDs change at run time; endpoints do not)."""

    def __init__(self, directory: Path, bind: str) -> None:
        self.path = Path(directory) / f"generation-{re.sub(r'[^A-Za-z0-9.-]+', '_', bind)}"
        self.saved = 0  # written (the page cache has it)
        self.durable = 0  # on the disk itself (written by ``_sync``, in its own thread)
        self._syncer: ThreadPoolExecutor | None = None
        self.error: str | None = None  # the last fsync that failed (``_sync``)

    def load(self) -> int:
        """The generation kept (0 if none); a file that is not one number is an error worth stopping for."""
        try:
            text = self.path.read_text().strip()
        except FileNotFoundError:
            return 0
        if not text.isdigit() or int(text) >= MAX_GENERATION:
            raise ValueError(f"{self.path} holds {text[:40]!r}, not a generation: remove it only if no store "
                             "fenced by this cluster's tokens holds a higher one")
        self.saved = self.durable = int(text)
        return self.saved

    def save(self, generation: int) -> None:
        """Keep ``generation`` if it is higher: written now, durable soon after (``durable``)."""
        if generation <= self.saved:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.path.with_name(self.path.name + ".tmp")
        temporary.write_text(f"{generation}\n")
        os.replace(temporary, self.path)
        self.saved = generation
        if self._syncer is None:
            self._syncer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="generation-fsync")
        self._syncer.submit(self._sync, generation)

    def _sync(self, generation: int) -> None:
        """fsync the file and its directory. A disk that refuses is remembered (``error``, which the daemon
        logs) and the generation counted as kept anyway: the page cache has it, and a leader that could
        never start its command would be worse than a token at risk only if every host loses power."""
        try:
            for path, flags in ((self.path, os.O_RDONLY), (self.path.parent, os.O_RDONLY | os.O_DIRECTORY)):
                descriptor = os.open(path, flags)
                try:
                    os.fsync(descriptor)
                finally:
                    os.close(descriptor)
        except OSError as error:
            self.error = f"cannot fsync {self.path}: {error}"
        self.durable = max(self.durable, generation)

    def close(self) -> None:
        """Wait for the last fsync."""
        if self._syncer is not None:
            self._syncer.shutdown(wait=True)
            self._syncer = None
