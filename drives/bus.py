"""Deterministic lock-step in-process CAN bus (python-can interface ``lockstep``).

All :class:`LockstepBus` instances with the same channel name share one :class:`LockstepChannel`
(the hub). ``send()`` hands the frame to every other bus on the channel before it returns — the
same :class:`can.Message` object to all of them (no per-receiver copies; receivers must not mutate
it). Frames sent from inside a delivery (a drive answering a SYNC or an SDO request) are queued and
delivered in order after the current one, so the order of events is exact and reproducible.

Frames the emulation itself produces (drives, the lock-step master) travel as
:class:`LockstepFrame`, a six-field record with the attributes of :class:`can.Message` that
receivers read; a real python-can ``Message`` is built from it only where one is seen: for
listeners (a ``can.Logger``, a user's tap) and for buses read with ``recv``. That saves building
a ``Message`` (about fifteen attributes and their checks) for each of the ~13 frames per cycle.

Time is virtual: the hub's ``time`` is set by whoever owns the clock (``DriveSystem.advance``).
With a timing model configured, each frame is stamped with the moment its last bit leaves the
bus, frames being serialised back to back, and each SYNC-to-SYNC cycle's busy time is recorded.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
from vrc.drives.cia402 import COB_SYNC
from vrc.drives.timing import BusTiming, FrameSpec, frame_bits, frame_time

Listener = Callable[[can.Message], Any]


class LockstepFrame:
    """A CAN frame on a lock-step channel: what receivers read of a :class:`can.Message`
    (``arbitration_id``, ``data``, ``timestamp`` s, ``is_fd``, ``bitrate_switch``,
    ``is_extended_id``, ``dlc``); :meth:`to_message` builds the python-can object."""

    __slots__ = ("arbitration_id", "bitrate_switch", "data", "is_extended_id", "is_fd",
                 "timestamp")
    is_error_frame = False
    is_remote_frame = False
    is_rx = True
    channel = None

    def __init__(self, arbitration_id: int, data: bytes, is_fd: bool = False,
                 is_extended_id: bool = False, timestamp: float = 0.0) -> None:
        self.arbitration_id = arbitration_id
        self.data = data
        self.is_fd = is_fd
        self.bitrate_switch = is_fd
        self.is_extended_id = is_extended_id
        self.timestamp = timestamp

    @property
    def dlc(self) -> int:
        """Payload length in bytes (as python-can reports it)."""
        return len(self.data)

    def to_message(self) -> can.Message:
        """The same frame as a python-can message."""
        return can.Message(arbitration_id=self.arbitration_id, data=self.data,
                           is_extended_id=self.is_extended_id, is_fd=self.is_fd,
                           bitrate_switch=self.bitrate_switch, timestamp=self.timestamp,
                           check=False)

    def __repr__(self) -> str:
        return f"LockstepFrame(0x{self.arbitration_id:03X}, {bytes(self.data).hex()})"


def as_message(msg: can.Message | LockstepFrame) -> can.Message:
    """``msg`` as a python-can message (converted if it is a :class:`LockstepFrame`)."""
    return msg.to_message() if type(msg) is LockstepFrame else msg


@dataclass(frozen=True)
class CycleStats:
    """Traffic of one SYNC-to-SYNC cycle as seen by the hub."""

    frames: int
    bits: int
    busy_s: float
    period_s: float

    @property
    def load(self) -> float:
        """Busy time over the cycle period (0 if the period is not known)."""
        return self.busy_s / self.period_s if self.period_s > 0 else 0.0


class LockstepChannel:
    """The shared medium of one channel: attached buses, listeners, clock and statistics."""

    def __init__(self, name: object = "lockstep") -> None:
        self.name = name
        self.buses: list[LockstepBus] = []
        self.listeners: list[Listener] = []
        self.time = 0.0  # virtual seconds, set by the clock owner
        self.timing: BusTiming | None = None
        self.sync_cob_id = COB_SYNC
        self.frames_total = 0
        self.cycle_stats: CycleStats | None = None
        self.max_load = 0.0
        self._pending: deque[tuple[can.Message, LockstepBus | None]] = deque()
        self._dispatching = False
        self._lock = threading.RLock()
        self._cursor = 0.0  # when the bus becomes idle (timing model)
        self._cycle_start: float | None = None
        self._cycle_frames = 0
        self._cycle_bits = 0
        self._cycle_busy = 0.0
        self._time_cache: dict[tuple[int, bool, bool, bool], tuple[float, int]] = {}

    # -- configuration ----------------------------------------------------------------------
    def configure_timing(self, timing: BusTiming | None) -> None:
        """Stamp frames with serialised bit times of ``timing`` and record cycle loads."""
        self.timing = timing
        self._time_cache.clear()

    def add_listener(self, listener: Listener) -> None:
        """Call ``listener(msg)`` for every frame (e.g. a ``can.Logger``); synchronous."""
        self.listeners.append(listener)

    def remove_listener(self, listener: Listener) -> None:
        """Stop calling ``listener``."""
        self.listeners.remove(listener)

    # -- traffic ----------------------------------------------------------------------------
    def _frame_cost(self, msg: can.Message) -> tuple[float, int]:
        key = (msg.dlc, msg.is_fd, msg.bitrate_switch, msg.is_extended_id)
        cost = self._time_cache.get(key)
        if cost is None:
            assert self.timing is not None
            n = len(msg.data) if msg.data is not None else 0
            spec = FrameSpec(n, fd=msg.is_fd, brs=msg.bitrate_switch, extended=msg.is_extended_id)
            bits = frame_bits(n, msg.is_fd, msg.bitrate_switch, msg.is_extended_id).total
            cost = (frame_time(spec, self.timing), bits)
            self._time_cache[key] = cost
        return cost

    def submit(self, msg: can.Message, sender: LockstepBus | None) -> None:
        """Put ``msg`` on the wire; delivered to every bus but ``sender`` (unless it echoes)."""
        with self._lock:
            self.frames_total += 1
            is_sync = msg.arbitration_id == self.sync_cob_id and not msg.is_extended_id
            if self.timing is not None:
                self._time_frame(msg, is_sync)
            else:
                msg.timestamp = self.time
                if is_sync:
                    self._close_cycle(self.time)
                self._cycle_frames += 1
            self._pending.append((msg, sender))
            if not self._dispatching:  # (else the outer delivery delivers it, in order)
                self._drain()

    def submit_many(self, frames: list, sender: LockstepBus | None) -> None:
        """Put ``frames`` on the wire one after the other: exactly what as many :meth:`submit`
        calls do (same time stamps, statistics and delivery order: each frame is delivered,
        with whatever its receivers send in answer, before the next one is timed), in one call
        (the drives' TPDO burst and the master's RPDOs of a cycle)."""
        if self.timing is None or self.listeners:  # the general path, frame by frame
            for frame in frames:
                self.submit(frame, sender)
            return
        with self._lock:
            if self._dispatching:  # sent from inside a delivery: timed now, delivered in order
                self._account_many(frames, sender)
                return
            targets = [bus for bus in self.buses
                       if bus is not sender or bus.receive_own_messages]
            sync = self.sync_cob_id
            for index, msg in enumerate(frames):
                self.frames_total += 1
                self._time_frame(msg, msg.arbitration_id == sync and not msg.is_extended_id)
                self._dispatching = True
                try:
                    for bus in targets:
                        bus._deliver(msg)
                    self._deliver_pending()  # answers sent during that delivery, in order
                finally:
                    self._dispatching = False
                if self.listeners:  # added by a receiver: the rest goes the general way
                    for frame in frames[index + 1:]:
                        self.submit(frame, sender)
                    return

    def _account_many(self, frames: list, sender: LockstepBus | None) -> None:
        """Time and count ``frames`` as :meth:`submit` does, and queue them for delivery."""
        sync = self.sync_cob_id
        pending = self._pending
        for msg in frames:
            self.frames_total += 1
            self._time_frame(msg, msg.arbitration_id == sync and not msg.is_extended_id)
            pending.append((msg, sender))

    def _time_frame(self, msg, is_sync: bool) -> None:
        """Stamp ``msg`` with the end of its transmission under the timing model (it starts when
        the bus is free) and add it to the cycle statistics; a SYNC first closes the cycle."""
        duration, bits = self._frame_cost(msg)
        start = self._cursor if self._cursor > self.time else self.time
        if is_sync:
            self._close_cycle(start)
        self._cursor = start + duration
        msg.timestamp = self._cursor
        self._cycle_frames += 1
        self._cycle_bits += bits
        self._cycle_busy += duration

    # -- the direct exchange (frames that are timed and counted but not built) ---------------
    def frame_cost(self, cob_id: int, size: int, fd: bool) -> tuple[float, int]:
        """(duration s, bits) of a standard-id frame of ``size`` bytes under the timing model
        ((0.0, 0) without one): what :meth:`account` adds per frame."""
        if self.timing is None:
            return 0.0, 0
        return self._frame_cost(LockstepFrame(cob_id, bytes(size), fd, cob_id > 0x7FF))

    def direct_ok(self, count: int) -> bool:
        """Frames may skip delivery: exactly ``count`` buses on the channel, no listener, and
        not inside a delivery (the direct exchange of a master and its drives, who then hand
        each other the values; see ``CanopenMaster.attach_drives``)."""
        return not self.listeners and not self._dispatching and len(self.buses) == count

    def account(self, costs: tuple, sync: bool = False) -> float:
        """Time and count frames of ``costs`` ((duration, bits) each, :meth:`frame_cost`) as
        :meth:`submit` does, one after the other, without delivering them (the direct exchange:
        sender and receiver pass the values themselves). ``sync``: the first one is a SYNC,
        which closes the cycle statistics. Returns the last frame's time stamp (s)."""
        with self._lock:
            self.frames_total += len(costs)
            now = self.time
            if self.timing is None:
                if sync:
                    self._close_cycle(now)
                self._cycle_frames += len(costs)
                return now
            # back to back: the first frame starts when the bus is free, the others after it
            cursor = self._cursor if self._cursor > now else now
            if sync:
                self._close_cycle(cursor)
            busy, bits = self._cycle_busy, self._cycle_bits
            for duration, size in costs:  # (the same additions, in the same order, as submit)
                cursor += duration
                busy += duration
                bits += size
            self._cursor = cursor
            self._cycle_busy, self._cycle_bits = busy, bits
            self._cycle_frames += len(costs)
            return cursor

    def deferred(self, work: Callable[[], Any]) -> Any:
        """Run ``work()`` as if inside a frame's delivery: frames it sends are timed at once and
        delivered, in order, when it returns (as a drive's answers to a SYNC are)."""
        with self._lock:
            self._dispatching = True
            try:
                result = work()
            finally:
                self._dispatching = False
            if self._pending:
                self._drain()
            return result

    def _drain(self) -> None:
        """Deliver the queued frames (and whatever their receivers send meanwhile), in order."""
        self._dispatching = True
        try:
            self._deliver_pending()
        finally:
            self._dispatching = False

    def _deliver_pending(self) -> None:
        """Deliver the queued frames, and the frames their receivers queue meanwhile, in order,
        to every bus but each one's sender (unless it echoes) and to the listeners."""
        pending = self._pending
        while pending:
            frame, src = pending.popleft()
            for bus in self.buses:
                if bus is not src or bus.receive_own_messages:
                    bus._deliver(frame)
            if self.listeners:
                seen = as_message(frame)
                for listener in self.listeners:
                    listener(seen)

    def _close_cycle(self, sync_time: float) -> None:
        if self._cycle_start is not None:
            period = sync_time - self._cycle_start
            stats = CycleStats(self._cycle_frames, self._cycle_bits, self._cycle_busy, period)
            self.cycle_stats = stats
            if stats.load > self.max_load:
                self.max_load = stats.load
        self._cycle_start = sync_time
        self._cycle_frames = 0
        self._cycle_bits = 0
        self._cycle_busy = 0.0


_channels: dict[object, LockstepChannel] = {}
_channels_lock = threading.Lock()


def get_channel(name: object) -> LockstepChannel:
    """The hub of channel ``name`` (created on first use)."""
    with _channels_lock:
        hub = _channels.get(name)
        if hub is None:
            hub = _channels[name] = LockstepChannel(name)
        return hub


class LockstepBus(can.BusABC):
    """A python-can bus on an in-process lock-step channel (interface name ``lockstep``).

    Receive either through :meth:`set_receive_callback` (synchronous, no queue) or by polling
    ``recv(timeout=0)``; ``recv`` with a positive timeout waits for another thread's frames.
    """

    def __init__(
        self,
        channel: object = "lockstep",
        can_filters: Any = None,
        receive_own_messages: bool = False,
        hub: LockstepChannel | None = None,
        fd: bool = True,
        **kwargs: object,
    ) -> None:
        self.hub = hub if hub is not None else get_channel(channel)
        self.channel_info = f"lockstep channel {self.hub.name!r}"
        self.receive_own_messages = receive_own_messages
        self._queue: deque[can.Message] = deque()
        self._callback: Listener | None = None
        self._cond = threading.Condition()
        self._waiting = 0
        self._can_protocol = can.CanProtocol.CAN_FD if fd else can.CanProtocol.CAN_20
        with self.hub._lock:
            self.hub.buses.append(self)
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    def set_receive_callback(self, callback: Listener | None) -> None:
        """Deliver frames by calling ``callback(msg)`` instead of queueing (None: queue again)."""
        self._callback = callback

    def _deliver(self, msg: can.Message) -> None:
        if self._callback is not None:
            if self._filters is None or self._matches_filters(msg):
                self._callback(msg)
            return
        self._queue.append(as_message(msg))
        if self._waiting:
            with self._cond:
                self._cond.notify_all()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Put ``msg`` on the channel; every receiver has it when this returns."""
        if self._is_shutdown:
            raise can.CanOperationError("bus is shut down")
        self.hub.submit(msg, self)

    def send_many(self, frames: list) -> None:
        """Send ``frames`` (python-can messages or :class:`LockstepFrame`) in order, as that many
        :meth:`send` calls would (:meth:`LockstepChannel.submit_many`)."""
        if self._is_shutdown:
            raise can.CanOperationError("bus is shut down")
        self.hub.submit_many(frames, self)

    def send_frame(self, cob_id: int, data: bytes, fd: bool = False) -> None:
        """Send a frame built without a python-can message (see :class:`LockstepFrame`)."""
        if self._is_shutdown:
            raise can.CanOperationError("bus is shut down")
        self.hub.submit(LockstepFrame(cob_id, data, fd, cob_id > 0x7FF), self)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        queue = self._queue
        if queue:
            return queue.popleft(), False
        if timeout is not None and timeout <= 0:
            return None, False
        with self._cond:
            self._waiting += 1
            try:
                self._cond.wait_for(lambda: bool(queue), timeout)
            finally:
                self._waiting -= 1
        return (queue.popleft(), False) if queue else (None, False)

    @property
    def pending(self) -> int:
        """Number of queued received frames."""
        return len(self._queue)

    def shutdown(self) -> None:
        """Detach from the channel (the channel is forgotten when its last bus leaves)."""
        if self._is_shutdown:
            return
        super().shutdown()
        with self.hub._lock:
            if self in self.hub.buses:
                self.hub.buses.remove(self)
        with _channels_lock:
            if not self.hub.buses and _channels.get(self.hub.name) is self.hub:
                del _channels[self.hub.name]


def accounting_state(hub: LockstepChannel) -> list:
    """The hub's timing and statistics as the numbers :func:`vrc.drives.kernel.run_cycles`
    carries on (rows ``kernel.HUB_*``; a cycle not yet started is NaN)."""
    start = hub._cycle_start
    return [hub._cursor, float("nan") if start is None else start, hub._cycle_frames,
            hub._cycle_bits, hub._cycle_busy, hub.frames_total, hub.max_load, 0.0, 0.0, 0.0, 0.0,
            0.0, 0.0]


def set_accounting_state(hub: LockstepChannel, values: list) -> None:
    """Store what :func:`vrc.drives.kernel.run_cycles` left (see :func:`accounting_state`):
    the same numbers the frame-by-frame accounting would hold (counts as ints)."""
    (cursor, start, frames, bits, busy, total, max_load, _stamp, s_frames, s_bits, s_busy,
     s_period, closed) = values
    hub._cursor = cursor
    hub._cycle_start = None if start != start else start
    hub._cycle_frames, hub._cycle_bits, hub._cycle_busy = int(frames), int(bits), busy
    hub.frames_total = int(total)
    hub.max_load = max_load
    if closed:
        hub.cycle_stats = CycleStats(int(s_frames), int(s_bits), s_busy, s_period)
