"""Frames sent without a python-can Message (LockstepFrame) look like one to every receiver, and
whoever can see a frame from outside (listeners, recv queues) gets a real can.Message."""

from __future__ import annotations

import itertools

import can
from vrc.drives.bus import LockstepBus, LockstepFrame, as_message
from vrc.drives.timing import BusTiming

_ids = itertools.count()


def test_a_lean_frame_reaches_callbacks_listeners_and_queues():
    channel = f"frames-{next(_ids)}"
    sender, callback_bus, queue_bus = (LockstepBus(channel=channel) for _ in range(3))
    sender.hub.configure_timing(BusTiming(nominal_bitrate=1_000_000, data_bitrate=5_000_000))
    seen_callback, seen_listener = [], []
    callback_bus.set_receive_callback(seen_callback.append)
    sender.hub.add_listener(seen_listener.append)
    try:
        sender.send_frame(0x181, b"\x01\x02\x03", fd=True)
        (cb,) = seen_callback
        assert cb.arbitration_id == 0x181 and bytes(cb.data) == b"\x01\x02\x03"
        assert cb.is_fd and cb.bitrate_switch and not cb.is_extended_id and cb.dlc == 3
        assert cb.timestamp > 0  # stamped by the timing model like any frame
        (logged,) = seen_listener
        assert type(logged) is can.Message
        assert logged.arbitration_id == 0x181 and logged.is_fd and logged.timestamp == cb.timestamp
        queued = queue_bus.recv(timeout=0)
        assert type(queued) is can.Message and bytes(queued.data) == b"\x01\x02\x03"
    finally:
        for bus in (sender, callback_bus, queue_bus):
            bus.shutdown()


def test_as_message_keeps_every_field():
    frame = LockstepFrame(0x1ABCDE, b"\xff" * 12, is_fd=True, is_extended_id=True, timestamp=1.5)
    msg = as_message(frame)
    assert (msg.arbitration_id, bytes(msg.data), msg.is_fd, msg.bitrate_switch,
            msg.is_extended_id, msg.timestamp, msg.dlc) == (
        0x1ABCDE, b"\xff" * 12, True, True, True, 1.5, 12)
    plain = can.Message(arbitration_id=1, data=b"")
    assert as_message(plain) is plain
