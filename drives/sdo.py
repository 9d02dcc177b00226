"""SDO server protocol (CiA 301): expedited and segmented upload/download, aborts.

The object access itself is delegated to an :class:`ObjectAccess` (the drive node), which raises
:class:`SdoAbort` with an :class:`~drives.cia402.SdoAbortCode`. Block transfers are refused with
0x05040001 (a client falls back to segmented transfers).
"""

from __future__ import annotations

import struct
from typing import Protocol

from vrc.drives.cia402 import SdoAbortCode
from vrc.drives.errors import DriveError

_HDR = struct.Struct("<BHB")
_ABORT = struct.Struct("<BHBI")
_SIZE = struct.Struct("<BHBI")


class SdoAbort(DriveError):
    """An SDO request refused with ``code``."""

    def __init__(self, code: SdoAbortCode) -> None:
        super().__init__(f"SDO abort {code.name} (0x{int(code):08X})")
        self.code = code


class ObjectAccess(Protocol):
    """Read/write raw object values; raise :class:`SdoAbort` on refusal."""

    def sdo_read(self, index: int, sub: int) -> bytes:
        """Little-endian encoded value of object index:sub."""
        ...

    def sdo_write(self, index: int, sub: int, data: bytes, size_known: bool) -> None:
        """Store ``data`` in index:sub (``size_known``: the client indicated the size)."""
        ...


class SdoServer:
    """One node's SDO server state (at most one transfer in progress)."""

    def __init__(self, access: ObjectAccess) -> None:
        self.access = access
        self._mode = 0  # 0 idle, 1 segmented upload, 2 segmented download
        self._index = 0
        self._sub = 0
        self._buf = b""
        self._pos = 0
        self._toggle = 0
        self._size = 0
        self._dl = bytearray()

    def _abort(self, index: int, sub: int, code: SdoAbortCode) -> bytes:
        self._mode = 0
        return _ABORT.pack(0x80, index, sub, int(code))

    def handle(self, data: bytes) -> bytes | None:
        """Process one request frame (8 bytes); returns the response frame's data."""
        if len(data) != 8:
            return None  # CiA 301: an SDO frame has 8 data bytes; others are ignored (no answer)
        cmd = data[0]
        ccs = cmd >> 5
        if ccs == 4:  # abort from the client
            self._mode = 0
            return None
        if ccs == 2:  # initiate upload
            _, index, sub = _HDR.unpack_from(data)
            self._mode = 0
            try:
                value = self.access.sdo_read(index, sub)
            except SdoAbort as e:
                return self._abort(index, sub, e.code)
            if len(value) <= 4:
                return bytes([0x43 | ((4 - len(value)) << 2)]) + data[1:4] + value.ljust(4, b"\0")
            self._mode, self._index, self._sub = 1, index, sub
            self._buf, self._pos, self._toggle = value, 0, 0
            return _SIZE.pack(0x41, index, sub, len(value))
        if ccs == 3:  # upload segment
            if self._mode != 1:
                return self._abort(self._index, self._sub, SdoAbortCode.BAD_COMMAND)
            toggle = (cmd >> 4) & 1
            if toggle != self._toggle:
                return self._abort(self._index, self._sub, SdoAbortCode.TOGGLE_BIT)
            chunk = self._buf[self._pos : self._pos + 7]
            self._pos += len(chunk)
            last = self._pos >= len(self._buf)
            resp = (toggle << 4) | ((7 - len(chunk)) << 1) | int(last)
            self._toggle ^= 1
            if last:
                self._mode = 0
            return bytes([resp]) + chunk.ljust(7, b"\0")
        if ccs == 1:  # initiate download
            _, index, sub = _HDR.unpack_from(data)
            self._mode = 0
            expedited = cmd & 0x02
            size_ind = cmd & 0x01
            if expedited:
                n = 4 - ((cmd >> 2) & 3) if size_ind else 4
                try:
                    self.access.sdo_write(index, sub, bytes(data[4 : 4 + n]), bool(size_ind))
                except SdoAbort as e:
                    return self._abort(index, sub, e.code)
                return bytes([0x60]) + data[1:4] + b"\0\0\0\0"
            self._mode, self._index, self._sub = 2, index, sub
            self._size = struct.unpack_from("<I", data, 4)[0] if size_ind else -1
            self._dl = bytearray()
            self._toggle = 0
            return bytes([0x60]) + data[1:4] + b"\0\0\0\0"
        if ccs == 0:  # download segment
            if self._mode != 2:
                return self._abort(self._index, self._sub, SdoAbortCode.BAD_COMMAND)
            toggle = (cmd >> 4) & 1
            if toggle != self._toggle:
                return self._abort(self._index, self._sub, SdoAbortCode.TOGGLE_BIT)
            n = 7 - ((cmd >> 1) & 7)
            self._dl += data[1 : 1 + n]
            self._toggle ^= 1
            resp = bytes([0x20 | (toggle << 4)]) + bytes(7)
            if cmd & 1:
                self._mode = 0
                if self._size >= 0 and len(self._dl) != self._size:
                    return self._abort(self._index, self._sub, SdoAbortCode.LENGTH_MISMATCH)
                try:
                    self.access.sdo_write(self._index, self._sub, bytes(self._dl), True)
                except SdoAbort as e:
                    return self._abort(self._index, self._sub, e.code)
            return resp
        # block transfers (5, 6) and reserved specifiers
        _, index, sub = _HDR.unpack_from(data)
        return self._abort(index, sub, SdoAbortCode.BAD_COMMAND)
