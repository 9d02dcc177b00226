"""The start-up's SDO configuration: the master's lean lock-step path against canopen's
``SdoClient`` (``MasterConfig.sdo_reference``), the reference.

Oracles from outside the lean path: canopen's own client on the same drives (frames with id,
data and time stamp; a ``can.Logger`` file byte for byte; the error it leads to), abort and
request frames packed by hand from CiA 301, and a drive system whose PDOs and dispatch are
rebuilt at every write (the eager way) for the drives' lazy compile.
"""

from __future__ import annotations

import struct

import can
import pytest
from canopen.sdo.client import SdoClient
from vrc.controller.master import BootError, CanopenMaster, ConfigurationError, MasterState
from vrc.controller.master.lean_sdo import LockstepSdo
from vrc.controller.model import load_robot
from vrc.controller.servo import ControlLaw, JointReference
from vrc.controller.sim import ServoSim
from vrc.drives.cia402 import SdoAbortCode
from vrc.drives.node import DriveNode
from vrc.drives.sdo import SdoAbort
from vrc.drives.system import DriveSystem

LAWS = [ControlLaw.DECENTRALIZED, ControlLaw.FEEDFORWARD, ControlLaw.COMPUTED_TORQUE]


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


def _start(robot, law, reference: bool, listeners=(), **overrides):
    """A started ServoSim and every frame of its start-up (id, data, time stamp s)."""
    frames = []
    sim = ServoSim(robot, law, master_overrides={"sdo_reference": reference, **overrides},
                   listeners=[lambda m: frames.append((m.arbitration_id, bytes(m.data),
                                                       m.timestamp)), *listeners])
    sim.start((robot.q_min + robot.q_max) / 2)
    return sim, frames


def _drive_state(sim):
    """Every node's object values, CiA 402 state, NMT state and compiled PDOs."""
    return [(dict(node.values), node.state, node.nmt_state,
             [(p.cob_id, p.valid, p.trans_type, p.keys, p.packer.format, p.pending, p.sync_count)
              for p in node.rpdos + node.tpdos]) for node in sim.system.nodes]


def _counting_requests(monkeypatch):
    calls = []
    real = SdoClient.request_response

    def counting(self, request):
        calls.append(bytes(request))
        return real(self, request)

    monkeypatch.setattr(SdoClient, "request_response", counting)
    return calls


@pytest.mark.parametrize("law", LAWS)
def test_start_up_frames_and_drives_equal_on_both_sdo_paths(puma, law, monkeypatch):
    calls = _counting_requests(monkeypatch)
    lean, lean_frames = _start(puma, law, reference=False)
    lean_calls = len(calls)
    ref, ref_frames = _start(puma, law, reference=True)
    try:
        assert lean_calls == 0  # the lean path did the transfers ...
        assert len(calls) >= 200  # ... and the reference all of them through canopen
        sdo = [f for f in lean_frames if 0x581 <= f[0] <= 0x67F]
        assert len(sdo) == 2 * len(calls)  # each request and its answer
        assert lean_frames == ref_frames  # id, data and time stamp, in order
        assert _drive_state(lean) == _drive_state(ref)
        assert lean.master.state is ref.master.state is MasterState.RUNNING
        assert lean.master.bus_idle_at == ref.master.bus_idle_at
    finally:
        lean.close()
        ref.close()


def test_the_can_log_of_a_start_up_is_byte_identical(puma, tmp_path):
    logs = []
    for reference in (False, True):
        path = tmp_path / f"start-{reference}.log"
        logger = can.Logger(str(path))
        sim, _ = _start(puma, ControlLaw.DECENTRALIZED, reference, listeners=[logger])
        hold = JointReference(sim.system.q, sim.system.qd * 0, sim.system.qd * 0)
        for _ in range(10):  # and some cyclic traffic after it
            sim.cycle(hold, hold)
        sim.close()
        logger.stop()
        logs.append(path.read_bytes())
    assert len(logs[0].splitlines()) > 400
    assert logs[0] == logs[1]


def test_expedited_request_bytes_are_cia301_ones(puma):
    sim, frames = _start(puma, ControlLaw.DECENTRALIZED, reference=False)
    sim.close()
    # 0x6060 (INTEGER8) = 8 to node 1: ccs 1, expedited, size indicated, 3 bytes unused
    assert (0x601, bytes([0x2F, 0x60, 0x60, 0x00, 8, 0, 0, 0])) in [f[:2] for f in frames]
    # 0x1006 (UNSIGNED32) = 4000 µs to node 6
    assert (0x606, bytes([0x23, 0x06, 0x10, 0x00]) + (4000).to_bytes(4, "little")) in \
        [f[:2] for f in frames]
    # the read of 0x6502 and the drive's expedited answer (CSP, CSV and CST supported)
    at = [f[:2] for f in frames].index((0x603, bytes([0x40, 0x02, 0x65, 0, 0, 0, 0, 0])))
    assert frames[at + 1][:2] == (0x583, bytes([0x43, 0x02, 0x65, 0]) + (0x380).to_bytes(
        4, "little"))


def _refusing(monkeypatch, node_id: int, index: int, sub: int) -> None:
    real = DriveNode.sdo_write

    def refuse(self, i, s, data, size_known):
        if self.node_id == node_id and (i, s) == (index, sub):
            raise SdoAbort(SdoAbortCode.VALUE_RANGE)
        return real(self, i, s, data, size_known)

    monkeypatch.setattr(DriveNode, "sdo_write", refuse)


@pytest.mark.parametrize("reference", [False, True])
def test_an_abort_during_configuration_names_node_object_and_code(puma, monkeypatch, reference):
    _refusing(monkeypatch, 2, 0x607D, 2)
    frames = []
    sim = ServoSim(puma, ControlLaw.DECENTRALIZED, master_overrides={"sdo_reference": reference},
                   listeners=[lambda m: frames.append((m.arbitration_id, bytes(m.data)))])
    with pytest.raises(ConfigurationError,
                       match=r"^node 2: SDO write 0x607d:2 = -?\d+ refused: value range "
                             r"\(0x06090030\)$"):
        sim.start((puma.q_min + puma.q_max) / 2)
    sim.close()
    # the drive's abort answer (CiA 301: scs 4, index, sub, code) ends the configuration
    assert frames[-1] == (0x582, struct.pack("<BHBI", 0x80, 0x607D, 2, 0x06090030))


def test_an_abort_leaves_the_same_frames_on_both_paths(puma, monkeypatch):
    _refusing(monkeypatch, 4, 0x1A00, 1)
    seen = []
    for reference in (False, True):
        frames = []
        sim = ServoSim(puma, ControlLaw.DECENTRALIZED,
                       master_overrides={"sdo_reference": reference},
                       listeners=[lambda m, f=frames: f.append((m.arbitration_id, bytes(m.data),
                                                                m.timestamp))])
        with pytest.raises(ConfigurationError) as err:
            sim.start((puma.q_min + puma.q_max) / 2)
        sim.close()
        seen.append((frames, str(err.value)))
    assert seen[0] == seen[1]
    assert "node 4: SDO write 0x1a00:1" in seen[0][1]


def _silent_after_boot(monkeypatch, node_id: int) -> None:
    """Node ``node_id`` boots, then goes silent; canopen's client does not wait (its answer
    would be in its queue already on the lock-step bus)."""
    real = CanopenMaster.boot

    def boot(self):
        real(self)
        self._drives.kill_node(node_id)
        for client in self.sdo_clients.values():
            client.RESPONSE_TIMEOUT = 0.0

    monkeypatch.setattr(CanopenMaster, "boot", boot)


def test_a_silent_node_is_a_boot_error_with_canopens_timeout_abort(puma, monkeypatch):
    _silent_after_boot(monkeypatch, 3)
    seen = []
    for reference in (False, True):
        frames = []
        sim = ServoSim(puma, ControlLaw.DECENTRALIZED,
                       master_overrides={"sdo_reference": reference},
                       listeners=[lambda m, f=frames: f.append((m.arbitration_id, bytes(m.data),
                                                                m.timestamp))])
        with pytest.raises(BootError, match=r"node 3: no SDO answer reading 0x6502:0 "
                                            r"\(No SDO response received\)") as err:
            sim.start((puma.q_min + puma.q_max) / 2)
        sim.close()
        seen.append((frames, str(err.value)))
    assert seen[0] == seen[1]
    # the upload request, then the client's abort "SDO protocol timed out" (0x05040000)
    assert [f[:2] for f in seen[0][0][-2:]] == [
        (0x603, bytes([0x40, 0x02, 0x65, 0, 0, 0, 0, 0])),
        (0x603, struct.pack("<BHBI", 0x80, 0, 0, 0x05040000))]


def test_segmented_upload_and_a_long_download_match_canopen(puma):
    sim, _ = _start(puma, ControlLaw.DECENTRALIZED, reference=False)
    try:
        master = sim.master
        lean = LockstepSdo(master.bus, master.sdo_clients)
        master._lean_sdo = lean  # (the master routes the answers to this one now)
        frames = []
        sim.system.bus.hub.add_listener(lambda m: frames.append((m.arbitration_id,
                                                                 bytes(m.data))))
        name = lean.upload(5, 0x1008, 0)  # VISIBLE_STRING: a segmented upload
        lean_frames, frames[:] = list(frames), []
        assert name == master.sdo_clients[5][0x1008].raw == "vrc emulated CiA 402 servo"
        assert lean_frames == frames and len(frames) == 2 + 2 * 4  # 26 bytes, 7 a segment
        # a value canopen would not send expedited: left to canopen's client, nothing sent
        frames.clear()
        assert lean.download(5, 0x1008, 0, "too long for 4 bytes") is False
        assert frames == []
    finally:
        sim.close()


def _eager(monkeypatch):
    """Drives that compile a PDO and derive the dispatch at every write (the way before):
    the dispatch derived at once, which reads (and so compiles) every written PDO."""

    def rebuild(self):
        if self._ready:
            self._rebuild()

    monkeypatch.setattr(DriveSystem, "rebuild_dispatch", rebuild)


def _run_and_record(puma, law):
    sim, frames = _start(puma, law, reference=False)
    hold = JointReference(sim.system.q, sim.system.qd * 0, sim.system.qd * 0)
    for _ in range(25):
        sim.cycle(hold, hold)
    table = {cob: len(h) for cob, h in sim.system._dispatch.items()}
    out = (frames, _drive_state(sim), table, sim.system.direct_receivers(),
           sim.system.direct_tpdo_layout(), sim.system.direct_static)
    sim.close()
    return out


@pytest.mark.parametrize("law", [ControlLaw.DECENTRALIZED, ControlLaw.COMPUTED_TORQUE])
def test_lazy_pdo_compile_and_dispatch_equal_the_eager_ones(puma, law, monkeypatch):
    lazy = _run_and_record(puma, law)
    with monkeypatch.context() as m:
        _eager(m)
        eager = _run_and_record(puma, law)
    assert lazy == eager
    assert len(lazy[0]) > 500 and lazy[5]  # frames seen, the direct exchange possible


class _Store:
    """The object access of a bare SDO server: a dict of raw values (U32)."""

    def __init__(self):
        self.values = {(0x6065, 0): 7}

    def sdo_read(self, index, sub):
        return self.values[(index, sub)].to_bytes(4, "little")

    def sdo_write(self, index, sub, data, size_known):
        self.values[(index, sub)] = int.from_bytes(data, "little")


def test_an_answer_from_another_threads_sender_is_waited_for():
    import threading

    from vrc.drives import LockstepBus
    from vrc.drives.eds import load_od
    from vrc.drives.sdo import SdoServer

    master_bus = LockstepBus(channel="lean-sdo-threaded")
    server_bus = LockstepBus(channel="lean-sdo-threaded")  # read with recv, in its thread
    client = SdoClient(0x605, 0x585, load_od(5))
    client.RESPONSE_TIMEOUT = 10.0  # (the bound: the answer comes as soon as the thread runs)
    lean = LockstepSdo(master_bus, {5: client})
    master_bus.set_receive_callback(
        lambda m: lean.on_reply(m.data) if m.arbitration_id == lean.expect else None)
    store = _Store()
    server = SdoServer(store)
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            msg = server_bus.recv(timeout=0.05)
            if msg is not None and msg.arbitration_id == 0x605:
                server_bus.send(can.Message(arbitration_id=0x585, data=server.handle(msg.data),
                                            is_extended_id=False))

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        assert lean.download(5, 0x6065, 0, 1234) is True
        assert store.values[(0x6065, 0)] == 1234
        assert lean.upload(5, 0x6065, 0) == 1234
    finally:
        stop.set()
        thread.join()
        master_bus.shutdown()
        server_bus.shutdown()
