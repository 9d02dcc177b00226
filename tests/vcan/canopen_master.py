"""A CiA 402 master written with the ``canopen`` package only (an implementation no one here
wrote), for testing `vrc drives` as an integrator would: it loads the EDS files the drives
wrote (``--eds-out``), configures the PDOs over SDO with canopen's CiA 301 procedure, produces
its own heartbeat and the SYNC as periodic tasks (kernel timed on socketcan: the broadcast
manager), walks every axis to OPERATION ENABLED with ``BaseNode402`` and streams CSP targets.

Used by ``tests/vcan/test_drives_command.py`` (drives in another process, on vcan0) and by
``tests/controller/test_drives_server.py`` (drives in a thread, python-can ``virtual``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import canopen

MASTER_NODE = 0x7F  # the node ID of the master's own heartbeat (0x77F)
OE = "OPERATION ENABLED"


@dataclass
class Samples:
    """TPDO samples of one node: (wall s, value) lists per object index."""

    rows: dict[int, list] = field(default_factory=dict)

    def add(self, index: int, t: float, value: int) -> None:
        self.rows.setdefault(index, []).append((t, value))


class Master402:
    """The master of ``node_ids`` on ``interface``/``channel`` (see the module doc).

    ``eds`` maps node ID → EDS path; ``period_s`` is the SYNC period (= 0x1006 = 0x60C2);
    ``tpdo_every`` the TPDO transmission type (every n-th SYNC); ``slow`` scales canopen's
    state-switch time-outs (an emulated guest is ~18× slower than the host).
    """

    def __init__(self, interface: str, channel: str, node_ids: list[int], eds: dict[int, Path],
                 period_s: float = 0.004, tpdo_every: int = 1, slow: float = 1.0,
                 heartbeat_s: float = 0.05, consumer_ms: int = 300) -> None:
        self.period_s = period_s
        self.tpdo_every = tpdo_every
        self.slow = slow
        self.heartbeat_s = heartbeat_s
        self.consumer_ms = consumer_ms
        self.net = canopen.Network()
        self.net.connect(interface=interface, channel=channel)
        self.nodes: dict[int, canopen.BaseNode402] = {}
        self.samples: dict[int, Samples] = {}
        self.booted: set[int] = set()
        self._lock = threading.Lock()
        self._hb_task = None
        for n in node_ids:
            node = canopen.BaseNode402(n, str(eds[n]))
            for name in ("TIMEOUT_SWITCH_STATE_FINAL", "TIMEOUT_SWITCH_STATE_SINGLE",
                         "TIMEOUT_CHECK_TPDO", "TIMEOUT_RESET_FAULT", "TIMEOUT_SWITCH_OP_MODE"):
                setattr(node, name, getattr(node, name) * slow * max(1, tpdo_every))
            node.sdo.RESPONSE_TIMEOUT = 0.3 * slow
            self.net.add_node(node)
            self.nodes[n] = node
            self.samples[n] = Samples()
            self.net.subscribe(0x700 + n, self._on_heartbeat)

    def _on_heartbeat(self, cob: int, data: bytearray, timestamp: float) -> None:
        if bytes(data[:1]) == b"\x00":
            with self._lock:
                self.booted.add(cob - 0x700)

    # ------------------------------------------------------------------ start-up

    def boot(self, timeout_s: float) -> None:
        """NMT reset of every node, then wait for each boot-up message."""
        self.booted.clear()
        self.net.send_message(0x000, bytes([0x81, 0]))
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            with self._lock:
                if self.booted >= set(self.nodes):
                    return
            time.sleep(0.01)
        raise AssertionError(f"boot-ups seen from {sorted(self.booted)} of {sorted(self.nodes)}")

    def configure(self) -> None:
        """SDO configuration of each node: CSP, cycle period, master heartbeat consumer, PDO
        mapping (RPDO1 = controlword + target position; TPDO1 = statusword + position actual
        + torque actual; TPDO2 = velocity actual + following error actual)."""
        us = round(self.period_s * 1e6)
        for node in self.nodes.values():
            sdo = node.sdo
            sdo[0x6060].raw = 8  # CSP
            assert sdo[0x6061].raw == 8
            sdo[0x1006].raw = us
            sdo[0x60C2][1].raw = round(self.period_s * 1000)
            sdo[0x60C2][2].raw = -3
            sdo[0x1016][1].raw = MASTER_NODE << 16 | self.consumer_ms
            node.tpdo.read()
            node.rpdo.read()
            rpdo = node.rpdo[1]
            rpdo.clear()
            rpdo.add_variable(0x6040)
            rpdo.add_variable(0x607A)
            rpdo.trans_type = 1
            rpdo.enabled = True
            for k in (2, 3, 4):
                node.rpdo[k].enabled = False
            for k, objects in ((1, (0x6041, 0x6064, 0x6077)), (2, (0x606C, 0x60F4))):
                tpdo = node.tpdo[k]
                tpdo.clear()
                for index in objects:
                    tpdo.add_variable(index)
                tpdo.trans_type = self.tpdo_every
                tpdo.enabled = True
            for k in (3, 4):
                node.tpdo[k].enabled = False
            node.rpdo.save()
            node.tpdo.save()
            node.setup_402_state_machine(read_pdos=False)
            samples = self.samples[node.id]
            for k in (1, 2):
                node.tpdo[k].add_callback(self._recorder(samples))

    @staticmethod
    def _recorder(samples: Samples):
        def record(pdo) -> None:
            t = time.monotonic()
            for var in pdo:
                samples.add(var.index, t, var.raw)

        return record

    def start(self) -> None:
        """Heartbeat, NMT start, SYNC; RPDO1 streams the present position as the target."""
        self._hb_task = self.net.send_periodic(0x700 + MASTER_NODE, b"\x05", self.heartbeat_s)
        self.net.send_message(0x000, bytes([0x01, 0]))
        self.net.sync.start(self.period_s)
        for node in self.nodes.values():
            node.tpdo[1].wait_for_reception(timeout=2.0 * self.slow)
            rpdo = node.rpdo[1]
            rpdo[0x607A].raw = node.tpdo_values[0x6064]
            rpdo[0x6040].raw = 0
            rpdo.start(self.period_s)

    def enable(self) -> None:
        """Every axis to OPERATION ENABLED (canopen's own transition table)."""
        for node in self.nodes.values():
            node.rpdo[1][0x607A].raw = node.tpdo_values[0x6064]
            node.rpdo[1].update()
            node.state = OE
        for node in self.nodes.values():
            assert node.state == OE, (node.id, node.state)

    def targets(self, counts: dict[int, int]) -> None:
        """New CSP target positions (increments) for the next SYNCs."""
        for n, c in counts.items():
            rpdo = self.nodes[n].rpdo[1]
            rpdo[0x607A].raw = int(c)
            rpdo.update()

    def stop_heartbeat(self) -> None:
        """The master goes silent on its heartbeat (SYNC and PDOs go on)."""
        if self._hb_task is not None:
            self._hb_task.stop()
            self._hb_task = None

    def close(self) -> None:
        """Disconnect (ends the periodic tasks with the bus)."""
        self.net.disconnect()


# ---------------------------------------------------------------------------------------------
# The scenario both tests run: hold (gravity), two constant speeds (position-loop lag), then the
# master's heartbeat stops while the arm moves (every axis stops and reports EMCY).


@dataclass(frozen=True)
class AxisUnits:
    """Bus units of one axis as the master learns them over SDO (0x608F, 0x6091, 0x6076)."""

    counts_per_rad: float  # increments per joint rad
    nm_per_permille: float  # joint N·m per ‰ of rated torque

    @classmethod
    def read(cls, node: canopen.BaseNode402) -> AxisUnits:
        import math

        sdo = node.sdo
        cpr = sdo[0x608F][1].raw / sdo[0x608F][2].raw
        gear = sdo[0x6091][1].raw / sdo[0x6091][2].raw
        rated_nm = sdo[0x6076].raw / 1000.0
        return cls(cpr * gear / (2 * math.pi), rated_nm * gear / 1000.0)


def window_mean(samples: Samples, index: int, t0: float, t1: float) -> float:
    """Mean of the samples of ``index`` received in [t0, t1] (wall s)."""
    values = [v for t, v in samples.rows.get(index, []) if t0 <= t <= t1]
    assert values, f"no samples of 0x{index:04X} in the window"
    return sum(values) / len(values)


@dataclass
class ScenarioResult:
    """What the scenario measured, per node (joint units: rad, rad/s, N·m)."""

    units: dict[int, AxisUnits]
    hold_q: dict[int, float]
    hold_tau: dict[int, float]
    speeds: list[dict[int, float]]  # per phase: mean velocity actual (rad/s)
    lags: list[dict[int, float]]  # per phase: mean following error actual (rad)
    emcy: dict[int, list[int]]
    final_states: dict[int, str]
    final_speed: dict[int, float]


def run_scenario(master: Master402, direction: dict[int, float],
                 speeds=(0.15, 0.3), hold_s=0.6, phase_s=0.8, ramp_s=0.2,
                 deadline_s=30.0) -> ScenarioResult:
    """Drive the enabled axes through the scenario; positions in joint rad from ``home``."""
    units = {n: AxisUnits.read(node) for n, node in master.nodes.items()}
    start_counts = {n: node.tpdo_values[0x6064] for n, node in master.nodes.items()}
    q0 = {n: start_counts[n] / units[n].counts_per_rad for n in master.nodes}
    t_start = time.monotonic()
    while time.monotonic() - t_start < hold_s:
        time.sleep(0.01)
    t_hold = time.monotonic()
    hold_q = {n: window_mean(master.samples[n], 0x6064, t_hold - hold_s / 2, t_hold)
              / units[n].counts_per_rad for n in master.nodes}
    hold_tau = {n: window_mean(master.samples[n], 0x6077, t_hold - hold_s / 2, t_hold)
                * units[n].nm_per_permille for n in master.nodes}

    # velocity profile: ramp to v1, hold, ramp to v2, hold (then go on at v2)
    v1, v2 = speeds
    edges = [(ramp_s, 0.0, v1), (phase_s, v1, v1), (ramp_s, v1, v2), (phase_s, v2, v2)]

    def speed_at(t: float) -> float:
        for length, a, b in edges:
            if t < length:
                return a + (b - a) * t / length
            t -= length
        return v2

    t0 = time.monotonic()
    # the second half of each constant-speed phase (steady state)
    windows = [(t0 + ramp_s + phase_s / 2, t0 + ramp_s + phase_s),
               (t0 + 2 * ramp_s + 1.5 * phase_s, t0 + 2 * ramp_s + 2 * phase_s)]
    # integrate the profile in small wall-clock steps, streaming the targets
    s = 0.0
    last = t0
    stopped_hb = None
    total = sum(e[0] for e in edges)
    emcy: dict[int, list[int]] = {}
    end = t0 + deadline_s
    while True:
        now = time.monotonic()
        assert now < end, "scenario did not complete within its deadline"
        s += speed_at(now - t0) * (now - last)
        last = now
        master.targets({n: round((q0[n] + direction[n] * s) * units[n].counts_per_rad)
                        for n in master.nodes})
        if stopped_hb is None and now - t0 > total:
            master.stop_heartbeat()
            stopped_hb = now
        if stopped_hb is not None:
            emcy = {n: [e.code for e in node.emcy.log] for n, node in master.nodes.items()}
            if all(0x8130 in codes for codes in emcy.values()) and all(
                node.state == "FAULT" for node in master.nodes.values()
            ):
                break
        time.sleep(0.002)
    # let the last TPDOs of the stopped axes come in
    t_fault = time.monotonic()
    while time.monotonic() - t_fault < 0.2 * master.slow:
        time.sleep(0.01)
    t_end = time.monotonic()
    spd, lag = [], []
    for w0, w1 in windows:
        spd.append({n: direction[n] * window_mean(master.samples[n], 0x606C, w0, w1)
                    / units[n].counts_per_rad for n in master.nodes})
        lag.append({n: direction[n] * window_mean(master.samples[n], 0x60F4, w0, w1)
                    / units[n].counts_per_rad for n in master.nodes})
    final_speed = {n: window_mean(master.samples[n], 0x606C, t_end - 0.1 * master.slow, t_end)
                   / units[n].counts_per_rad for n in master.nodes}
    return ScenarioResult(units, hold_q, hold_tau, spd, lag, emcy,
                          {n: node.state for n, node in master.nodes.items()}, final_speed)
