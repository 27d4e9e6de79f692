"""Reading a socket monitor's events (libzmq's zmq_socket_monitor format).

pyzmq's ``zmq.utils.monitor`` does the same, but importing it imports asyncio: 27 ms of a member
daemon's start-up (445 ms then, benchmarks/control_commands.py), for two frames and a struct.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import zmq

#: The first frame: the event (16 bits) and its value (32 bits), native order, no padding.
_EVENT = struct.Struct("=Hi")


class MonitorEvent(NamedTuple):
    event: int  # a zmq.EVENT_* value
    value: int  # its value (an error number, a file descriptor, ...)
    endpoint: bytes  # the peer's address


def recv_event(monitor: zmq.Socket) -> MonitorEvent:
    """The next event on a monitor PAIR socket, without blocking (zmq.Again if there is none)."""
    frames = monitor.recv_multipart(zmq.NOBLOCK)
    if len(frames) != 2 or len(frames[0]) != _EVENT.size:
        raise RuntimeError(f"not a socket monitor event: {len(frames)} frame(s)")
    event, value = _EVENT.unpack(frames[0])
    return MonitorEvent(event, value, frames[1])
