"""The master's SDO transfers on the lock-step bus without canopen's stream machinery.

On the in-process lock-step channel a request's answer has arrived when ``send`` returns (the
drives answer inside the delivery), so a transfer is: encode the 8 bytes, send, take the
reply. canopen's :class:`~canopen.sdo.SdoClient` does the same through a file-like stream, a
buffered writer, a thread-safe queue and a python-can message per frame: a request and its
answer (the drive's side included) cost about 11 µs here against 35-40 µs there, 200 times per
start-up (mode, limits, periods and the PDO mappings of six nodes).

:class:`LockstepSdo` puts exactly the frames on the bus that canopen's client puts there
(same bytes, same order; the frame objects differ, their contents and time stamps do not) and
raises canopen's exceptions in the same cases, so the master handles both paths alike:

* download: expedited when the value encodes to 1..4 bytes (canopen's rule); anything else
  (and DOMAIN objects) is not handled here (:meth:`download` returns False: the caller uses
  canopen's client, which also stays the reference path and the one for threaded buses);
* upload: the initiate request; an expedited answer is decoded at once, a segmented one is
  continued segment by segment as canopen's ``ReadableStream`` does;
* no answer inside ``send`` (a dead node): as canopen, wait up to the client's
  ``RESPONSE_TIMEOUT`` (an answer from another thread's sender ends the wait), then send the
  abort "timed out" and raise :class:`SdoCommunicationError`.
"""

from __future__ import annotations

import struct
import threading

from canopen.objectdictionary import DOMAIN, ODVariable
from canopen.sdo import SdoClient
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError
from canopen.utils import pretty_index
from vrc.drives.bus import LockstepBus

_HDR = struct.Struct("<BHB")  # command specifier, index, sub-index (CiA 301 SDO header)
_ABORT = struct.Struct("<BHBL")
_PAD = b"\0\0\0\0"

# CiA 301 command specifiers (canopen.sdo.constants)
_REQUEST_DOWNLOAD = 0x20  # ccs 1
_REQUEST_UPLOAD = 0x40  # ccs 2
_REQUEST_SEGMENT_UPLOAD = 0x60  # ccs 3
_REQUEST_ABORTED = 0x80  # ccs 4
_RESPONSE_SEGMENT_UPLOAD = 0x00  # scs 0
_RESPONSE_UPLOAD = 0x40  # scs 2
_RESPONSE_DOWNLOAD = 0x60  # scs 3
_RESPONSE_ABORTED = 0x80  # scs 4
_EXPEDITED, _SIZE_SPECIFIED, _NO_MORE_DATA, _TOGGLE = 0x02, 0x01, 0x01, 0x10
_ABORT_TIMED_OUT = 0x05040000
_ABORT_INVALID_COMMAND = 0x05040001
_ABORT_TOGGLE = 0x05030000


class LockstepSdo:
    """Expedited (and segmented-upload) SDO transfers to the nodes of ``clients`` (node id →
    the canopen client whose object dictionary types the values) over ``bus``.

    The owner routes every frame with COB-ID :attr:`expect` to :meth:`on_reply` while a
    transfer waits (-1: none waits)."""

    def __init__(self, bus: LockstepBus, clients: dict[int, SdoClient]) -> None:
        self._send = bus.send_frame
        self._clients = clients
        self._vars: dict[tuple[int, int, int], ODVariable] = {}
        self.expect = -1
        self._reply: bytes | None = None
        self._arrived = threading.Event()

    def on_reply(self, data: bytes) -> None:
        """A frame on the awaited server→client COB-ID (the first one answers, as canopen's
        queue hands out the first)."""
        if self._reply is None:
            self._reply = bytes(data)
            self._arrived.set()

    def variable(self, node: int, index: int, sub: int) -> ODVariable:
        """The dictionary entry canopen's ``client[index][sub]`` addresses (for a plain
        variable ``sub`` is ignored, as there); KeyError as canopen raises it."""
        key = (node, index, sub)
        var = self._vars.get(key)
        if var is None:
            entry = self._clients[node].od[index]
            var = entry if isinstance(entry, ODVariable) else entry[sub]
            self._vars[key] = var
        return var

    def _request(self, node: int, request: bytes) -> bytes:
        """Send ``request`` to ``node`` and return its answer; an abort answer raises
        :class:`SdoAbortedError`, no answer sends the client's abort and raises
        :class:`SdoCommunicationError` (canopen's ``request_response``: the client's
        ``MAX_RETRIES`` tries, each waiting up to its ``RESPONSE_TIMEOUT`` s for an answer that
        did not come inside ``send``, as one from another thread's sender would)."""
        client = self._clients[node]
        tries = client.MAX_RETRIES
        self.expect, self._reply = 0x580 + node, None
        self._arrived.clear()
        try:
            while True:
                self._send(0x600 + node, request)
                if self._reply is None and client.RESPONSE_TIMEOUT > 0:
                    self._arrived.wait(client.RESPONSE_TIMEOUT)
                if self._reply is not None:
                    break
                tries -= 1
                if tries <= 0:
                    self.expect = -1
                    self._abort(node, _ABORT_TIMED_OUT)
                    raise SdoCommunicationError("No SDO response received")
        finally:
            self.expect = -1
        reply, self._reply = self._reply, None
        if reply[0] == _RESPONSE_ABORTED:
            (code,) = struct.unpack_from("<L", reply, 4)
            raise SdoAbortedError(code)
        return reply

    def _abort(self, node: int, code: int) -> None:
        self._send(0x600 + node, _ABORT.pack(_REQUEST_ABORTED, 0, 0, code))

    def download(self, node: int, index: int, sub: int, value: object) -> bool:
        """Write ``value`` (raw, as ``SdoVariable.raw = value``) by an expedited download; False
        (nothing sent) when canopen would not transfer it expedited."""
        var = self.variable(node, index, sub)
        data = var.encode_raw(value)
        size = len(data)
        if not 1 <= size <= 4 or var.data_type == DOMAIN:
            return False
        command = _REQUEST_DOWNLOAD | _EXPEDITED | _SIZE_SPECIFIED | (4 - size) << 2
        reply = self._request(node, _HDR.pack(command, var.index, var.subindex)
                              + bytes(data).ljust(4, b"\0"))
        if reply[0] & 0xE0 != _RESPONSE_DOWNLOAD:
            self._abort(node, _ABORT_INVALID_COMMAND)
            raise SdoCommunicationError(f"Unexpected response 0x{reply[0]:02X}")
        return True

    def upload(self, node: int, index: int, sub: int) -> object:
        """The raw value of ``node``'s entry (as ``SdoVariable.raw`` reads it)."""
        var = self.variable(node, index, sub)
        index, sub = var.index, var.subindex
        reply = self._request(node, _HDR.pack(_REQUEST_UPLOAD, index, sub) + _PAD)
        command, res_index, res_sub = _HDR.unpack_from(reply)
        if command & 0xE0 != _RESPONSE_UPLOAD:
            raise SdoCommunicationError(f"Unexpected response 0x{command:02X}")
        if res_index != index or res_sub != sub:
            raise SdoCommunicationError(
                f"Node returned a value for {pretty_index(res_index, res_sub)} instead, maybe "
                "there is another SDO client communicating on the same SDO channel?")
        size = None
        if command & _EXPEDITED:
            if command & _SIZE_SPECIFIED:
                size = 4 - ((command >> 2) & 0x3)
                data = reply[4:4 + size]
            else:
                data = reply[4:8]
        else:
            if command & _SIZE_SPECIFIED:
                (size,) = struct.unpack_from("<L", reply, 4)
            data = self._segments(node)
        if var.fixed_size:  # canopen's SdoClient.upload: no more than the type's size
            var_size = len(var) // 8
            if size is None or var_size < size:
                data = data[:var_size]
        return var.decode_raw(data)

    def _segments(self, node: int) -> bytes:
        """The segments of an upload, up to the one marked last (canopen's ReadableStream)."""
        toggle, parts = 0, []
        while True:
            reply = self._request(node, bytes([_REQUEST_SEGMENT_UPLOAD | toggle]) + bytes(7))
            command = reply[0]
            if command & 0xE0 != _RESPONSE_SEGMENT_UPLOAD:
                self._abort(node, _ABORT_INVALID_COMMAND)
                raise SdoCommunicationError(f"Unexpected response 0x{command:02X}")
            if command & _TOGGLE != toggle:
                self._abort(node, _ABORT_TOGGLE)
                raise SdoCommunicationError("Toggle bit mismatch")
            chunk = reply[1:8 - ((command >> 1) & 0x7)]
            if not chunk:  # (canopen's readall stops at an empty read)
                return b"".join(parts)
            parts.append(chunk)
            toggle ^= _TOGGLE
            if command & _NO_MORE_DATA:
                return b"".join(parts)
