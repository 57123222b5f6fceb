"""The simulated sensors: turn a truth state into counts, with noise, bias, iron, misalignment and saturation.

Model, per sample (board axes, specific force convention):
    accel_g  = Wa · Rᵀ(q) · (up + a_lin) + Va + noise          up = (0, 0, 1) g in ENU
    gyro_dps = Wg · ω + bg + noise
    mag_ut   = Ws · Rᵀ(q) · B_enu + V + noise                   W·B + V: soft and hard iron
then quantised to counts (round half away from zero) and saturated at the part's range.
White noise std per sample is density · √(rate/2) (one-sided PSD).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from studio.rotations import quat_to_matrix
from studio.simulator.motion import MotionState
from studio.simulator.reading import SensorScales, SimReading


def earth_field_enu_ut(field_ut: float, inclination_deg: float, declination_deg: float = 0.0) -> np.ndarray:
    """The geomagnetic vector in ENU: `field_ut` strong, dipping `inclination_deg` below the horizon."""
    inc = math.radians(inclination_deg)
    dec = math.radians(declination_deg)
    horizontal = field_ut * math.cos(inc)
    return np.array([horizontal * math.sin(dec), horizontal * math.cos(dec), -field_ut * math.sin(inc)])


def _matrix(rows) -> tuple[tuple[float, float, float], ...]:
    return tuple(tuple(float(c) for c in row) for row in rows)  # type: ignore[return-value]


_I3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True, slots=True)
class SensorModelParams:
    """Every knob of the simulated parts. Defaults: an FXOS8700 + FXAS21002 board on a desk.

    Raising a noise density raises the per-sample noise by √(rate/2) times as much; biases and iron
    are constant over a session (their truth is what calibration must recover).
    """

    accel_noise_ug_rthz: float = 126.0
    """Accelerometer white noise density, µg/√Hz (FXOS8700: < 126)."""
    gyro_noise_mdps_rthz: float = 25.0
    """Gyroscope white noise density, mdps/√Hz (FXAS21002: 25)."""
    mag_noise_nt_rthz: float = 100.0
    """Magnetometer white noise density, nT/√Hz (FXOS8700: < 100, ≈1 µT rms at 100 Hz)."""
    gyro_bias_dps: tuple[float, float, float] = (0.6, -1.1, 0.4)
    """Zero-rate offset, °/s (typical ±3)."""
    gyro_bias_walk_dps_rts: float = 0.0
    """Bias random walk, °/s/√s (0 disables)."""
    accel_offset_g: tuple[float, float, float] = (0.012, -0.008, 0.02)
    """Accelerometer offset after mount, g."""
    accel_gain: tuple[tuple[float, float, float], ...] = _I3
    """Wa: gain, cross-axis and package rotation of the accelerometer (identity = perfect)."""
    gyro_gain: tuple[tuple[float, float, float], ...] = _I3
    field_ut: float = 48.0
    """Earth field strength, µT."""
    inclination_deg: float = 65.0
    """Geomagnetic inclination (dip below the horizon), degrees."""
    declination_deg: float = 0.0
    hard_iron_ut: tuple[float, float, float] = (22.0, -31.0, 45.0)
    """V: hard-iron offset, µT."""
    soft_iron: tuple[tuple[float, float, float], ...] = ((1.04, 0.03, -0.02), (0.03, 0.97, 0.01), (-0.02, 0.01, 1.01))
    """W: soft-iron matrix (measured = W·B + V)."""
    pressure_pa: float | None = 101325.0
    """Static pressure, Pa (None: no barometer)."""
    pressure_noise_pa: float = 2.0
    temperature_c: float | None = 25.0
    accel_range_g: float = 4.0
    gyro_range_dps: float = 2000.0
    mag_range_ut: float = 1200.0
    scales: SensorScales = field(default_factory=SensorScales)


def _quantise(values: np.ndarray, counts_per_unit: float, range_units: float) -> tuple[int, int, int]:
    limit = range_units * counts_per_unit
    counts = np.clip(np.round(values * counts_per_unit), max(-32768.0, -limit), min(32767.0, limit))
    return (int(counts[0]), int(counts[1]), int(counts[2]))


class SensorModel:
    """Draws one reading per call from a truth state; seeded by the caller's generator."""

    def __init__(self, params: SensorModelParams, rate_hz: float, rng: np.random.Generator) -> None:
        self.params = params
        self.rate_hz = rate_hz
        self._rng = rng
        half_bw = math.sqrt(rate_hz / 2.0)
        self._sigma_accel_g = params.accel_noise_ug_rthz * 1e-6 * half_bw
        self._sigma_gyro_dps = params.gyro_noise_mdps_rthz * 1e-3 * half_bw
        self._sigma_mag_ut = params.mag_noise_nt_rthz * 1e-3 * half_bw
        self._wa = np.array(params.accel_gain, dtype=float)
        self._wg = np.array(params.gyro_gain, dtype=float)
        self._ws = np.array(params.soft_iron, dtype=float)
        self._v = np.array(params.hard_iron_ut, dtype=float)
        self._b_enu = earth_field_enu_ut(params.field_ut, params.inclination_deg, params.declination_deg)
        self._gyro_bias = np.array(params.gyro_bias_dps, dtype=float)

    @property
    def earth_field_enu_ut(self) -> np.ndarray:
        return self._b_enu.copy()

    @property
    def gyro_bias_dps(self) -> np.ndarray:
        """The current (possibly walking) gyro bias: the truth a gyro-offset estimate must find."""
        return self._gyro_bias.copy()

    def read(self, state: MotionState, seq: int, t_us: int) -> SimReading:
        p, rng, sc = self.params, self._rng, self.params.scales
        r_t = np.array(quat_to_matrix(state.quat_wxyz)).T  # ENU → board
        f_true = r_t @ (np.array([0.0, 0.0, 1.0]) + np.asarray(state.lin_accel_enu_g))
        m_true = r_t @ self._b_enu
        w_true = np.asarray(state.gyro_dps, dtype=float)
        if p.gyro_bias_walk_dps_rts > 0:
            self._gyro_bias += rng.normal(0, p.gyro_bias_walk_dps_rts / math.sqrt(self.rate_hz), 3)
        accel = self._wa @ f_true + np.asarray(p.accel_offset_g) + rng.normal(0, self._sigma_accel_g, 3)
        gyro = self._wg @ w_true + self._gyro_bias + rng.normal(0, self._sigma_gyro_dps, 3)
        mag = self._ws @ m_true + self._v + rng.normal(0, self._sigma_mag_ut, 3)
        ac = _quantise(accel, sc.accel_counts_per_g, p.accel_range_g)
        gc = _quantise(gyro, sc.gyro_counts_per_dps, p.gyro_range_dps)
        mc = _quantise(mag, sc.mag_counts_per_ut, p.mag_range_ut)
        pc = tc = None
        pressure = temperature = None
        if p.pressure_pa is not None:
            pc = int(round((p.pressure_pa + rng.normal(0, p.pressure_noise_pa)) * sc.pressure_counts_per_pa))
            pressure = pc / sc.pressure_counts_per_pa
        if p.temperature_c is not None:
            tc = int(round(p.temperature_c * sc.temperature_counts_per_c))
            temperature = tc / sc.temperature_counts_per_c
        return SimReading(
            seq=seq,
            t_us=t_us,
            t_s=state.t_s,
            accel_counts=ac,
            gyro_counts=gc,
            mag_counts=mc,
            pressure_counts=pc,
            temperature_counts=tc,
            scales=sc,
            accel_g=tuple(c / sc.accel_counts_per_g for c in ac),  # type: ignore[arg-type]
            gyro_dps=tuple(c / sc.gyro_counts_per_dps for c in gc),  # type: ignore[arg-type]
            mag_ut=tuple(c / sc.mag_counts_per_ut for c in mc),  # type: ignore[arg-type]
            pressure_pa=pressure,
            temperature_c=temperature,
            truth_quat_wxyz=state.quat_wxyz,
            truth_gyro_dps=state.gyro_dps,
            truth_accel_g=(float(f_true[0]), float(f_true[1]), float(f_true[2])),
            truth_mag_ut=(float(m_true[0]), float(m_true[1]), float(m_true[2])),
        )
