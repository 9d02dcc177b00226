"""Bus timing model against the CANOPEN.md §4 figures (worst-case stuffing formulas)."""

import warnings

import pytest
from vrc.drives import BusLoadError, BusLoadWarning, BusTiming, check_cycle, cycle_load, servo_cycle
from vrc.drives.timing import frame_bits


@pytest.mark.parametrize(("n", "bits"), [(0, 55), (4, 95), (6, 115), (8, 135)])
def test_classical_worst_case_bits(n, bits):
    # 8n + 47 + floor((34 + 8n - 1) / 4)
    assert frame_bits(n).total == bits == 8 * n + 47 + (34 + 8 * n - 1) // 4


def test_classical_unstuffed_and_extended():
    assert frame_bits(8, stuffing=False).total == 111  # CODESYS table: 8-byte frame
    assert frame_bits(0, stuffing=False).total == 47  # SYNC unstuffed
    assert frame_bits(8, extended=True).total == 160


@pytest.mark.parametrize(("n", "data_bits"), [(8, 113), (16, 193), (48, 518), (64, 678)])
def test_fd_worst_case_bits(n, data_bits):
    b = frame_bits(n, fd=True)
    assert (b.nominal, b.data) == (34, data_bits)


def test_fd_length_rounds_up_to_dlc_step():
    assert frame_bits(9, fd=True) == frame_bits(12, fd=True)


def test_six_axes_classical_1ms_rejected_with_load():
    frames = servo_cycle(6, rpdo_bytes=[8], tpdo_bytes=[8])
    with pytest.raises(BusLoadError) as err:
        check_cycle(frames, BusTiming(1_000_000), 0.001)
    load = err.value.load
    assert load.bits_nominal == 1675  # CANOPEN.md case B worst case
    assert load.load == pytest.approx(1.675)
    assert "167.5 %" in str(err.value)


def test_six_axes_classical_4ms_accepted_about_40_percent():
    frames = servo_cycle(6, rpdo_bytes=[8], tpdo_bytes=[8])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load = check_cycle(frames, BusTiming(1_000_000), 0.004)
    assert load.load == pytest.approx(0.419, abs=1e-3)
    assert load.busy_min_s == pytest.approx(1.379e-3)


def test_can_fd_1m_5m_at_1ms_fits():
    frames = servo_cycle(6, rpdo_bytes=[8], tpdo_bytes=[8], fd=True)
    with pytest.warns(BusLoadWarning):
        load = check_cycle(frames, BusTiming(1_000_000, 5_000_000), 0.001)
    assert load.fits
    assert load.busy_s == pytest.approx(0.734e-3, abs=1e-6)  # CANOPEN.md: 0.64..0.73 ms
    packed = servo_cycle(6, rpdo_bytes=[], tpdo_bytes=[16], fd=True, shared_rpdo_bytes=48)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lp = check_cycle(packed, BusTiming(1_000_000, 5_000_000), 0.001)
    assert lp.load == pytest.approx(0.63, abs=0.01)  # CANOPEN.md "C packed": 0.53..0.63 ms


def test_500k_case_a_matches_reference_table():
    load = cycle_load(servo_cycle(6, [4], [6]), BusTiming(500_000), 0.004)
    assert load.bits_nominal == 1315
    assert load.min_period_s == pytest.approx(3.76e-3, abs=1e-5)


def test_fd_frame_on_classical_bus_is_refused():
    from vrc.drives import ConfigurationError

    with pytest.raises(ConfigurationError):
        cycle_load(servo_cycle(1, [8], [8], fd=True), BusTiming(1_000_000), 0.001)
