"""The lock-step bus: python-can interface, delivery semantics, timing stamps, logging."""

import can
import pytest
from vrc.drives import BusTiming, LockstepBus


def _msg(cob, data=b""):
    return can.Message(arbitration_id=cob, data=data, is_extended_id=False)


@pytest.fixture
def buses():
    made = []

    def make(n, channel):
        for _ in range(n):
            made.append(can.Bus(interface="lockstep", channel=channel))
        return made[-n:]

    yield make
    for b in made:
        b.shutdown()


def test_registered_as_python_can_interface(buses):
    (bus,) = buses(1, "iface")
    assert isinstance(bus, LockstepBus)


def test_every_other_bus_gets_the_same_object_before_send_returns(buses):
    a, b, c = buses(3, "share")
    got_b = []
    b.set_receive_callback(got_b.append)
    m = _msg(0x123, b"\x01")
    a.send(m)
    assert got_b == [m] and got_b[0] is m  # no per-receiver copy
    assert c.recv(timeout=0) is m  # queued receiver
    assert c.recv(timeout=0) is None
    assert a.recv(timeout=0) is None  # no echo to the sender by default


def test_reentrant_sends_are_delivered_in_causal_order(buses):
    a, b, c = buses(3, "order")
    seen = []

    def responder(msg):
        if msg.arbitration_id == 0x80:
            b.send(_msg(0x181))
            b.send(_msg(0x182))

    b.set_receive_callback(responder)
    c.set_receive_callback(lambda m: seen.append(m.arbitration_id))
    a.send(_msg(0x80))
    a.send(_msg(0x201))
    assert seen == [0x80, 0x181, 0x182, 0x201]


def test_channels_are_isolated(buses):
    (a,) = buses(1, "iso-a")
    (b,) = buses(1, "iso-b")
    a.send(_msg(1))
    assert b.recv(timeout=0) is None


def test_timestamps_serialise_frames_at_their_bit_time(buses):
    a, b = buses(2, "timed")
    hub = a.hub
    hub.configure_timing(BusTiming(1_000_000))
    hub.time = 1.0
    a.send(_msg(0x80))
    a.send(_msg(0x181, bytes(8)))
    m1, m2 = b.recv(0), b.recv(0)
    assert m1.timestamp == pytest.approx(1.0 + 55e-6)  # SYNC: 55 bits worst case
    assert m2.timestamp == pytest.approx(1.0 + 55e-6 + 135e-6)
    hub.time = 1.004
    a.send(_msg(0x80))
    stats = hub.cycle_stats
    assert stats.frames == 2 and stats.bits == 190
    assert stats.period_s == pytest.approx(0.004)
    assert stats.load == pytest.approx(190e-6 / 0.004)


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_traffic_logging_with_python_can_logger(buses, tmp_path, suffix):
    a, _ = buses(2, f"log{suffix}")
    path = tmp_path / f"trace{suffix}"
    logger = can.Logger(str(path))
    a.hub.add_listener(logger)
    frames = [_msg(0x80), _msg(0x181, b"\x40\x02\0\0\0\0\0\0"), _msg(0x601, bytes(range(8)))]
    for f in frames:
        a.send(f)
    logger.stop()
    back = list(can.LogReader(str(path)))
    assert [(m.arbitration_id, bytes(m.data)) for m in back] == [
        (f.arbitration_id, bytes(f.data)) for f in frames
    ]
