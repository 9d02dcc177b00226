"""A CiA 402 master written with the ``canopen`` package only (an implementation no one here
wrote), for testing `vrc drives` as an integrator would: it loads the EDS files the drives
wrote (``--eds-out``), configures the PDOs over SDO with canopen's CiA 301 procedure, produces
its own heartbeat as a periodic task (kernel timed on socketcan: the broadcast manager), and
runs cycles as a real master does (RPDOs, then SYNC, then the TPDOs that answer): it walks
every axis to OPERATION ENABLED with canopen's CiA 402 transition table and streams CSP
targets.

Used by ``tests/vcan/test_drives_command.py`` (drives in another process, on vcan0) and by
``tests/controller/test_drives_server.py`` (drives in a thread, python-can ``virtual``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import canopen
from canopen.profiles.p402 import State402

MASTER_NODE = 0x7F  # the node ID of the master's own heartbeat (0x77F)
OE = "OPERATION ENABLED"


@dataclass
class Samples:
    """TPDO samples of one node: (cycle, value) lists per object index (the cycle of the SYNC
    the TPDO answered, see :meth:`Master402.cycle`)."""

    rows: dict[int, list] = field(default_factory=dict)

    def add(self, index: int, t: float, value: int) -> None:
        self.rows.setdefault(index, []).append((t, value))


class Master402:
    """The master of ``node_ids`` on ``interface``/``channel`` (see the module doc).

    ``eds`` maps node ID → EDS path; ``period_s`` is the SYNC period (= 0x1006 = 0x60C2);
    TPDOs are synchronous, every SYNC (each cycle waits for its own); ``slow`` scales canopen's
    state-switch time-outs (an emulated guest is ~18× slower than the host).
    """

    def __init__(self, interface: str, channel: str, node_ids: list[int], eds: dict[int, Path],
                 period_s: float = 0.004, slow: float = 1.0,
                 heartbeat_s: float = 0.05, consumer_ms: int = 300) -> None:
        self.period_s = period_s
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
        self.k = -1  # cycle number of the last SYNC (-1: the periodic SYNC of start-up)
        self._received = 0
        self._expected = 2 * len(node_ids)  # TPDO1 + TPDO2 per node and SYNC
        self._all_in = threading.Event()
        for n in node_ids:
            node = canopen.BaseNode402(n, str(eds[n]))
            for name in ("TIMEOUT_SWITCH_STATE_FINAL", "TIMEOUT_SWITCH_STATE_SINGLE",
                         "TIMEOUT_CHECK_TPDO", "TIMEOUT_RESET_FAULT", "TIMEOUT_SWITCH_OP_MODE"):
                setattr(node, name, getattr(node, name) * slow)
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
                tpdo.trans_type = 1
                tpdo.enabled = True
            for k in (3, 4):
                node.tpdo[k].enabled = False
            node.rpdo.save()
            node.tpdo.save()
            node.setup_402_state_machine(read_pdos=False)
            samples = self.samples[node.id]
            for k in (1, 2):
                node.tpdo[k].add_callback(self._recorder(samples))

    def _recorder(self, samples: Samples):
        def record(pdo) -> None:
            k = self.k
            for var in pdo:
                samples.add(var.index, k, var.raw)
            with self._lock:
                self._received += 1
                if self._received >= self._expected:
                    self._all_in.set()

        return record

    def start(self) -> None:
        """Heartbeat (a periodic task), NMT start; the master's own cycles from here on."""
        self._hb_task = self.net.send_periodic(0x700 + MASTER_NODE, b"\x05", self.heartbeat_s)
        self.net.send_message(0x000, bytes([0x01, 0]))
        self.hold = {n: node.sdo[0x6064].raw for n, node in self.nodes.items()}
        for node in self.nodes.values():
            node.rpdo[1][0x6040].raw = 0

    def enable(self, max_cycles: int = 100) -> int:
        """Walk every axis to OPERATION ENABLED with canopen's CiA 402 transition table, one
        controlword per cycle (the target stays the present position); returns the cycles."""
        table, indirect = State402.TRANSITIONTABLE, State402.next_state_indirect
        for k in range(max_cycles):
            assert self.cycle(k, self.hold), f"no TPDOs after SYNC {k}"
            states = {n: node.state for n, node in self.nodes.items()}
            if all(st == OE for st in states.values()):
                return k + 1
            for n, node in self.nodes.items():
                st = states[n]
                if st != OE:
                    step = OE if (st, OE) in table else indirect(st)
                    node.rpdo[1][0x6040].raw = table[(st, step)]
        raise AssertionError(f"not enabled after {max_cycles} cycles: {states}")

    def cycle(self, k: int, counts: dict[int, int], wait_s: float = 1.0) -> bool:
        """Cycle ``k``: every axis's RPDO1 (controlword, target position in increments), then
        the SYNC that makes the drives latch them (CiA 301 synchronous RPDO); then wait (up to
        ``wait_s`` × slow) for this SYNC's TPDOs, so each sample is tagged with its cycle
        whatever the latency. Returns False when some TPDO did not come."""
        for n, c in counts.items():
            rpdo = self.nodes[n].rpdo[1]
            rpdo[0x607A].raw = int(c)
            rpdo.transmit()
        with self._lock:
            self.k = k
            self._received = 0
            self._all_in.clear()
        self.net.sync.transmit()
        return self._all_in.wait(wait_s * self.slow)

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


def window_mean(samples: Samples, index: int, k0: int, k1: int) -> float:
    """Mean of the samples of ``index`` answering the SYNCs of cycles k0..k1−1."""
    values = [v for k, v in samples.rows.get(index, []) if k0 <= k < k1]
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
    """Drive the enabled axes through the scenario, one :meth:`Master402.cycle` per period
    (paced by the wall clock; a late cycle is not made up: the motion's time base is the
    cycle count, as for a real master); positions in joint rad, ``direction`` ±1 per node."""
    period = master.period_s
    units = {n: AxisUnits.read(node) for n, node in master.nodes.items()}
    start_counts = {n: node.tpdo_values[0x6064] for n, node in master.nodes.items()}
    q0 = {n: start_counts[n] / units[n].counts_per_rad for n in master.nodes}
    v1, v2 = speeds
    # (cycles, speed from, speed to): hold, ramp, v1, ramp, v2
    plan = [(hold_s, 0.0, 0.0), (ramp_s, 0.0, v1), (phase_s, v1, v1), (ramp_s, v1, v2),
            (phase_s, v2, v2)]
    bounds = []
    k = 0
    for length, _, _ in plan:
        n = round(length / period)
        bounds.append((k, k + n))
        k += n
    total = k

    def speed(k: int) -> float:
        for (k0, k1), (_, a, b) in zip(bounds, plan, strict=True):
            if k0 <= k < k1:
                return a + (b - a) * (k - k0) / (k1 - k0)
        return v2

    s = 0.0
    stopped_hb = None
    emcy: dict[int, list[int]] = {}
    t0 = time.monotonic()
    end = t0 + deadline_s
    k = 0
    while True:
        now = time.monotonic()
        assert now < end, "scenario did not complete within its deadline"
        due = t0 + k * period
        if due > now:
            time.sleep(due - now)
        s += speed(k) * period
        master.cycle(k, {n: round((q0[n] + direction[n] * s) * units[n].counts_per_rad)
                         for n in master.nodes})
        k += 1
        if stopped_hb is None and k >= total:
            master.stop_heartbeat()  # SYNC and RPDOs go on: only the heartbeat is missing
            stopped_hb = k
        if stopped_hb is not None:
            emcy = {n: [e.code for e in node.emcy.log] for n, node in master.nodes.items()}
            if all(0x8130 in codes for codes in emcy.values()) and all(
                node.state == "FAULT" for node in master.nodes.values()
            ):
                break
        if time.monotonic() - t0 > k * period + 1.0:
            t0 = time.monotonic() - k * period  # far behind: do not bunch cycles up
    # a few more cycles: the last TPDOs of the stopped axes
    k_stop = k
    for _ in range(20):
        master.cycle(k, {n: round((q0[n] + direction[n] * s) * units[n].counts_per_rad)
                         for n in master.nodes})
        k += 1
        time.sleep(period)

    def window(phase: int) -> tuple[int, int]:
        k0, k1 = bounds[phase]
        return (k0 + k1) // 2, k1  # the second half: steady state

    hold = window(0)
    hold_q = {n: window_mean(master.samples[n], 0x6064, *hold) / units[n].counts_per_rad
              for n in master.nodes}
    hold_tau = {n: window_mean(master.samples[n], 0x6077, *hold) * units[n].nm_per_permille
                for n in master.nodes}
    spd, lag = [], []
    for phase in (2, 4):
        w = window(phase)
        spd.append({n: direction[n] * window_mean(master.samples[n], 0x606C, *w)
                    / units[n].counts_per_rad for n in master.nodes})
        lag.append({n: direction[n] * window_mean(master.samples[n], 0x60F4, *w)
                    / units[n].counts_per_rad for n in master.nodes})
    final_speed = {n: window_mean(master.samples[n], 0x606C, k_stop + 10, k)
                   / units[n].counts_per_rad for n in master.nodes}
    return ScenarioResult(units, hold_q, hold_tau, spd, lag, emcy,
                          {n: node.state for n, node in master.nodes.items()}, final_speed)
