"""leader_elect: dynamic leader election by approximate uniform global minimum sharing.

The public face, for applications (imported on first use, so the command line stays quick):

- ``LeaderElection``: a member inside your process, with callbacks (``leader_elect.api``);
- ``leader``, ``status``, ``watch``, ``Unreachable``: the control client, to ask any member
  (``leader_elect.node.client``; the replies' fields are docs/PROTOCOL.md's tables); ``Session``, to ask
  one member often over one kept connection.

Everything else is organised in subpackages: ``core`` (the pure algorithm and member state
machine), ``sim``, ``record``, ``node``, ``ops``, ``cli``.
"""

from __future__ import annotations

TYPE_CHECKING = False  # typing's, without loading typing: a command's start (docs/OPERATIONS.md, "Commands")
if TYPE_CHECKING:
    from typing import Any

    from .api import LeaderElection
    from .node.client import Session, Unreachable, leader, status, watch


__version__ = "0.1.0"
__all__ = ["LeaderElection", "Session", "Unreachable", "leader", "status", "watch"]


_PUBLIC = {"LeaderElection": "api", "leader": "node.client", "status": "node.client", "watch": "node.client",
           "Unreachable": "node.client", "Session": "node.client"}


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'leader_elect' has no attribute {name!r}")
    from importlib import import_module

    return getattr(import_module(f".{_PUBLIC[name]}", __name__), name)
