"""leader_elect: dynamic leader election by approximate uniform global minimum sharing.

The pure core (law, excitation, topology, scenario, simulator) knows nothing of
sockets, clocks or files; the daemon, transport, recording and CLI are thin edges.
"""

__version__ = "0.1.0"
