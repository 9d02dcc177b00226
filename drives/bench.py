"""Per-cycle cost of the drives + plant in lock-step (for ``vrc bench`` and the report).

A minimal frame-level master (no servo law) streams SYNC + one RPDO per axis; the cost of each
part of a cycle is timed with ``time.perf_counter`` (the only wall-clock use in drives, and it
only measures). The arm's dynamics are passed in (drives imports nothing of the project).
"""

from __future__ import annotations

import itertools
import statistics
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass

import can
import numpy as np
from vrc.drives.axis import AxisParams
from vrc.drives.bus import LockstepBus
from vrc.drives.cia402 import OpMode
from vrc.drives.plant import ArmDynamics
from vrc.drives.system import DriveSystem

_ids = itertools.count()
_SDO = struct.Struct("<BHB")


@dataclass(frozen=True)
class DriveBench:
    """Wall-clock figures per bus cycle, µs (p50 of the measured cycles)."""

    mode: str
    period_s: float
    inner_rate_hz: float
    cycles: int
    sync_us: float  # SYNC: RPDO latch, state sampling, 6 TPDOs on the bus
    rpdo_us: float  # receiving the axes' RPDOs
    advance_us: float  # inner loops + plant for one period
    total_us: float

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall second of the drives + plant alone."""
        return self.period_s / (self.total_us * 1e-6)


def bench_drives(
    dynamics: ArmDynamics,
    params: Sequence[AxisParams],
    q0: np.ndarray,
    mode: OpMode = OpMode.CSP,
    period_s: float = 0.004,
    inner_rate_hz: float = 4000.0,
    cycles: int = 250,
    can_fd: bool = False,
) -> DriveBench:
    """Run ``cycles`` lock-step cycles holding ``q0`` (CSP) or zero torque offset on gravity
    (CST with the hold torque 0) and time each part."""
    name = f"bench-{next(_ids)}"
    drive_bus, master_bus = LockstepBus(channel=name), LockstepBus(channel=name)
    try:
        system = DriveSystem(
            drive_bus, params, dynamics, q0, inner_rate_hz=inner_rate_hz, can_fd=can_fd
        )
        rx: list[can.Message] = []
        master_bus.set_receive_callback(rx.append)
        n = len(params)
        system.power_on()

        def send(cob: int, data: bytes) -> None:
            master_bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))

        send(0, b"\x01\x00")
        period_ms = round(period_s * 1000)
        rpdo = 1 if mode is OpMode.CSP else 2
        for node in range(1, n + 1):
            send(0x600 + node, _SDO.pack(0x2F, 0x60C2, 1) + bytes([period_ms, 0, 0, 0]))
            if rpdo == 2:  # CST: RPDO2 (CW + target torque) instead of RPDO1
                for cob_index, value in ((0x1400, 0x80000200 + node), (0x1401, 0x300 + node)):
                    send(0x600 + node, _SDO.pack(0x23, cob_index, 1) + value.to_bytes(4, "little"))
            send(0x600 + node, _SDO.pack(0x2F, 0x6060, 0) + bytes([int(mode), 0, 0, 0]))
            for cw in (6, 7, 15):
                send(0x600 + node, _SDO.pack(0x2B, 0x6040, 0) + bytes([cw, 0, 0, 0]))
        targets = system.scaling.to_counts(q0).tolist()
        sync = can.Message(arbitration_id=0x80, data=b"", is_extended_id=False)
        payloads = [
            struct.pack("<Hih", 15, int(t), 0) if rpdo == 1 else struct.pack("<Hh", 15, 0)
            for t in targets
        ]
        cobs = [(0x100 + 0x100 * rpdo) + k for k in range(1, n + 1)]
        t_sync, t_rpdo, t_adv = [], [], []
        clock = time.perf_counter
        for _ in range(cycles):
            rx.clear()
            t0 = clock()
            master_bus.send(sync)
            t1 = clock()
            for cob, data in zip(cobs, payloads, strict=True):
                master_bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
            t2 = clock()
            system.advance(period_s)
            t3 = clock()
            t_sync.append(t1 - t0)
            t_rpdo.append(t2 - t1)
            t_adv.append(t3 - t2)
        med = statistics.median
        parts = [med(t) * 1e6 for t in (t_sync, t_rpdo, t_adv)]
        return DriveBench(mode.name, period_s, inner_rate_hz, cycles, *parts, sum(parts))
    finally:
        drive_bus.shutdown()
        master_bus.shutdown()
