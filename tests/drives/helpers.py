"""Shared fixtures for the drives tests: a decoupled fake arm, axis parameters and a tiny raw
CANopen master built from frames (independent of vrc's master)."""

from __future__ import annotations

import itertools
import math
import struct

import can
import numpy as np
from vrc.drives import AxisParams, DriveSystem, LockstepBus

_channel_ids = itertools.count()


class DecoupledArm:
    """n independent joints: J q̈ = τ − b q̇ (no gravity, no coupling): closed-form oracle."""

    def __init__(self, inertia, viscous=0.0):
        self.J = np.asarray(inertia, dtype=float)
        self.b = viscous

    def forward_dynamics(self, q, qd, tau):
        return (np.asarray(tau) - self.b * np.asarray(qd)) / self.J

    def mass_matrix(self, q):
        return np.diag(self.J)


def axis(**kw) -> AxisParams:
    """A plausible axis: gear 100, 4096 increments/turn, 1 N·m rated motor torque."""
    base = dict(
        gear_ratio=100.0,
        encoder_counts=4096,
        rated_torque=1.0,
        peak_torque=3.0,
        pos_kp=60.0,
        vel_kp=0.05,
        vel_ki=80.0,
        q_min=-3.0,
        q_max=3.0,
        max_motor_speed=300.0,
        following_error_window=0.5,
    )
    base.update(kw)
    return AxisParams(**base)


def robot_params(robot) -> list[AxisParams]:
    """AxisParams from a controller.model Robot (the composition root does the same)."""
    g = robot.gains
    return [
        AxisParams(
            gear_ratio=robot.gear_ratio[i],
            encoder_counts=int(robot.encoder_counts[i]),
            rated_torque=robot.tau_rated[i] / robot.gear_ratio[i],
            peak_torque=robot.tau_peak[i] / robot.gear_ratio[i],
            pos_kp=g.pos_kp[i],
            vel_kp=g.vel_kp[i],
            vel_ki=g.vel_ki[i],
            q_min=robot.q_min[i],
            q_max=robot.q_max[i],
            max_motor_speed=robot.qd_max[i] * robot.gear_ratio[i],
        )
        for i in range(robot.dof)
    ]


class RawMaster:
    """A minimal master speaking raw frames on a lock-step bus (SDO expedited, NMT, SYNC, PDO)."""

    def __init__(self, bus: LockstepBus):
        self.bus = bus
        self.rx: list[can.Message] = []
        bus.set_receive_callback(self.rx.append)

    def send(self, cob: int, data: bytes = b"") -> list[can.Message]:
        """Send one frame; returns the frames received in reaction (and clears the buffer)."""
        self.rx.clear()
        self.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
        out = list(self.rx)
        self.rx.clear()
        return out

    def nmt(self, command: int, node: int = 0) -> list[can.Message]:
        return self.send(0x000, bytes([command, node]))

    def sync(self) -> list[can.Message]:
        return self.send(0x080)

    def sdo_raw(self, node: int, data: bytes) -> bytes:
        replies = [m for m in self.send(0x600 + node, data) if m.arbitration_id == 0x580 + node]
        assert len(replies) == 1, replies
        return bytes(replies[0].data)

    def read(self, node: int, index: int, sub: int = 0, fmt: str = "<I") -> int:
        reply = self.sdo_raw(node, struct.pack("<BHB4x", 0x40, index, sub))
        if reply[0] == 0x80:
            raise SdoAbortError(struct.unpack_from("<I", reply, 4)[0])
        size = 4 - ((reply[0] >> 2) & 3)
        return struct.unpack(fmt, reply[4 : 4 + size].ljust(struct.calcsize(fmt), b"\0"))[0]

    def write(self, node: int, index: int, sub: int, value: int, fmt: str) -> None:
        payload = struct.pack("<" + fmt.lstrip("<"), value)
        cmd = 0x23 | ((4 - len(payload)) << 2)
        reply = self.sdo_raw(node, struct.pack("<BHB", cmd, index, sub) + payload.ljust(4, b"\0"))
        if reply[0] == 0x80:
            raise SdoAbortError(struct.unpack_from("<I", reply, 4)[0])
        assert reply[0] == 0x60

    def enable(self, node: int, mode: int) -> None:
        self.write(node, 0x6060, 0, mode, "b")
        for cw in (0x06, 0x07, 0x0F):
            self.write(node, 0x6040, 0, cw, "H")


class SdoAbortError(Exception):
    def __init__(self, code: int):
        super().__init__(f"abort 0x{code:08X}")
        self.code = code


def lockstep_system(params, dynamics, q0=None, **kw):
    """A DriveSystem on a fresh lock-step channel plus a RawMaster on the same channel."""
    name = f"test-{next(_channel_ids)}"
    drive_bus = LockstepBus(channel=name)
    master_bus = LockstepBus(channel=name)
    q0 = np.zeros(len(params)) if q0 is None else q0
    system = DriveSystem(drive_bus, params, dynamics, q0, **kw)
    master = RawMaster(master_bus)
    return system, master, drive_bus, master_bus


def counts(p: AxisParams, q: float) -> int:
    return round(q * p.gear_ratio * p.encoder_counts / (2 * math.pi))
