"""Process image of the cyclic exchange: which objects each PDO carries, and lean codecs.

The configuration phase writes these layouts into the drives' 0x1600/0x1A00 mapping objects over
SDO; the cyclic path then packs and unpacks frames with one precompiled :class:`struct.Struct`
per PDO (no per-cycle object dictionary lookups, no canopen ``PdoMap``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from vrc.controller.master.errors import ConfigurationError
from vrc.drives.cia402 import Obj, cob_rpdo, cob_tpdo

_CODES = {(8, False): "B", (8, True): "b", (16, False): "H", (16, True): "h",
          (32, False): "I", (32, True): "i"}


@dataclass(frozen=True)
class PdoEntry:
    """One mapped object: ``index``:``sub``, ``bits`` long; ``name`` is the process-image field."""

    name: str
    index: int
    sub: int
    bits: int
    signed: bool

    @property
    def mapping(self) -> int:
        """The 0x16xx/0x1Axx entry value: index << 16 | sub << 8 | bit length."""
        return self.index << 16 | self.sub << 8 | self.bits


CONTROLWORD = PdoEntry("cw", Obj.CONTROLWORD, 0, 16, False)
TARGET_POSITION = PdoEntry("position", Obj.TARGET_POSITION, 0, 32, True)
TARGET_TORQUE = PdoEntry("torque", Obj.TARGET_TORQUE, 0, 16, True)
VELOCITY_OFFSET = PdoEntry("velocity_offset", Obj.VELOCITY_OFFSET, 0, 32, True)
TORQUE_OFFSET = PdoEntry("torque_offset", Obj.TORQUE_OFFSET, 0, 16, True)
STATUSWORD = PdoEntry("sw", Obj.STATUSWORD, 0, 16, False)
POSITION_ACTUAL = PdoEntry("position", Obj.POSITION_ACTUAL, 0, 32, True)
VELOCITY_ACTUAL = PdoEntry("velocity", Obj.VELOCITY_ACTUAL, 0, 32, True)
TORQUE_ACTUAL = PdoEntry("torque", Obj.TORQUE_ACTUAL, 0, 16, True)
# CiA 301 dummy mapping: the data-type index (0x0007 = UNSIGNED32) skips 32 bits of a frame.
DUMMY32 = PdoEntry("", 0x0007, 0, 32, False)


@dataclass(frozen=True)
class PdoLayout:
    """One PDO of one node: its number ``k`` (1..4), COB-ID, entries (dummies included), and
    whether it travels as a CAN FD frame."""

    k: int
    cob_id: int
    entries: tuple[PdoEntry, ...]
    fd: bool = False

    @property
    def size(self) -> int:
        """Payload bytes."""
        return sum(e.bits for e in self.entries) // 8

    @property
    def codec(self) -> struct.Struct:
        """Little-endian packer of the entries (dummies become pad bytes)."""
        fmt = "".join(
            f"{e.bits // 8}x" if not e.name else _CODES[(e.bits, e.signed)] for e in self.entries
        )
        return struct.Struct("<" + fmt)

    @property
    def fields(self) -> tuple[str, ...]:
        """Process-image field names of the non-dummy entries, in frame order."""
        return tuple(e.name for e in self.entries if e.name)


@dataclass(frozen=True)
class NodeImage:
    """The RPDOs and TPDOs one node uses; every other PDO of the node is disabled."""

    node: int
    rpdos: tuple[PdoLayout, ...]
    tpdos: tuple[PdoLayout, ...]


SHARED_RPDO_COB = cob_rpdo(1, 0)  # 0x200: no node has id 0, so the COB-ID is free


def build_images(
    node_ids: tuple[int, ...], torque_mode: bool, feedforward: bool, fd: bool
) -> tuple[NodeImage, ...]:
    """The process image of every node for one control profile.

    * position mode (CSP): RPDO1 = CW, target position, torque offset (8 B); with
      ``feedforward`` RPDO2 = velocity offset (4 B); TPDO1 = SW, position, torque (8 B).
    * torque mode (CST) on CAN FD: one RPDO shared by all axes (COB-ID 0x200), 4 B per axis
      (CW, target torque; each node skips the other slots with dummy entries); TPDO1 = SW,
      position, velocity (10 B, FD). On classical CAN: RPDO1 = CW, target torque; TPDO1 = SW,
      position; TPDO2 = velocity.
    """
    images = []
    n = len(node_ids)
    for slot, node in enumerate(node_ids):
        if not torque_mode:
            rpdos = [PdoLayout(1, cob_rpdo(1, node), (CONTROLWORD, TARGET_POSITION, TORQUE_OFFSET))]
            if feedforward:
                rpdos.append(PdoLayout(2, cob_rpdo(2, node), (VELOCITY_OFFSET,)))
            tpdos = [PdoLayout(1, cob_tpdo(1, node), (STATUSWORD, POSITION_ACTUAL, TORQUE_ACTUAL))]
        elif fd:
            if n > 7:  # 8 mapping entries at most: (n − 1) dummies + CW + torque
                raise ConfigurationError(f"a shared CAN FD RPDO maps at most 7 axes, not {n}")
            entries = (DUMMY32,) * slot + (CONTROLWORD, TARGET_TORQUE) + (DUMMY32,) * (n - 1 - slot)
            rpdos = [PdoLayout(1, SHARED_RPDO_COB, entries, fd=True)]
            tpdos = [PdoLayout(1, cob_tpdo(1, node),
                               (STATUSWORD, POSITION_ACTUAL, VELOCITY_ACTUAL), fd=True)]
        else:
            rpdos = [PdoLayout(1, cob_rpdo(1, node), (CONTROLWORD, TARGET_TORQUE))]
            tpdos = [PdoLayout(1, cob_tpdo(1, node), (STATUSWORD, POSITION_ACTUAL)),
                     PdoLayout(2, cob_tpdo(2, node), (VELOCITY_ACTUAL,))]
        images.append(NodeImage(node, tuple(rpdos), tuple(tpdos)))
    return tuple(images)
