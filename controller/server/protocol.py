"""The frames between a `vrc` client and a warm server: a 4-byte big-endian length, then one
JSON object (UTF-8; strings that came from the OS keep their undecodable bytes as surrogate
escapes, which JSON carries as ``\\udcXX``). stdlib only (the client imports it).

Client → server: ``{"op": "run", "protocol", "argv", "sys_argv", "cwd", "env", "umask"}`` with
the client's fds 0, 1, 2 attached (SCM_RIGHTS) to its first bytes; later ``{"op": "signal",
"signum"}`` for every signal the client forwards; or ``{"op": "status"}`` / ``{"op": "stop"}``.

Server → client: ``{"op": "started", "pid"}`` once the child has taken over and is about to run
the command, then ``{"op": "exit", "code"}`` or ``{"op": "exit", "signal"}``; or ``{"op":
"refused", "why"}`` before any run started (the client then runs in-process).
"""

from __future__ import annotations

import json
import socket
import struct
from enum import StrEnum

_HEADER = struct.Struct(">I")
#: a frame larger than this is a protocol error (an environment is a few kB)
MAX_FRAME = 16 << 20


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


def encode(message: dict) -> bytes:
    """One frame of ``message``."""
    body = json.dumps(message, separators=(",", ":")).encode("utf-8", "surrogatepass")
    return _HEADER.pack(len(body)) + body


def decode_body(body: bytes) -> dict:
    """The message of a frame's body."""
    try:
        message = json.loads(body.decode("utf-8", "surrogatepass"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(f"bad frame: {exc}") from None
    if not isinstance(message, dict) or "op" not in message:
        raise ProtocolError("bad frame: no op")
    return message


def split(buffer: bytearray) -> dict | None:
    """Take one whole frame off the front of ``buffer`` (None: not complete yet)."""
    if len(buffer) < _HEADER.size:
        return None
    (size,) = _HEADER.unpack_from(buffer)
    if size > MAX_FRAME:
        raise ProtocolError(f"frame of {size} bytes")
    end = _HEADER.size + size
    if len(buffer) < end:
        return None
    body = bytes(buffer[_HEADER.size:end])
    del buffer[:end]
    return decode_body(body)


def send(sock: socket.socket, message: dict, fds: list[int] | None = None) -> None:
    """Send one frame (blocking), ``fds`` attached to its first bytes."""
    frame = encode(message)
    if fds:
        sent = socket.send_fds(sock, [frame], fds)
        if sent < len(frame):
            sock.sendall(frame[sent:])
    else:
        sock.sendall(frame)


class Reader:
    """Frames from a blocking socket, in order."""

    def __init__(self, sock: socket.socket):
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
