"""What the simulation process and the view process say to each other, and how it is framed.

The live view runs in a process of its own (:mod:`controller.view.server`) so that its work —
kinematics for drawing, viser's scene and websocket traffic — runs on another core than the
lock-step simulation and never takes the simulation's GIL. The arm's state crosses in shared
memory (:mod:`controller.view.shared`); everything else over the view process's standard input
(simulation → view) and standard output (view → simulation): each message is a 4-byte
big-endian length and a pickle of one of the frozen records below. Both ends are our own code on
private pipes.
"""

from __future__ import annotations

import pickle
import struct
from dataclasses import dataclass

__all__ = ["Clients", "Failed", "PendantLine", "PendantLog", "PendantSetup", "Ready", "ShowCell",
           "Start", "read_message", "write_message"]

_HEADER = struct.Struct(">I")
MAX_MESSAGE = 64 << 20  # bytes: a longer length means a broken stream


@dataclass(frozen=True)
class PendantSetup:
    """Serve the web pendant: initial jog step (deg, mm) and how many ``$DIN`` toggles."""

    joint_step: float = 5.0
    inputs: int = 8


@dataclass(frozen=True)
class Start:
    """First message to the view process. ``robot``: built-in name or robot file path;
    ``port``: TCP port on 127.0.0.1 (0 = any free one); ``rate_hz``: display rate (≤ 30);
    ``software_rate_hz``: the browser's frame rate under a software renderer (None: as
    ``rate_hz``); ``shared_fd``: the inherited descriptor of the arm's state block
    (:mod:`controller.view.shared`), None: none (the state is never drawn)."""

    robot: str
    port: int
    title: str
    rate_hz: float = 30.0
    pendant: PendantSetup | None = None
    shared_fd: int | None = None
    software_rate_hz: float | None = None


@dataclass(frozen=True)
class ShowCell:
    """Draw a work cell (a :class:`controller.cell` object) on the page."""

    cell: object


@dataclass(frozen=True)
class PendantLog:
    """A pendant command line and its reply, for the page's console (any origin)."""

    line: str
    reply: str


@dataclass(frozen=True)
class Ready:
    """The page is served on 127.0.0.1:``port``."""

    port: int


@dataclass(frozen=True)
class Failed:
    """The view could not start; ``message`` says why (for the user)."""

    message: str


@dataclass(frozen=True)
class Clients:
    """How many browser tabs are connected now (0: send nothing)."""

    count: int


@dataclass(frozen=True)
class PendantLine:
    """A command line from the web pendant, for :meth:`PendantSession.execute`."""

    line: str


def write_message(stream, message: object) -> None:
    """Write one message to a binary stream and flush it (blocks while the pipe is full;
    raises OSError / BrokenPipeError when the other end has gone)."""
    body = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(body)) + body)
    stream.flush()


def _read_exact(stream, n: int) -> bytes | None:
    chunks, got = [], 0
    while got < n:
        chunk = stream.read(n - got)
        if not chunk:
            return None
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def read_message(stream) -> object | None:
    """The next message from a binary stream; None at the end of the stream (or when it is
    broken: a short or oversized frame, or one that does not unpickle)."""
    try:
        head = _read_exact(stream, _HEADER.size)
        if head is None:
            return None
        (size,) = _HEADER.unpack(head)
        if size > MAX_MESSAGE:
            return None
        body = _read_exact(stream, size)
        return None if body is None else pickle.loads(body)
    except (OSError, ValueError, EOFError, pickle.UnpicklingError, AttributeError, ImportError):
        return None
