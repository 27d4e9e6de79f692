"""Scenarios and cluster specs that ship inside the package: the paper's two scenarios and the demo.

Read through ``importlib.resources``, so they are there however the package was installed
(a wheel, an editable checkout). ``resolve`` lets every command that takes a spec file also
take one of these by name.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from importlib import resources
from pathlib import Path

SUFFIX = ".toml"


def names() -> list[str]:
    """The shipped specs, by name (the file name without .toml)."""
    return sorted(p.name[: -len(SUFFIX)] for p in resources.files(__name__).iterdir() if p.name.endswith(SUFFIX))


def resolve(spec: str) -> AbstractContextManager[Path]:
    """A path to ``spec``: the file if it exists, else the shipped spec of that name (else the path as given,
    so the caller's "no such file" error names what the user typed)."""
    given = Path(spec)
    if given.exists() or spec not in names():
        return nullcontext(given)
    return resources.as_file(resources.files(__name__) / f"{spec}{SUFFIX}")
