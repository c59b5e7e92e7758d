"""The fake device's side of a connection: a TCP client or a pseudo-terminal's master end.

A :class:`Link` reads what the client sent (``b""`` for nothing yet, ``None``
when the client went away) and writes (False when the client went away).
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Link:
    """One client connection, as three callables."""

    read: Callable[[], bytes | None]  # None: the client went away
    write: Callable[[bytes], bool]  # False: the client went away
    close: Callable[[], None]


def socket_link(conn: socket.socket) -> Link:
    """A connected TCP client; reads wait at most 5 ms."""
    conn.settimeout(0.005)

    def read() -> bytes | None:
        try:
            data = conn.recv(65536)
        except TimeoutError:
            return b""
        except OSError:
            return None
        return data or None

    def write(data: bytes) -> bool:
        try:
            conn.settimeout(5.0)
            conn.sendall(data)
            conn.settimeout(0.005)
        except OSError:
            return False
        return True

    def close() -> None:
        # Half-close and drain, so that unread client bytes do not turn the close into a
        # reset that would discard what was sent last.
        with contextlib.suppress(OSError):
            conn.shutdown(socket.SHUT_WR)
            conn.settimeout(0.05)
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline and conn.recv(65536):
                pass
        conn.close()

    return Link(read, write, close)


def pty_link(master: int) -> Link:
    """The master end of a pseudo-terminal whose slave a client opened; reads wait at most 5 ms."""
    poller = select.poll()
    poller.register(master, select.POLLIN | select.POLLHUP)

    def read() -> bytes | None:
        events = poller.poll(5)
        if not events:
            return b""
        if events[0][1] & select.POLLIN:
            try:
                return os.read(master, 65536)
            except OSError:
                return None
        return None  # a hang-up: the client closed the slave

    def write(data: bytes) -> bool:
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(master, view):]
        except OSError:
            return False
        return True

    return Link(read, write, lambda: None)


__all__ = ["Link", "pty_link", "socket_link"]
