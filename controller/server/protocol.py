"""The frames between a `vrc` client and a warm server: a 4-byte big-endian length, then one
dict in :mod:`marshal`'s format (a builtin module: nothing to import at the client's start, and
strings from the OS keep their undecodable bytes, as marshal encodes str with surrogates).
marshal is no format for untrusted peers; the server reads frames only from its own uid
(SO_PEERCRED, a 0700 folder), and a malformed frame is a :class:`ProtocolError`.

Client → server: ``{"op": "run", "protocol", "argv", "sys_argv", "cwd", "env", "umask"}`` with
the client's fds 0, 1, 2 attached (SCM_RIGHTS) to its first bytes; later ``{"op": "signal",
"signum"}`` for every signal the client forwards; or ``{"op": "status"}`` / ``{"op": "stop"}``.

Server → client: ``{"op": "started", "pid"}`` once the child has taken over and is about to run
the command, then ``{"op": "exit", "code"}`` or ``{"op": "exit", "signal"}``; or ``{"op":
"refused", "why"}`` before any run started (the client then runs in-process).

stdlib builtins only (``_socket``, ``marshal``): the client imports this module.
"""

from __future__ import annotations

import _socket
import marshal
import sys
from enum import StrEnum

#: a frame larger than this is a protocol error (an environment is a few kB)
MAX_FRAME = 16 << 20
_HEADER = 4
#: the size of a C int (an fd in SCM_RIGHTS data)
_INT = 4


class Op(StrEnum):
    """The kinds of frame."""

    RUN = "run"
    SIGNAL = "signal"
    STATUS = "status"
    STOP = "stop"
    STARTED = "started"
    EXIT = "exit"
    REFUSED = "refused"


class ProtocolError(Exception):
    """A malformed frame or a connection closed inside one."""


def _plain(value):
    """``value`` with str subclasses (the :class:`Op` members) as plain str: marshal writes
    only exact built-in types."""
    if isinstance(value, str):
        return str.__str__(value)
    if isinstance(value, dict):
        return {_plain(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def encode(message: dict) -> bytes:
    """One frame of ``message`` (str, int, float, bool, None, lists and dicts of them)."""
    body = marshal.dumps(_plain(message))
    return len(body).to_bytes(_HEADER, "big") + body


def decode_body(body: bytes) -> dict:
    """The message of a frame's body."""
    try:
        message = marshal.loads(body)
    except (EOFError, ValueError, TypeError) as exc:
        raise ProtocolError(f"bad frame: {exc}") from None
    if not isinstance(message, dict) or "op" not in message:
        raise ProtocolError("bad frame: no op")
    return message


def split(buffer: bytearray) -> dict | None:
    """Take one whole frame off the front of ``buffer`` (None: not complete yet)."""
    if len(buffer) < _HEADER:
        return None
    size = int.from_bytes(buffer[:_HEADER], "big")
    if size > MAX_FRAME:
        raise ProtocolError(f"frame of {size} bytes")
    end = _HEADER + size
    if len(buffer) < end:
        return None
    body = bytes(buffer[_HEADER:end])
    del buffer[:end]
    return decode_body(body)


def send(sock, message: dict, fds: list[int] | None = None) -> None:
    """Send one frame on ``sock`` (a blocking ``socket.socket`` or ``_socket.socket``), ``fds``
    attached to its first bytes."""
    frame = encode(message)
    sent = 0
    if fds:
        rights = b"".join(fd.to_bytes(_INT, sys.byteorder) for fd in fds)
        sent = sock.sendmsg([frame], [(_socket.SOL_SOCKET, _socket.SCM_RIGHTS, rights)])
    while sent < len(frame):
        sent += sock.send(frame[sent:])


class Reader:
    """Frames from a blocking socket, in order."""

    def __init__(self, sock):
        self.sock = sock
        self.buffer = bytearray()

    def next(self) -> dict | None:
        """The next frame (None: the peer closed the connection between frames)."""
        while True:
            message = split(self.buffer)
            if message is not None:
                return message
            chunk = self.sock.recv(65536)
            if not chunk:
                if self.buffer:
                    raise ProtocolError("connection closed inside a frame")
                return None
            self.buffer += chunk
