"""CAN bus timing model: bits per frame (classical and FD, worst-case stuffing) and cycle load.

Formulas: CANOPEN.md §4. Classical 2.0A frame with n data bytes: 47 + 8n bits unstuffed
(incl. 3 bits interframe space) plus up to ⌊(34 + 8n − 1)/4⌋ stuff bits. CAN FD: 30 bits at the
nominal rate (incl. IFS) plus at most 4 dynamic stuff bits of the arbitration phase; the data phase
holds ESI, DLC, data, stuff count, CRC-17/21 with its fixed stuff bits and the remaining dynamic
stuff bits. A cycle whose worst-case busy time exceeds its period is rejected; above 70 % it warns.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from vrc.drives.errors import BusLoadError, ConfigurationError

WARN_LOAD = 0.70
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


class BusLoadWarning(UserWarning):
    """A bus cycle fits but leaves less than 30 % headroom."""


@dataclass(frozen=True)
class BusTiming:
    """Bit rates of a bus in bit/s; ``data_bitrate`` set means CAN FD with bit-rate switch."""

    nominal_bitrate: float = 1_000_000.0
    data_bitrate: float | None = None

    def __post_init__(self) -> None:
        if self.nominal_bitrate <= 0 or (self.data_bitrate is not None and self.data_bitrate <= 0):
            raise ConfigurationError(f"bit rates must be positive: {self}")

    @property
    def fd(self) -> bool:
        """True for a CAN FD bus."""
        return self.data_bitrate is not None

    def describe(self) -> str:
        """Human-readable rates, e.g. ``1M/5M FD``."""
        nom = f"{self.nominal_bitrate / 1e6:g}M"
        return f"{nom}/{self.data_bitrate / 1e6:g}M FD" if self.fd else f"{nom} classical"


@dataclass(frozen=True)
class FrameSpec:
    """One frame of a cycle: payload length in bytes and its format."""

    n_bytes: int
    fd: bool = False
    brs: bool = True
    extended: bool = False
    name: str = ""


@dataclass(frozen=True)
class FrameBits:
    """Bits of one frame: at the nominal rate and in the (FD, BRS) data phase."""

    nominal: int
    data: int = 0

    @property
    def total(self) -> int:
        """All bits regardless of rate."""
        return self.nominal + self.data


def fd_length(n_bytes: int) -> int:
    """The CAN FD payload length (a DLC step) that holds ``n_bytes``."""
    for length in FD_LENGTHS:
        if length >= n_bytes:
            return length
    raise ConfigurationError(f"CAN FD payload of {n_bytes} bytes exceeds 64")


def frame_bits(
    n_bytes: int, fd: bool = False, brs: bool = True, extended: bool = False, stuffing: bool = True
) -> FrameBits:
    """Bits of a data frame with ``n_bytes`` payload, worst-case stuffed unless ``stuffing=False``.

    Classical: 47 + 8n (+20 extended) + ⌊(33 + 8n)/4⌋ (n = 8: 135 bits). FD without BRS puts every
    bit at the nominal rate.
    """
    if not fd:
        if not 0 <= n_bytes <= 8:
            raise ConfigurationError(f"classical CAN payload must be 0..8 bytes, got {n_bytes}")
        base = (67 if extended else 47) + 8 * n_bytes
        region = (54 if extended else 34) + 8 * n_bytes  # SOF .. end of CRC sequence
        return FrameBits(base + ((region - 1) // 4 if stuffing else 0))
    n = fd_length(n_bytes)
    arb = 36 if extended else 17  # SOF .. BRS: dynamic stuffing region of the nominal phase
    nominal = (49 if extended else 30) + ((arb - 1) // 4 if stuffing else 0)
    crc, fixed = (17, 6) if n <= 16 else (21, 7)
    dynamic = (arb + 5 + 8 * n - 1) // 4 - (arb - 1) // 4 if stuffing else 0
    data = 1 + 4 + 8 * n + 4 + crc + fixed + dynamic
    if not brs:
        return FrameBits(nominal + data)
    return FrameBits(nominal, data)


def frame_time(spec: FrameSpec, timing: BusTiming, stuffing: bool = True) -> float:
    """Seconds ``spec`` occupies the bus under ``timing``."""
    if spec.fd and not timing.fd:
        raise ConfigurationError(f"FD frame {spec.name or spec} on a classical bus")
    bits = frame_bits(spec.n_bytes, spec.fd, spec.brs, spec.extended, stuffing)
    data_rate = timing.data_bitrate if (spec.fd and spec.brs) else timing.nominal_bitrate
    return bits.nominal / timing.nominal_bitrate + bits.data / (data_rate or timing.nominal_bitrate)


@dataclass(frozen=True)
class CycleLoad:
    """Figures of one bus cycle: frames, bits (worst case), busy time and load."""

    n_frames: int
    bits_nominal: int
    bits_data: int
    busy_s: float  # worst-case stuffing
    busy_min_s: float  # no stuffing
    period_s: float
    timing: BusTiming

    @property
    def load(self) -> float:
        """Worst-case busy time over the period (1.0 = 100 %)."""
        return self.busy_s / self.period_s

    @property
    def fits(self) -> bool:
        """The cycle's worst case fits in the period."""
        return self.load <= 1.0

    @property
    def warn(self) -> bool:
        """Less than 30 % headroom."""
        return self.load > WARN_LOAD

    @property
    def min_period_s(self) -> float:
        """Shortest period keeping the load at 70 %."""
        return self.busy_s / WARN_LOAD

    def describe(self) -> str:
        """One line with every figure."""
        return (
            f"{self.n_frames} frames, {self.bits_nominal + self.bits_data} bits worst case, busy "
            f"{self.busy_min_s * 1e3:.3f}..{self.busy_s * 1e3:.3f} ms in a "
            f"{self.period_s * 1e3:.3f} ms cycle = {100 * self.load:.1f} % load on "
            f"{self.timing.describe()} (70 % needs ≥ {self.min_period_s * 1e3:.2f} ms)"
        )


def cycle_load(frames: Iterable[FrameSpec], timing: BusTiming, period_s: float) -> CycleLoad:
    """The load of sending ``frames`` once per ``period_s`` seconds."""
    if period_s <= 0:
        raise ConfigurationError(f"cycle period must be positive, got {period_s}")
    frames = list(frames)
    nominal = data = 0
    busy = busy_min = 0.0
    for f in frames:
        b = frame_bits(f.n_bytes, f.fd, f.brs, f.extended)
        nominal += b.nominal
        data += b.data
        busy += frame_time(f, timing)
        busy_min += frame_time(f, timing, stuffing=False)
    return CycleLoad(len(frames), nominal, data, busy, busy_min, period_s, timing)


def check_cycle(frames: Iterable[FrameSpec], timing: BusTiming, period_s: float) -> CycleLoad:
    """``cycle_load``, raising :class:`BusLoadError` if it does not fit, warning above 70 %."""
    load = cycle_load(frames, timing, period_s)
    if not load.fits:
        raise BusLoadError(f"bus cycle does not fit: {load.describe()}", load)
    if load.warn:
        warnings.warn(f"bus load above 70 %: {load.describe()}", BusLoadWarning, stacklevel=2)
    return load


def servo_cycle(
    n_axes: int,
    rpdo_bytes: Sequence[int],
    tpdo_bytes: Sequence[int],
    fd: bool = False,
    shared_rpdo_bytes: int = 0,
) -> list[FrameSpec]:
    """Frames of one servo cycle: SYNC (classical, 0 bytes), per axis the RPDOs of
    ``rpdo_bytes`` and TPDOs of ``tpdo_bytes`` (FD frames with BRS when ``fd``), plus one shared
    RPDO of ``shared_rpdo_bytes`` for all axes if non-zero."""
    frames = [FrameSpec(0, name="SYNC")]
    if shared_rpdo_bytes:
        frames.append(FrameSpec(shared_rpdo_bytes, fd=fd, name="RPDO shared"))
    for axis in range(n_axes):
        frames += [FrameSpec(n, fd=fd, name=f"RPDO axis {axis}") for n in rpdo_bytes]
        frames += [FrameSpec(n, fd=fd, name=f"TPDO axis {axis}") for n in tpdo_bytes]
    return frames
