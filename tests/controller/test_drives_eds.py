"""`vrc drives --eds-out`: one EDS per node, node-specific values filled in, loadable by
``canopen.import_od``, and every value in it equal to what the node answers over SDO (read with
canopen's SDO client, decoded with the data types of the file)."""

from __future__ import annotations

import itertools

import canopen
import numpy as np
import pytest
from vrc.controller import cli
from vrc.controller.drive_server import write_node_eds
from vrc.controller.model import load_robot
from vrc.controller.sim import axis_params
from vrc.drives import DriveSystem, LockstepBus
from vrc.drives.eds import EDS_PATH
from vrc.drives.node import DYNAMIC

_ids = itertools.count()


@pytest.fixture
def puma_drives():
    robot = load_robot("puma560")
    name = f"i15-eds-{next(_ids)}"
    drive_bus, master_bus = LockstepBus(channel=name), LockstepBus(channel=name)
    system = DriveSystem(drive_bus, axis_params(robot), dynamics=robot, q0=robot.home,
                         node_ids=range(11, 17))
    network = canopen.Network(master_bus)
    master_bus.set_receive_callback(
        lambda m: network.notify(m.arbitration_id, m.data, m.timestamp))
    system.power_on()
    yield robot, system, network
    drive_bus.shutdown()
    master_bus.shutdown()


def _variables(od: canopen.ObjectDictionary):
    for obj in od.values():
        yield from (obj.subindices.values() if hasattr(obj, "subindices") else [obj])


def test_eds_files_round_trip_and_equal_the_sdo_answers(puma_drives, tmp_path):
    robot, system, network = puma_drives
    paths = write_node_eds(system, tmp_path, robot.name)
    assert [p.name for p in paths] == [f"puma560_node{n}.eds" for n in range(11, 17)]
    generic = canopen.import_od(str(EDS_PATH), 11)
    compared = 0
    for axis, (node_id, path) in enumerate(zip(range(11, 17), paths, strict=True)):
        od = canopen.import_od(str(path), node_id)
        remote = network.add_node(canopen.RemoteNode(node_id, od))
        for var in _variables(od):
            if var.index < 0x1000 or (var.index, var.subindex) in DYNAMIC:
                continue  # dummies; computed process values (statusword, actual values)
            answer = remote.sdo[var.index] if var.subindex == 0 and not hasattr(
                od[var.index], "subindices") else remote.sdo[var.index][var.subindex]
            assert answer.raw == var.default, (node_id, hex(var.index), var.subindex)
            compared += 1
        # node-specific values: the node ID in the COB-IDs, gear, encoder, rated torque, limits
        assert od[0x1800][1].default == 0x180 + node_id
        assert od[0x1014].default == 0x80 + node_id
        gear = od[0x6091][1].default / od[0x6091][2].default
        assert gear == pytest.approx(robot.gear_ratio[axis], rel=1e-4)
        assert od[0x608F][1].default == robot.encoder_counts[axis]
        rated_joint = od[0x6076].default / 1000.0 * robot.gear_ratio[axis]
        assert rated_joint == pytest.approx(robot.tau_rated[axis], rel=1e-3)
        kc = robot.gear_ratio[axis] * robot.encoder_counts[axis] / (2 * np.pi)
        assert od[0x607D][2].default / kc == pytest.approx(robot.q_max[axis], abs=1e-4)
        assert od[0x6076].default != generic[0x6076].default
    assert compared > 6 * 150


def test_vrc_drives_writes_eds_and_ends_at_until(tmp_path, capsys):
    code = cli.main(["drives", "--bus", "virtual:i15-cli-eds", "--eds-out", str(tmp_path),
                     "--until", "0.05", "--nodes", "21-26"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        f"puma560_node{n}.eds" for n in range(21, 27)]
    assert "drives served 0.05" in out
    od = canopen.import_od(str(tmp_path / "puma560_node23.eds"), 23)
    assert od[0x1400][1].default == 0x200 + 23


@pytest.mark.parametrize(("args", "message"), [
    (["--nodes", "1-3"], "--nodes: '1-3' gives 3 node IDs; the robot has 6 joints"),
    (["--nodes", "0-5"], "--nodes: node IDs must be 1..127, got 0"),
    (["--bus", "can0"], "--bus: unknown bus 'can0'"),
    (["--inject", "drive:9@1"], "--inject: no drive 9"),
    (["--sync-loss", "1"], "--sync-loss must be > 1 period"),
    (["--robot", "nosuchrobot"], "nosuchrobot"),
])
def test_bad_arguments_exit_2_naming_the_value(args, message, capsys):
    code = cli.main(["drives", "--bus", "virtual:i15-cli-bad", "--until", "0.01", *args])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert "Traceback" not in err


@pytest.mark.parametrize("text", ["drive:3", "warp:1@2", "drive:x@1", "tpdo:1@2:0x2310"])
def test_bad_injection_is_a_usage_error(text, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["drives", "--inject", text])
    assert e.value.code == 2
    assert "--inject" in capsys.readouterr().err
