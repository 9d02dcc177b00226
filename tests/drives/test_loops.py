"""Drive inner loops and supervision against closed-form oracles on a decoupled arm
(J q̈ = τ − b q̇): torque lag, saturation, CSP following error v/Kp, feed-forward, following-error
supervision, software limits."""

import math
import struct

import numpy as np
import pytest
from vrc.drives.cia402 import EmcyCode, State402

from tests.drives.helpers import DecoupledArm, axis

J = 2.0  # kg·m² joint side


def enable(system, master, mode, node=1):
    master.nmt(0x01)
    master.enable(node, mode)
    assert system.node(node).state is State402.OPERATION_ENABLED


def test_cst_torque_lag_and_acceleration(rig):
    p = axis(torque_time_constant=1e-3)
    system, master = rig([p], DecoupledArm([J]), inner_rate_hz=10000.0)
    system.power_on()
    enable(system, master, 10)
    master.write(1, 0x6071, 0, 500, "h")  # 50 % of rated = 0.5 N·m motor = 50 N·m joint
    t_end = 0.02
    for _ in range(20):
        system.advance(0.001)
    tau0 = 0.5 * p.rated_torque * p.gear_ratio
    T = p.torque_time_constant
    # τ(t) = τ0 (1 − e^{−t/T});  q(t) = τ0/J (t²/2 − T t + T² (1 − e^{−t/T}))
    q_exact = tau0 / J * (t_end**2 / 2 - T * t_end + T**2 * (1 - math.exp(-t_end / T)))
    v_end = tau0 / J * (t_end - T * (1 - math.exp(-t_end / T)))
    # first-order integrators (semi-implicit Euler, torque sampled per step): O(h·v) error
    assert system.q[0] == pytest.approx(q_exact, abs=1.5 * system.h * v_end)
    assert system.qd[0] == pytest.approx(v_end, rel=0.01)
    assert system.tau_joint[0] == pytest.approx(tau0 * (1 - math.exp(-t_end / T)), rel=1e-3)
    assert master.read(1, 0x6077, 0, "<h") == round(500 * (1 - math.exp(-t_end / T)))


def test_torque_saturation_at_peak_and_0x6072(rig):
    p = axis()
    system, master = rig([p], DecoupledArm([J]))
    system.power_on()
    enable(system, master, 10)
    master.write(1, 0x6071, 0, 5000, "h")
    system.advance(0.01)
    assert master.read(1, 0x6077, 0, "<h") == 3000  # peak 3 N·m = 3000 ‰
    assert master.read(1, 0x6041, 0, "<H") & 0x0800  # internal limit active
    master.write(1, 0x6072, 0, 1200, "H")
    system.advance(0.01)
    assert master.read(1, 0x6077, 0, "<h") == 1200
    master.write(1, 0x6071, 0, -5000, "h")
    master.write(1, 0x60E1, 0, 700, "H")  # negative torque limit
    system.advance(0.01)
    assert master.read(1, 0x6077, 0, "<h") == -700


def _ramp(system, master, p, v, offset=False, cycles=250, period=0.004):
    """Stream a CSP ramp at v rad/s (joint); returns the following error 0x60F4 at the end."""
    kc = p.counts_per_rad
    fe = None
    for k in range(cycles):
        replies = master.sync()
        tpdo2 = [m for m in replies if m.arbitration_id == 0x281]
        if tpdo2:
            fe = struct.unpack_from("<i", tpdo2[0].data, 4)[0]
        target = round(v * (k + 1) * period * kc)
        master.send(0x201, struct.pack("<Hih", 0x0F, target, 0))
        if offset:
            master.send(0x401, struct.pack("<ii", 0, round(v * kc)))
        system.advance(period)
    return fe


@pytest.fixture
def csp(rig):
    p = axis(vel_kp=0.2, vel_ki=100.0)
    system, master = rig([p], DecoupledArm([J], viscous=5.0))
    system.power_on()
    master.write(1, 0x1801, 1, 0x80000281, "I")  # enable TPDO2 (velocity, following error)
    master.write(1, 0x1801, 1, 0x281, "I")
    enable(system, master, 8)
    return system, master, p


def test_csp_ramp_following_error_is_v_over_kp(csp):
    system, master, p = csp
    v = 0.2
    fe = _ramp(system, master, p, v)
    # type-1 position loop with an integrating velocity PI: e_ss = ω_motor / Kp (motor rad)
    expected = v * p.counts_per_rad / p.pos_kp
    assert fe == pytest.approx(expected, rel=0.02)


def test_csp_velocity_feed_forward_removes_the_ramp_error(csp):
    system, master, p = csp
    v = 0.2
    fe = _ramp(system, master, p, v, offset=True)
    assert abs(fe) < 0.02 * v * p.counts_per_rad / p.pos_kp


def test_following_error_supervision_timeout_and_emcy(rig):
    p = axis(following_error_window=0.01, following_error_timeout_ms=20)
    system, master = rig([p], DecoupledArm([J]))
    system.power_on()
    enable(system, master, 8)
    system.set_external_torque(np.array([-400.0]))  # far beyond the peak joint torque (300)
    master.rx.clear()
    t_fault = None
    for _ in range(200):
        system.advance(0.001)
        if system.node(1).state is not State402.OPERATION_ENABLED:
            t_fault = system.time
            break
    assert t_fault is not None
    # the demand stays at 0: |e| exceeds 0.01 rad at t1 with q = −(τ/J) t²/2, then 20 ms more
    a = (400.0 - 300.0) / J
    t1 = math.sqrt(2 * 0.01 / a)
    assert t_fault == pytest.approx(t1 + 0.020, abs=0.004)
    emcy = [bytes(m.data) for m in master.rx if m.arbitration_id == 0x81]
    assert emcy == [bytes.fromhex("1186210000000000")]  # 0x8611, error register 0x21
    assert master.read(1, 0x603F, 0, "<H") == EmcyCode.FOLLOWING_ERROR


def test_software_limits_clamp_csp_target(rig):
    p = axis(q_min=-0.5, q_max=0.5)
    system, master = rig([p], DecoupledArm([J], viscous=5.0))
    system.power_on()
    enable(system, master, 8)
    master.write(1, 0x607A, 0, round(2.0 * p.counts_per_rad), "i")
    for _ in range(500):
        system.advance(0.004)
    assert system.q[0] == pytest.approx(0.5, abs=1e-3)
    assert master.read(1, 0x6041, 0, "<H") & 0x0800
    assert system.node(1).state is State402.OPERATION_ENABLED


def test_software_limit_faults_csv(rig):
    p = axis(q_min=-0.5, q_max=0.5)
    system, master = rig([p], DecoupledArm([J], viscous=5.0))
    system.power_on()
    enable(system, master, 9)
    master.write(1, 0x60FF, 0, round(1.0 * p.counts_per_rad), "i")  # 1 rad/s
    master.rx.clear()
    for _ in range(400):
        system.advance(0.004)
    assert system.node(1).state is State402.FAULT
    assert master.read(1, 0x603F, 0, "<H") == EmcyCode.REFERENCE_LIMIT
    assert 0.5 < system.q[0] < 0.6  # stopped by the fault reaction just past the limit
