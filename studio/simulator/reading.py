"""What the simulated board measures at one instant: counts as a real board would send, and the truth."""

from __future__ import annotations

from dataclasses import dataclass

from studio.samples import Quat, Vec3


@dataclass(frozen=True, slots=True)
class SensorScales:
    """Counts-per-unit of the simulated parts (defaults: FXOS8700 ±4 g, FXAS21002 ±2000 °/s, 10 counts/µT)."""

    accel_counts_per_g: float = 8192.0
    gyro_counts_per_dps: float = 16.0
    mag_counts_per_ut: float = 10.0
    pressure_counts_per_pa: float = 4.0
    """MPL3115-style: 1/4 Pa per count (Q18.2 pascal)."""
    temperature_counts_per_c: float = 256.0


@dataclass(frozen=True, slots=True)
class SimReading:
    """One sample of the simulated board.

    `*_counts` are signed integers as the parts would deliver them (quantised, saturated);
    `accel_g`, `gyro_dps`, `mag_ut` are exactly `counts / scale`, i.e. what a decoder should
    recover. `truth_*` are the noise-free ground truth.
    """

    seq: int
    """Sample counter from 0, not wrapped (encoders wrap it to their field width)."""
    t_us: int
    """Board clock in microseconds, not wrapped (encoders wrap it to 32 bits)."""
    t_s: float
    accel_counts: tuple[int, int, int]
    gyro_counts: tuple[int, int, int]
    mag_counts: tuple[int, int, int]
    pressure_counts: int | None
    temperature_counts: int | None
    scales: SensorScales
    accel_g: Vec3
    gyro_dps: Vec3
    mag_ut: Vec3
    pressure_pa: float | None
    temperature_c: float | None
    truth_quat_wxyz: Quat
    """Board-to-ENU rotation (rotates board-axis vectors into East-North-Up)."""
    truth_gyro_dps: Vec3
    truth_accel_g: Vec3
    truth_mag_ut: Vec3
    """The earth field in board axes before any distortion."""
