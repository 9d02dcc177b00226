"""PDO configuration (0x1400/0x1600/0x1800/0x1A00) compiled into packers and unpackers.

A mapping entry is ``index << 16 | sub << 8 | bits``; only byte-aligned entries (8/16/32 bits)
are supported. Indices 0x0002-0x0007 are dummy entries (RPDOs only): their bytes are skipped.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field

from vrc.drives.cia402 import PDO_NOT_VALID

# CiA 301 data type → struct format
FORMATS = {0x1: "?", 0x2: "b", 0x3: "h", 0x4: "i", 0x5: "B", 0x6: "H", 0x7: "I"}
SIZES = {0x1: 8, 0x2: 8, 0x3: 16, 0x4: 32, 0x5: 8, 0x6: 16, 0x7: 32}
DUMMY_INDICES = range(0x0002, 0x0008)


@dataclass
class Pdo:
    """One compiled PDO with its runtime state."""

    number: int  # 1..4
    tpdo: bool
    cob_id: int = 0
    valid: bool = False
    extended: bool = False
    trans_type: int = 1
    event_timer_ms: int = 0
    keys: tuple[tuple[int, int], ...] = ()
    packer: struct.Struct = field(default_factory=lambda: struct.Struct("<"))
    # runtime
    sync_count: int = 0
    last_data: bytes | None = None
    last_sent: float = -1e9
    pending: tuple | None = None
    drop: int = 0

    @property
    def length(self) -> int:
        """Payload bytes."""
        return self.packer.size

    @property
    def synchronous(self) -> bool:
        """Transmission type 0..240 (acted on at SYNC)."""
        return self.trans_type <= 240


def decode_entry(entry: int) -> tuple[int, int, int]:
    """(index, sub, bits) of a mapping entry."""
    return entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF


def compile_pdo(
    number: int,
    tpdo: bool,
    value: Callable[[int, int], int],
    dtype: Callable[[int, int], int],
) -> Pdo:
    """Build PDO ``number`` from the current object values (``value(index, sub)``) using
    ``dtype(index, sub)`` for the entries' data types."""
    comm = (0x1800 if tpdo else 0x1400) + number - 1
    mapping = (0x1A00 if tpdo else 0x1600) + number - 1
    cob = value(comm, 1)
    pdo = Pdo(number, tpdo)
    pdo.valid = not cob & PDO_NOT_VALID
    pdo.extended = bool(cob & (1 << 29))
    pdo.cob_id = cob & (0x1FFFFFFF if pdo.extended else 0x7FF)
    pdo.trans_type = value(comm, 2)
    pdo.event_timer_ms = value(comm, 5)
    fmt = "<"
    keys = []
    for k in range(1, value(mapping, 0) + 1):
        index, sub, bits = decode_entry(value(mapping, k))
        if index in DUMMY_INDICES:
            fmt += f"{bits // 8}x"
            continue
        fmt += FORMATS[dtype(index, sub)]
        keys.append((index, sub))
    pdo.keys = tuple(keys)
    pdo.packer = struct.Struct(fmt)
    return pdo


def pdo_index(index: int) -> tuple[bool, bool, int] | None:
    """For a PDO parameter index: (is_tpdo, is_mapping, number 1..4), else None."""
    for base, tpdo, mapping in (
        (0x1400, False, False),
        (0x1600, False, True),
        (0x1800, True, False),
        (0x1A00, True, True),
    ):
        if base <= index < base + 4:
            return tpdo, mapping, index - base + 1
    return None
