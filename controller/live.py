"""The servo layer on a live, threaded python-can bus (``virtual``, or ``socketcan`` on a vcan
or real CAN channel), for `vrc run --bus …` and the pendant.

Same interface as :class:`controller.sim.ServoSim` (``start``, ``cycle``, ``close``,
``system``, ``master``, leads), but the drives run in their Notifier thread and advance their
plant on every SYNC, and :meth:`LiveServo.cycle` is paced by the wall clock: this is the
real-time pacer at the edge of DESIGN.md "Time". The simulated time is counted in SYNCs, so a
missed deadline delays the motion instead of making the reference jump; missed deadlines and
the cycle jitter are counted.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np
from vrc.controller.master import CanopenMaster, MasterConfig, MasterState
from vrc.controller.servo import ControlLaw, JointReference, ServoError, SetpointKind
from vrc.controller.sim import BusProfile, ServoSim
from vrc.drives import DriveSystem

__all__ = ["LiveServo", "parse_bus"]

#: live buses run at this SYNC period unless told otherwise: a Python master on a threaded bus
#: keeps 10 ms reliably on these machines (1 ms torque loops need the lock-step bus)
LIVE_CYCLE_S = 0.010


def parse_bus(text: str) -> tuple[str, str]:
    """``'virtual'`` → ('virtual', 'vrc'); ``'socketcan:vcan0'`` → ('socketcan', 'vcan0')."""
    kind, _, channel = text.partition(":")
    kind = kind.strip().lower()
    if kind == "virtual":
        return kind, channel or "vrc"
    if kind == "socketcan":
        if not channel:
            raise ValueError("socketcan needs a channel, e.g. socketcan:vcan0")
        return kind, channel
    raise ValueError(f"unknown bus {text!r} (lockstep, virtual[:NAME] or socketcan:CHANNEL)")


@dataclass
class LiveServo(ServoSim):
    """A :class:`ServoSim` whose bus is a threaded python-can interface."""

    interface: str = "virtual"
    channel: str = "vrc"
    cycle_s: float = LIVE_CYCLE_S
    jitter: list = field(default_factory=list)
    missed: int = 0

    def __post_init__(self) -> None:
        self.profile = self.profile or BusProfile(self.cycle_s, False)
        super().__post_init__()
        self._synced = 0
        self._start_wall = 0.0
        self._sleeper = threading.Event()
        self._buses: list = []
        self._notifier = None

    def start(self, q0: np.ndarray) -> None:
        import can

        try:
            drive_bus = can.Bus(interface=self.interface, channel=self.channel)
            master_bus = can.Bus(interface=self.interface, channel=self.channel)
        except (OSError, can.CanError, ValueError) as exc:
            raise ServoError(f"cannot open {self.interface} bus {self.channel!r}: {exc}") \
                from None
        self._buses = [drive_bus, master_bus]
        if self.listeners:  # a tap of its own, so logging sees both directions
            tap = can.Bus(interface=self.interface, channel=self.channel)
            self._buses.append(tap)
            self._notifier = can.Notifier(tap, list(self.listeners), timeout=0.05)
        n = self.robot.dof
        self.system = DriveSystem(drive_bus, self.params, dynamics=self.plant,
                                  q0=np.asarray(q0, float), inner_rate_hz=self.inner_rate_hz,
                                  auto_advance=True)
        config = MasterConfig(
            node_ids=tuple(range(1, n + 1)),
            torque_mode=self.law.setpoint is SetpointKind.TORQUE,
            feedforward=self.law is ControlLaw.FEEDFORWARD,
            cycle_s=self.profile.cycle_s, heartbeat_ms=100, heartbeat_consumer_s=0.35,
            **self.master_overrides,
        )
        self.master = CanopenMaster(master_bus, self.params, config,
                                    clock=lambda: self._synced * self.profile.cycle_s)
        self.system.start()
        self.system.power_on()
        self.master.boot()
        self.master.configure()
        self.master.enable()
        self._start_wall = time.perf_counter()
        hold = JointReference(np.asarray(q0, float), np.zeros(n), np.zeros(n))
        for _ in range(100):
            self.cycle(hold, hold)
            if self.master.state is not MasterState.ENABLING:
                break
        if self.master.state is not MasterState.RUNNING:
            raise ServoError(f"drives did not enable: {self.master.fault_report() or 'timeout'}")

    def cycle(self, ref_cmd: JointReference, ref_pos: JointReference):
        period = self.profile.cycle_s
        due = self._start_wall + self._synced * period
        wait = due - time.perf_counter()
        if wait > 0:
            self._sleeper.wait(wait)
        late = time.perf_counter() - due
        self.jitter.append(late)
        if late > period:  # deadlines passed: do not bunch cycles up to catch up
            skipped = int(late / period)
            self.missed += skipped
            self._start_wall += skipped * period
        master = self.master
        master.sync()
        self._synced += 1
        fb = master.feedback()
        cmd = self.command_for(fb, ref_cmd, ref_pos.q)
        master.command(cmd)
        return fb, cmd

    def close(self) -> None:
        if self.master is not None:
            self.master.close()
            self.master = None
        if self.system is not None:
            self.system.stop()
        if self._notifier is not None:
            self._notifier.stop()
            self._notifier = None
            # frames still queued on the tap's socket belong to the log too
            tap = self._buses[-1]
            while (msg := tap.recv(timeout=0)) is not None:
                for listener in self.listeners:
                    listener(msg)
        for bus in self._buses:
            bus.shutdown()
        self._buses = []

    def now(self) -> float:
        """Simulated time (s): SYNCs sent × the SYNC period."""
        return self._synced * self.profile.cycle_s

    def timing_report(self) -> str:
        """Cycle jitter (p50 / p99 / max, ms) and missed deadlines, for the run summary."""
        if not self.jitter:
            return ""
        j = np.array(self.jitter) * 1e3
        return (f"live bus {self.interface}:{self.channel}, cycle {self.profile.cycle_s * 1e3:g} "
                f"ms: jitter p50 {np.percentile(j, 50):.2f} / p99 {np.percentile(j, 99):.2f} / "
                f"max {j.max():.2f} ms, {self.missed} missed cycles")
