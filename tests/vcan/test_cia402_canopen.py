"""The emulated CiA 402 drives on ``socketcan:vcan0``, operated by the ``canopen`` package.

canopen's ``BaseNode402`` (a stack no one here wrote) is the master: it reads the PDO
configuration over SDO, re-maps through the CiA 301 procedure, walks the power state machine
with its own transition table, streams CSP set-points in a synchronous RPDO and resets a
following-error fault. The drives run threaded on their own socketcan bus and advance their
plant by the interpolation period on every SYNC, so the motion's outcome is set by the number
of SYNCs, not by the (slow, emulated) wall clock; deadlines only bound a broken run.
"""

from __future__ import annotations

import math
import os
import time

import can
import canopen
import numpy as np
import pytest
from vrc.drives import cia402, eds

pytestmark = [pytest.mark.vcan, pytest.mark.usefixtures("vcan0")]

EmcyCode, Obj, EDS_PATH = cia402.EmcyCode, cia402.Obj, eds.EDS_PATH

NODE = 1
# SYNC period = interpolation period 0x60C2: 10 ms, as ros2_canopen's tests; 25 ms in the QEMU
# guest, whose emulated CPU (TCG, 20-50x slower than the host) brings the drive thread's work
# per SYNC (about 0.5 ms on the host) close to 10 ms, so that a free-running SYNC producer
# would queue frames faster than the drive answers them (nothing tested depends on the period)
PERIOD_S = 0.025 if os.environ.get("VRC_VCAN_GUEST") == "1" else 0.010
COUNTS_PER_RAD = 100.0 * 4096 / (2 * math.pi)  # joint rad -> increments (conftest's axis)
# Python under emulation is ~18x slower: canopen's default state-switch time-outs (0.4-0.8 s)
# are meant for real hardware, so they are scaled when running in the guest.
SLOW = 25.0 if os.environ.get("VRC_VCAN_GUEST") == "1" else 3.0
DEADLINE_S = 60.0 * SLOW / 3.0


@pytest.fixture
def drive_system(drive_system_factory):
    """One emulated drive (node 1), threaded on its own socketcan bus, not yet powered on."""
    return drive_system_factory([NODE])


@pytest.fixture
def network(vcan0):
    """A canopen master network on vcan0 (its own socketcan bus and Notifier)."""
    net = canopen.Network()
    net.connect(interface="socketcan", channel=vcan0)
    try:
        yield net
    finally:
        # disconnect() shuts the bus down, which ends its periodic tasks (SYNC, RPDO). Not
        # sync.stop(): canopen keeps the stopped task and a second stop fails on socketcan.
        net.disconnect()


def wait_frame(bus: can.BusABC, cob_id: int) -> can.Message:
    end = time.monotonic() + DEADLINE_S
    while time.monotonic() < end:
        msg = bus.recv(timeout=1.0)
        if msg is not None and msg.arbitration_id == cob_id:
            return msg
    raise AssertionError(f"no frame with COB-ID {cob_id:#x} within {DEADLINE_S} s")


def boot_and_enable(system, network, sniffer):
    """Power on, configure through canopen and reach OPERATION ENABLED; returns the node."""
    node = canopen.BaseNode402(NODE, str(EDS_PATH))
    for name in ("TIMEOUT_SWITCH_STATE_FINAL", "TIMEOUT_SWITCH_STATE_SINGLE",
                 "TIMEOUT_CHECK_TPDO", "TIMEOUT_RESET_FAULT", "TIMEOUT_SWITCH_OP_MODE"):
        setattr(node, name, getattr(node, name) * SLOW)  # fmt: skip
    node.sdo.RESPONSE_TIMEOUT = 0.3 * SLOW
    network.add_node(node)
    system.power_on()
    bootup = wait_frame(sniffer, 0x700 + NODE)
    assert bytes(bootup.data) == b"\x00"  # CiA 301 boot-up message

    assert node.sdo[Obj.DEVICE_TYPE].raw & 0xFFFF == 0x0192  # CiA 402 device profile
    # The plant only advances on SYNC: the drive's interpolation period must equal ours.
    node.sdo[Obj.INTERPOLATION_PERIOD][1].raw = round(PERIOD_S * 1000)
    node.sdo[Obj.INTERPOLATION_PERIOD][2].raw = -3
    node.sdo[Obj.MODES_OF_OPERATION].raw = cia402.OpMode.CSP
    assert node.sdo[Obj.MODES_OF_OPERATION_DISPLAY].raw == cia402.OpMode.CSP

    # Re-map with canopen's CiA 301 procedure: only RPDO1 (CW, target, torque offset) and
    # TPDO1 (SW, position, torque) stay valid; RPDO4 would otherwise overwrite 0x6060 with 0.
    node.tpdo.read()
    node.rpdo.read()
    for k in (2, 3, 4):
        node.rpdo[k].enabled = False
    node.rpdo.save()
    node.setup_402_state_machine(read_pdos=False)
    assert node.sdo[Obj.RPDO_COMM + 1][1].raw & cia402.PDO_NOT_VALID  # RPDO2 off in the drive

    start = node.sdo[Obj.POSITION_ACTUAL].raw
    rpdo = node.rpdo[1]
    rpdo[Obj.TARGET_POSITION].raw = start
    rpdo[Obj.TORQUE_OFFSET].raw = 0
    rpdo[Obj.CONTROLWORD].raw = 0
    node.nmt.state = "OPERATIONAL"
    network.sync.start(PERIOD_S)
    rpdo.start(PERIOD_S)
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED"
    return node


def lockstep(node, network):
    """Stop the periodic SYNC/RPDO tasks: from now on the test sends RPDO + SYNC per cycle."""
    network.sync.stop()
    node.rpdo[1].stop()


def step(node, network, target: int) -> int:
    """One cycle: RPDO1 with ``target`` (counts), SYNC, then the next TPDO1's position actual.

    The drive handles frames in order, so each SYNC latches the RPDO sent before it; a TPDO
    still queued from the periodic phase only shifts the count by a constant lag.
    """
    rpdo = node.rpdo[1]
    rpdo[Obj.TARGET_POSITION].raw = int(target)
    rpdo.transmit()
    network.sync.transmit()
    assert node.tpdo[1].wait_for_reception(timeout=DEADLINE_S) is not None
    return node.tpdo_values[Obj.POSITION_ACTUAL]


def test_canopen_master_boots_enables_and_moves_a_csp_axis(drive_system, network, sniffer):
    node = boot_and_enable(drive_system, network, sniffer)
    lockstep(node, network)
    q_goal = 0.2  # joint rad, cosine profile over 0.6 s of SYNCs
    n = round(0.6 / PERIOD_S)
    q_cmd = q_goal * (1 - np.cos(np.pi * np.arange(1, n + 1) / n)) / 2
    goal = int(np.rint(q_goal * COUNTS_PER_RAD))
    for target in np.rint(q_cmd * COUNTS_PER_RAD):
        step(node, network, target)
        assert node.state == "OPERATION ENABLED"
    # Hold the goal until the axis is within 2 mrad (a well-damped cascade needs a few tens
    # of cycles; 300 bounds a broken run).
    tol = 0.002 * COUNTS_PER_RAD
    for _ in range(300):
        actual = step(node, network, goal)
        if abs(actual - goal) < tol:
            break
    assert abs(actual - goal) < tol, f"axis stopped at {actual / COUNTS_PER_RAD:.4f} rad"
    assert node.state == "OPERATION ENABLED"
    assert node.statusword & (1 << 12)  # CSP: drive follows the command value
    # Cross-check the TPDO against an SDO read and against the true plant.
    assert abs(node.sdo[Obj.POSITION_ACTUAL].raw - goal) < tol
    assert drive_system.q[0] == pytest.approx(q_goal, abs=0.002)
    assert not node.emcy.log  # no fault on the way


def until(node, predicate, what: str) -> None:
    """Re-check ``predicate`` after each TPDO1 of ``node`` until it holds (deadline-bounded)."""
    end = time.monotonic() + DEADLINE_S
    while not predicate():
        assert time.monotonic() < end, f"{what}: not within {DEADLINE_S} s"
        node.check_statusword(timeout=DEADLINE_S)


def test_canopen_following_error_fault_and_reset(drive_system, network, sniffer):
    node = boot_and_enable(drive_system, network, sniffer)
    window = node.sdo[Obj.FOLLOWING_ERROR_WINDOW].raw
    # A set-point jump of 5 windows cannot be followed within the 0x6066 time-out.
    node.rpdo[1][Obj.TARGET_POSITION].raw = node.tpdo_values[Obj.POSITION_ACTUAL] + 5 * window
    until(node, lambda: node.state == "FAULT", "FAULT after the set-point jump")
    until(node, lambda: node.emcy.active, "EMCY after the fault")
    emcy = node.emcy.active[0]
    assert emcy.code == EmcyCode.FOLLOWING_ERROR
    assert emcy.register & 0x01  # generic error bit of 0x1001
    assert node.sdo[Obj.ERROR_CODE].raw == EmcyCode.FOLLOWING_ERROR

    # Reset: set-point back onto the actual position, then canopen's fault path to OE.
    node.rpdo[1][Obj.TARGET_POSITION].raw = node.tpdo_values[Obj.POSITION_ACTUAL]
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED"
    until(node, lambda: node.emcy.log[-1].code == 0, "EMCY error reset")
    assert not node.emcy.active  # canopen cleared it on the reset EMCY (code 0x0000)
