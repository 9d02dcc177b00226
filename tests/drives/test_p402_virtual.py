"""canopen's BaseNode402 (the independent master) drives six emulated nodes on python-can's
threaded ``virtual`` interface: boot-up, PDO configuration read, state machine to OPERATION
ENABLED, every mode of 0x6502, a CSP motion, a provoked following error with EMCY 0x8611 and
fault reset. canopen waits with wall-clock timeouts, so SYNC runs in a python-can thread; the
timeouts are raised for a loaded 2-core machine and only states/values are asserted."""

import time
import uuid

import can
import canopen
import numpy as np
import pytest
from canopen.profiles.p402 import BaseNode402
from vrc.controller.model import load_robot
from vrc.drives import DriveSystem
from vrc.drives.eds import EDS_PATH

from tests.drives.helpers import robot_params

PERIOD = 0.010  # the protocol is under test, not the rate: a light SYNC thread
MODES = ("CYCLIC SYNCHRONOUS POSITION", "CYCLIC SYNCHRONOUS VELOCITY", "CYCLIC SYNCHRONOUS TORQUE")


# Upper bounds only (a passing run never waits them out): a 2-core machine running the suite on
# both cores, and more, has been seen to answer an SDO after more than 2 s.
TIMEOUT_S = 10.0


def wait_until(predicate, timeout=TIMEOUT_S):
    """Poll a condition of the threaded system (wall clock; this test is the only place)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


@pytest.fixture
def cell():
    robot = load_robot("puma560")
    channel = f"p402-{uuid.uuid4()}"
    drive_bus = can.Bus(interface="virtual", channel=channel)
    q0 = np.array([0.0, 0.3, -0.5, 0.0, 0.2, 0.0])
    # 1 kHz inner loops: this test is about the protocol; it keeps the SYNC thread light
    system = DriveSystem(
        drive_bus, robot_params(robot), robot, q0, auto_advance=True, inner_rate_hz=1000.0
    )
    system.start()
    net = canopen.Network()
    net.connect(interface="virtual", channel=channel)
    nodes = []
    for n in range(1, 7):
        node = BaseNode402(n, str(EDS_PATH))
        node.TIMEOUT_SWITCH_OP_MODE = TIMEOUT_S
        node.TIMEOUT_SWITCH_STATE_FINAL = 3 * TIMEOUT_S
        node.TIMEOUT_SWITCH_STATE_SINGLE = TIMEOUT_S
        node.TIMEOUT_CHECK_TPDO = TIMEOUT_S / 2
        node.sdo.RESPONSE_TIMEOUT = TIMEOUT_S
        net.add_node(node)
        nodes.append(node)
    try:
        yield system, net, nodes
    finally:
        net.sync.stop()
        for node in nodes:
            for k in (1, 4):
                node.rpdo[k].stop()
        net.disconnect()
        system.stop()
        drive_bus.shutdown()


def test_base_node_402_full_cycle(cell):
    system, net, nodes = cell
    system.power_on()
    assert wait_until(lambda: all(n.nmt.state == "PRE-OPERATIONAL" for n in nodes))
    for node in nodes:
        # enable TPDO3 (mode display, error code, torque demand) by SDO, CiA 301 procedure
        node.tpdo.read()
        node.tpdo[3].enabled = True
        node.tpdo[3].save()
        node.setup_402_state_machine()  # reads every PDO parameter by SDO
        assert 0x6061 in node.tpdo_pointers
        assert [v.index for v in node.tpdo[1].map] == [0x6041, 0x6064, 0x6077]
        assert [v.index for v in node.rpdo[1].map] == [0x6040, 0x607A, 0x60B2]
    net.nmt.state = "OPERATIONAL"
    net.sync.start(PERIOD)
    for node in nodes:
        pos = node.sdo["Position actual value"].raw
        node.rpdo[1]["Target position"].raw = pos
        # the RPDO's bytes start at zero: a max torque of 0 would leave the axis limp
        node.rpdo[4]["Max torque"].raw = node.sdo["Max torque"].raw
        node.rpdo[1].start(PERIOD)  # synchronous RPDOs: the application transmits them
        node.rpdo[4].start(PERIOD)
    assert wait_until(lambda: all(n.state == "SWITCH ON DISABLED" for n in nodes))

    for node in nodes:
        for mode in MODES:
            assert node.is_op_mode_supported(mode)
            node.op_mode = mode
            assert node.op_mode == mode  # the setter swallows errors: check the display
        node.op_mode = MODES[0]
        node.state = "OPERATION ENABLED"
        assert node.state == "OPERATION ENABLED"
        assert node.statusword & 0x1000  # CSP: drive follows the command value

    # CSP motion: every axis 0.02 rad away, tracked to within 0.5 mrad
    targets = []
    for i, node in enumerate(nodes):
        step = round(0.02 * system.params[i].counts_per_rad)
        target = node.tpdo[1]["Position actual value"].raw + step
        node.rpdo[1]["Target position"].raw = target
        targets.append(target)
    tol = [round(5e-4 * p.counts_per_rad) for p in system.params]
    ok = wait_until(
        lambda: all(
            abs(n.tpdo[1]["Position actual value"].raw - t) < k
            for n, t, k in zip(nodes, targets, tol, strict=True)
        )
    )
    actual = [n.tpdo[1]["Position actual value"].raw for n in nodes]
    assert ok, (actual, targets, [s.name for s in system.snapshot().states])
    assert all(n.state == "OPERATION ENABLED" for n in nodes)

    # provoked following error on node 2: tiny window, then a big step
    victim = nodes[1]
    victim.sdo["Following error window"].raw = 50
    victim.sdo["Following error time out"].raw = 0
    big_step = round(0.1 * system.params[1].counts_per_rad)
    victim.rpdo[1]["Target position"].raw = targets[1] + big_step
    victim.emcy.wait(0x8611, timeout=TIMEOUT_S)
    assert victim.emcy.active and victim.emcy.active[-1].code == 0x8611
    assert wait_until(lambda: victim.state == "FAULT")
    assert victim.sdo["Error code"].raw == 0x8611
    assert [n.state for n in nodes if n is not victim] == ["OPERATION ENABLED"] * 5

    # fault reset: restore the window, hold the present position, re-enable
    victim.sdo["Following error window"].raw = 100000
    victim.rpdo[1]["Target position"].raw = victim.sdo["Position actual value"].raw
    victim.reset_from_fault()
    assert victim.state == "OPERATION ENABLED"
    assert victim.emcy.active == []  # EMCY 0x0000 cleared it
    assert victim.sdo["Error code"].raw == 0
