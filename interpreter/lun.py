"""Logical units (LUNs) of OPEN FILE: the table of a runtime, and the byte codecs of READ
and WRITE.

A LUN number is what ``OPEN FILE lun_var (...)`` stores in ``lun_var``; it names a device
handle of the :class:`~interpreter.ports.DevicePort`. Binary form (``$FL_BINARY = TRUE``):
INTEGER 4 bytes, REAL 4 bytes (IEEE-754 single), little-endian unless ``$FL_SWAP``; a size
``x::n`` gives INTEGER 1, 2 or 4 bytes and a STRING ``n`` bytes; a STRING without a size is
written with its length (``STRING[1]`` one byte). BOOLEAN is one byte (vrc choice: no public
program writes one). Text form: the values as WRITE prints them; a READ of a STRING stops at
the delimiter (``$FL_ADLMT``, default the line end) and leaves what follows.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from vrc.interpreter.values import format_value

#: LUN numbers given to opened files (LUN_CRT 0, LUN_TP 1, LUN_NULL 255 are predefined)
FIRST_LUN, LAST_LUN = 20, 254


@dataclass
class Lun:
    """One open logical unit."""

    number: int
    handle: int
    name: str  # 'UD:x.txt' or 'NETT:'
    owner: str  # upper-case program name
    binary: bool = False
    delimiter: bytes = b"\n"
    swap: bool = False  # big-endian binary values

    @property
    def is_socket(self) -> bool:
        return self.name.upper().startswith("NET")


def allocate(rt) -> int:
    """A free LUN number (0 when all are taken)."""
    for n in range(FIRST_LUN, LAST_LUN + 1):
        if n not in rt.luns:
            return n
    return 0


def close_luns_of(rt, program: str) -> None:
    """Close every LUN a program opened (it was deactivated)."""
    devices = rt.devices
    for n, lun in list(rt.luns.items()):
        if lun.owner == program:
            del rt.luns[n]
            if devices is not None:
                devices.close(lun.handle)


class CodecError(Exception):
    """A value cannot be written or read in the requested form."""


def encode_binary(value, size: int | None, swap: bool) -> bytes:
    """Bytes of one binary WRITE item (``size`` from ``x::size``, None: natural size)."""
    order = ">" if swap else "<"
    if isinstance(value, bool):
        return bytes([1 if value else 0])
    if isinstance(value, int):
        fmt = {None: "i", 4: "i", 2: "h", 1: "b"}.get(size)
        if fmt is None:
            raise CodecError(f"an INTEGER is written in 1, 2 or 4 bytes, not {size}")
        lo, hi = {"i": (-(2**31), 2**32 - 1), "h": (-(2**15), 2**16 - 1),
                  "b": (-128, 255)}[fmt]
        if not lo <= value <= hi:
            raise CodecError(f"{value} does not fit in {size} bytes")
        if value > {"i": 2**31 - 1, "h": 2**15 - 1, "b": 127}[fmt]:
            fmt = fmt.upper()  # unsigned range (a bit pattern)
        return struct.pack(order + fmt, value)
    if isinstance(value, float):
        if size not in (None, 4, 8):
            raise CodecError(f"a REAL is written in 4 bytes, not {size}")
        return struct.pack(order + ("d" if size == 8 else "f"), value)
    if isinstance(value, str):
        raw = value.encode("latin-1", "replace")
        if size is not None:
            raw = raw[:size].ljust(size, b" ")
        return raw
    raise CodecError(f"a {type(value).__name__} cannot be written in binary form")


def binary_size(kind: str, size: int | None, current=None) -> int:
    """Bytes a binary READ of a ``kind`` target takes (``size`` from ``x::size``)."""
    if kind == "STRING":
        if size is None:
            raise CodecError("a binary READ of a STRING needs a size (s::n)")
        return size
    if kind == "BOOLEAN":
        return size or 1
    if kind == "INTEGER":
        if size not in (None, 1, 2, 4):
            raise CodecError(f"an INTEGER is read in 1, 2 or 4 bytes, not {size}")
        return size or 4
    if kind == "REAL":
        if size not in (None, 4, 8):
            raise CodecError(f"a REAL is read in 4 bytes, not {size}")
        return size or 4
    raise CodecError(f"a {kind} cannot be read in binary form")


def decode_binary(kind: str, data: bytes, swap: bool):
    """The value of ``data`` read into a ``kind`` target."""
    order = ">" if swap else "<"
    n = len(data)
    if kind == "STRING":
        return data.decode("latin-1")
    if kind == "BOOLEAN":
        return any(data)
    if kind == "INTEGER":
        return struct.unpack(order + {4: "i", 2: "h", 1: "b"}[n], data)[0]
    value = struct.unpack(order + ("d" if n == 8 else "f"), data)[0]
    return float(value)


def decode_text(kind: str, text: str):
    """The value of one text item read into a ``kind`` target."""
    if kind in ("STRING", "ANY"):
        return text
    s = text.strip()
    try:
        if kind == "INTEGER":
            return int(s, 0) if s.lower().startswith(("0x", "-0x")) else int(s)
        if kind == "REAL":
            return float(s)
    except ValueError:
        raise CodecError(f"{text!r} is not a{'n INTEGER' if kind == 'INTEGER' else ' REAL'}") \
            from None
    if kind == "BOOLEAN":
        u = s.upper()
        if u in ("TRUE", "ON", "1"):
            return True
        if u in ("FALSE", "OFF", "0"):
            return False
        raise CodecError(f"{text!r} is not a BOOLEAN")
    raise CodecError(f"a {kind} cannot be read in text form")


def text_of(value) -> str:
    """Text of one WRITE / ENCODE item without a width."""
    return format_value(value)
