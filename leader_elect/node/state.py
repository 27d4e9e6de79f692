"""What a member keeps on disk between its processes: the highest fencing generation it has heard of.

Why on disk: a store that accepted generation 7 must never meet a new leader holding 3, also after
every member restarted at once (docs/OPERATIONS.md, "Fencing"). Every member keeps the highest it
heard of, so any one of them that survives with its disk carries it into the new cluster, and a new
leader's generation is above it. The file is written whole and renamed into place, once per
leadership change; a member's own claim also with fsync, before its command can start (a host that
loses power keeps it), the generations it hears of without (16 members each waiting 1-11 ms for the
disk as a new leader's news reached them slowed a failover's news by as much at every hop).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

MAX_GENERATION = 2**53


class GenerationFile:
    """One member's generation file, named after its endpoint (IDs change at run time; endpoints do not)."""

    def __init__(self, directory: Path, bind: str) -> None:
        self.path = Path(directory) / f"generation-{re.sub(r'[^A-Za-z0-9.-]+', '_', bind)}"
        self.saved = 0

    def load(self) -> int:
        """The generation kept (0 if none); a file that is not one number is an error worth stopping for."""
        try:
            text = self.path.read_text().strip()
        except FileNotFoundError:
            return 0
        if not text.isdigit() or int(text) >= MAX_GENERATION:
            raise ValueError(f"{self.path} holds {text[:40]!r}, not a generation: remove it only if no store "
                             "fenced by this cluster's tokens holds a higher one")
        self.saved = int(text)
        return self.saved

    def save(self, generation: int, durable: bool) -> None:
        """Keep ``generation`` if it is higher; ``durable``: on the disk itself, not only the page cache."""
        if generation <= self.saved:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.path.with_name(self.path.name + ".tmp")
        with open(temporary, "w") as file:
            file.write(f"{generation}\n")
            if durable:
                file.flush()
                os.fsync(file.fileno())
        os.replace(temporary, self.path)
        self.saved = generation
