"""The arm's state in shared memory: the control loop writes it, the view process reads it.

The simulation's process publishes what the page shows into a block of shared memory (an
anonymous ``memfd`` that the view process inherits as a file descriptor) on the control loop's
own thread, and the view process copies it out at the display rate: no thread, no pipe and no
lock in the simulation's process, and nothing it waits for. A block has two *slots*, each
guarded like a seqlock, with one writer:

- the writer makes the slot's sequence number odd, writes the record, its length and its CRC-32,
  then makes the number even again;
- a reader copies the record between two reads of the number and keeps the copy only if the
  number was even and unchanged and the CRC matches; else it tries again (the writer takes
  microseconds). The CRC also rejects a copy whose loads the processor reordered around those
  of the number (on weakly ordered machines), so a torn record is never returned.

The **state** slot is written at every publish: simulated time, measured and reference joints,
program line, override, bus load, and the generation of the extras it belongs with. The
**extras** slot is written only when one of its fields changes: the state's name, program,
fault, note, outputs, $BASE/$UFRAME/$TOOL, the plan's key and its joint samples (a pickle: both
ends are our own code). The writer writes the extras before the state that names them; a reader
that finds the state naming other extras than the slot holds reads both again.
"""

from __future__ import annotations

import contextlib
import math
import mmap
import os
import pickle
import struct
import time
import zlib

import numpy as np

__all__ = ["SIZE", "SharedState", "TornRead"]

SIZE = 4 << 20  # bytes of the block (pages are only backed once written)
_STATE_AT, _STATE_CAP = 64, 64 << 10  # offset and capacity [bytes] of the state slot's record
_EXTRAS_AT = _STATE_AT + 16 + _STATE_CAP
_EXTRAS_CAP = SIZE - _EXTRAS_AT - 16
_MAGIC = b"VRCVIEW1"
_SLOT = struct.Struct("<QII")  # sequence number, record length, CRC-32 of the record
_SEQ = struct.Struct("<Q")
# extras generation, t [s], override [%], bus load (NaN: none), line, joints n, q_ref given
_HEAD = struct.Struct("<QdddqII")
_RETRIES = 200  # copies tried before a read gives up (the next frame tries again)


class TornRead(RuntimeError):
    """No consistent copy could be made (the writer kept rewriting the slot)."""


class SharedState:
    """One block of shared memory between one writer (the simulation) and its reader (the
    view process). :meth:`create` makes one (and its file descriptor, for the child);
    :meth:`open` maps an inherited one."""

    def __init__(self, buf: mmap.mmap, fd: int | None):
        self._buf = buf
        self.fd = fd  # the writer's descriptor (for the child's pass_fds), else None
        self._seq = [0, 0]  # writer: each slot's sequence number (even: at rest)
        self._extras_gen = 0
        self._extras_key: tuple | None = None
        self._path_q: np.ndarray | None = None
        self._seen = -1  # reader: the state sequence number last returned
        self._extras: tuple[int, dict] | None = None  # reader: (generation, fields)

    @classmethod
    def create(cls) -> SharedState:
        """A new block (its descriptor :attr:`fd` is inheritable; :meth:`close` closes it)."""
        fd = os.memfd_create("vrc-view-state", 0)
        try:
            os.ftruncate(fd, SIZE)
            buf = mmap.mmap(fd, SIZE)
        except OSError:
            os.close(fd)
            raise
        buf[:len(_MAGIC)] = _MAGIC
        return cls(buf, fd)

    @classmethod
    def open(cls, fd: int) -> SharedState:
        """Map the block behind the inherited descriptor ``fd`` (closed here once mapped).
        Raises OSError / ValueError if it is not one."""
        try:
            buf = mmap.mmap(fd, SIZE)
        finally:
            os.close(fd)
        if buf[:len(_MAGIC)] != _MAGIC:
            buf.close()
            raise ValueError("not a vrc view state block")
        return cls(buf, None)

    def close(self) -> None:
        with contextlib.suppress(BufferError, ValueError):
            self._buf.close()
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = None

    # -- slots ----------------------------------------------------------------------------------
    def _write_slot(self, k: int, at: int, cap: int, record: bytes) -> None:
        if len(record) > cap:
            raise ValueError(f"record of {len(record)} bytes > slot of {cap}")
        buf = self._buf
        seq = self._seq[k] + 1  # odd: being written
        _SEQ.pack_into(buf, at, seq)
        buf[at + 16:at + 16 + len(record)] = record
        _SLOT.pack_into(buf, at, seq, len(record), zlib.crc32(record))
        self._seq[k] = seq + 1
        _SEQ.pack_into(buf, at, seq + 1)

    def _read_slot(self, at: int, cap: int) -> tuple[int, bytes] | None:
        """(sequence number, record) of a consistent copy; None while nothing was written."""
        buf = self._buf
        for attempt in range(_RETRIES):
            seq, size, crc = _SLOT.unpack_from(buf, at)
            if seq == 0:
                return None
            if not seq & 1 and size <= cap:
                record = buf[at + 16:at + 16 + size]
                if _SEQ.unpack_from(buf, at)[0] == seq and zlib.crc32(record) == crc:
                    return seq, record
            if attempt % 8 == 7:
                time.sleep(0)  # let the writer finish
        raise TornRead("the state block kept changing while it was read")

    # -- the writer -----------------------------------------------------------------------------
    def publish(self, snap, path_q: np.ndarray | None = None) -> int:
        """Write ``snap`` (an :class:`~controller.view.live.ArmSnapshot`; its ``plan`` is not
        written) with ``path_q`` (m, n) joint samples of its plan [rad] (None: unchanged since
        the plan key last changed). Returns the state slot's new sequence number."""
        key = (snap.state, snap.program, snap.fault, snap.note, tuple(snap.outputs.items()),
               snap.plan_key, *(None if p is None else p.tobytes()
                                for p in (snap.base, snap.uframe, snap.tool)))
        if key != self._extras_key or path_q is not None:
            self._extras_gen += 1
            fields = {"gen": self._extras_gen, "state": snap.state, "program": snap.program,
                      "fault": snap.fault, "note": snap.note, "outputs": dict(snap.outputs),
                      "plan_key": snap.plan_key, "path_q": path_q, "base": snap.base,
                      "uframe": snap.uframe, "tool": snap.tool}
            if path_q is None and self._extras_key is not None \
                    and snap.plan_key == self._extras_key[5]:
                fields["path_q"] = self._path_q  # the same plan: its samples stay
            record = pickle.dumps(fields, protocol=pickle.HIGHEST_PROTOCOL)
            if len(record) > _EXTRAS_CAP:  # a huge plan: drawn without its path
                fields["path_q"] = None
                record = pickle.dumps(fields, protocol=pickle.HIGHEST_PROTOCOL)
            self._write_slot(1, _EXTRAS_AT, _EXTRAS_CAP, record)
            self._extras_key, self._path_q = key, fields["path_q"]
        q = np.asarray(snap.q, dtype=float).ravel()
        has_ref = snap.q_ref is not None
        q_ref = np.asarray(snap.q_ref, dtype=float).ravel() if has_ref else q
        bus = math.nan if snap.bus_load is None else float(snap.bus_load)
        record = (_HEAD.pack(self._extras_gen, float(snap.t), float(snap.override), bus,
                             int(snap.line), q.size, int(has_ref))
                  + q.tobytes() + q_ref.tobytes())
        self._write_slot(0, _STATE_AT, _STATE_CAP, record)
        return self._seq[0]

    # -- the reader -----------------------------------------------------------------------------
    def read(self, fresh_only: bool = True):
        """The newest published :class:`~controller.view.live.ArmSnapshot` (``plan`` empty,
        ``path_q`` the plan's joint samples (m, n) or None); None if nothing was published yet,
        or (``fresh_only``) nothing since the last call. Raises :class:`TornRead` if no
        consistent copy could be made."""
        from vrc.controller.view.live import ArmSnapshot

        for _ in range(_RETRIES):
            got = self._read_slot(_STATE_AT, _STATE_CAP)
            if got is None:
                return None
            seq, record = got
            if fresh_only and seq == self._seen:
                return None
            gen, t, ovr, bus, line, n, has_ref = _HEAD.unpack_from(record)
            arrays = np.frombuffer(record, dtype=float, offset=_HEAD.size, count=2 * n)
            if self._extras is None or self._extras[0] != gen:
                extras = self._read_slot(_EXTRAS_AT, _EXTRAS_CAP)
                if extras is None:
                    continue
                fields = pickle.loads(extras[1])
                self._extras = (fields["gen"], fields)
                if fields["gen"] != gen:
                    continue  # the writer has moved on: read the newer state
            ex = self._extras[1]
            self._seen = seq
            return ArmSnapshot(
                t=t, q=arrays[:n].copy(), q_ref=arrays[n:].copy() if has_ref else None,
                state=ex["state"], program=ex["program"], line=line, override=ovr,
                bus_load=None if math.isnan(bus) else bus, fault=ex["fault"],
                plan_key=ex["plan_key"], base=ex["base"], uframe=ex["uframe"], tool=ex["tool"],
                outputs=ex["outputs"], note=ex["note"], path_q=ex["path_q"])
        raise TornRead("the state block kept changing while it was read")
