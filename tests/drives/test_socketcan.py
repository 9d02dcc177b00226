"""The same drive code on a real kernel bus (SocketCAN vcan0) where the kernel has it; skipped
with the reason otherwise (run by ``make test-vcan`` inside the QEMU guest of VCAN.md)."""

import struct
import time

import can
import pytest
from vrc.drives import DriveSystem

from tests.drives.helpers import DecoupledArm, axis

pytestmark = pytest.mark.vcan


def _open_vcan():
    try:
        return can.Bus(interface="socketcan", channel="vcan0")
    except (OSError, can.CanError, ImportError, AttributeError) as e:
        pytest.skip(f"SocketCAN vcan0 unavailable on this kernel: {e}")


def _expect(bus, cob, timeout=2.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = bus.recv(timeout=deadline - time.monotonic())
        if msg is not None and msg.arbitration_id == cob:
            return msg
    raise AssertionError(f"no frame 0x{cob:03X} within {timeout} s")


def test_sdo_and_sync_on_vcan0():
    drive_bus = _open_vcan()
    master = can.Bus(interface="socketcan", channel="vcan0")
    system = DriveSystem(drive_bus, [axis()], DecoupledArm([1.0]), [0.0], auto_advance=True)
    try:
        system.start()
        system.power_on()
        assert bytes(_expect(master, 0x701).data) == b"\x00"
        master.send(can.Message(arbitration_id=0x601, data=bytes.fromhex("4041600000000000"),
                                is_extended_id=False))
        assert bytes(_expect(master, 0x581).data) == bytes.fromhex("4B41600040020000")
        master.send(can.Message(arbitration_id=0x000, data=b"\x01\x00", is_extended_id=False))
        master.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        tpdo = _expect(master, 0x181)
        assert struct.unpack_from("<H", tpdo.data)[0] == 0x0240
    finally:
        system.stop()
        master.shutdown()
        drive_bus.shutdown()
