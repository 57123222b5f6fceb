"""NXP V7's sensor data path up to the fusion step: integer counts, the board HAL's axes per frame, N-sample FIFOs and their truncated means.

Counts: accelerometer 8192/g, gyro 16/(°/s), magnetometer 10/µT (FXOS8700 + FXAS21002 as NXP's
FRDM-FXS-MULT2-B HAL sees them), clipped to int16. The HAL maps board axes to the build's body axes:
Android as they are; Win8 the same with the accelerometer negated (gravity-positive); NED body x = board
y, y = board x, z = −board z for gyro and magnetometer, and the accelerometer (−y, −x, z) of the board.
Each fusion step takes N rows; its means are integer sums divided by N with C's truncation toward zero,
then scaled to float32 units, and the magnetometer mean is calibrated as Bc = invW·(Bs − V).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.fusion.nxp_v7.f32 import F

ACCEL_COUNTS_PER_G = 8192
GYRO_COUNTS_PER_DPS = 16
MAG_COUNTS_PER_UT = 10
MAX_COUNTS = 32767
G_PER_COUNT = F(1.0) / F(ACCEL_COUNTS_PER_G)
DPS_PER_COUNT = F(1.0) / F(GYRO_COUNTS_PER_DPS)
UT_PER_COUNT = F(1.0) / F(MAG_COUNTS_PER_UT)
FUSION_TARGET_HZ = 40.0
FRAME_CODES = {"NED": 0, "Android": 1, "Win8": 2}

NED_MAG_AXES = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], dtype=np.float64)
"""Board → NED body axes for gyro and magnetometer (its own inverse); calibrations move with it."""


def oversample_for(rate_hz: float, oversample: int | None = None) -> int:
    """N, the samples per fusion step: `oversample`, else round(rate / 40) (at least 1)."""
    if oversample is not None:
        if int(oversample) < 1:
            raise ValueError(f"oversample must be at least 1, not {oversample}")
        return int(oversample)
    return max(1, int(round(rate_hz / FUSION_TARGET_HZ)))


def to_counts(values: np.ndarray, counts_per_unit: int) -> np.ndarray:
    """Readings as NXP's integer counts: round(x·scale), clipped to ±32767 (non-finite → 0)."""
    v = np.asarray(values, dtype=np.float64) * counts_per_unit
    v = np.where(np.isfinite(v), v, 0.0)
    return np.clip(np.rint(v), -MAX_COUNTS, MAX_COUNTS).astype(np.int32)


def hal_axes(accel: np.ndarray, gyro: np.ndarray, mag: np.ndarray, frame: str):
    """Counts in the build's body axes for `frame` (NXP's HAL for this board)."""
    if frame == "Android":
        return accel, gyro, mag
    if frame == "Win8":
        return -accel, gyro, mag
    swap = lambda c: np.stack([c[:, 1], c[:, 0], -c[:, 2]], axis=1)  # noqa: E731
    return np.stack([-accel[:, 1], -accel[:, 0], accel[:, 2]], axis=1), swap(gyro), swap(mag)


def truncated_means(counts: np.ndarray, n: int) -> np.ndarray:
    """Per step of `n` rows, the integer mean with C division (toward zero); (steps, 3) int32."""
    steps = counts.shape[0] // n
    sums = counts[: steps * n].reshape(steps, n, 3).astype(np.int64).sum(axis=1)
    return (np.sign(sums) * (np.abs(sums) // n)).astype(np.int32)


def calibration_for_frame(hard_iron_ut, soft_iron_inv, frame: str):
    """(V, invW) in the build's magnetometer axes for a calibration given in board axes."""
    v = np.asarray(hard_iron_ut, dtype=np.float64).reshape(3)
    w = np.asarray(soft_iron_inv, dtype=np.float64).reshape(3, 3)
    if frame == "NED":
        p = NED_MAG_AXES
        return p @ v, p @ w @ p
    return v, w


def apply_calibration(bs: np.ndarray, v: np.ndarray, inv_w: np.ndarray) -> np.ndarray:
    """Bc = invW·(Bs − V) in float32 with NXP's summation order; bs (steps, 3) float32."""
    v32 = np.asarray(v, dtype=np.float32)
    w32 = np.asarray(inv_w, dtype=np.float32)
    t = (bs - v32[None, :]).astype(np.float32)
    out = np.empty_like(t)
    for i in range(3):
        out[:, i] = (w32[i, 0] * t[:, 0] + w32[i, 1] * t[:, 1]) + w32[i, 2] * t[:, 2]
    return out


@dataclass(frozen=True)
class StepInputs:
    """What NXP's algorithms see per fusion step (body axes of the frame's build, float32 units)."""

    n: int
    """Samples per step."""
    accel_g: np.ndarray
    """(steps, 3) accelerometer means, g."""
    mag_counts: np.ndarray
    """(steps, 3) int32 magnetometer means, counts (what the live calibration's buffer stores)."""
    mag_ut: np.ndarray
    """(steps, 3) uncalibrated magnetometer means, µT."""
    gyro_dps: np.ndarray
    """(steps, 3) gyro means, °/s."""
    gyro_counts: np.ndarray
    """(steps, n, 3) int32 gyro counts of every sample."""


def step_inputs(accel_g, gyro_dps, mag_ut, frame: str, n: int) -> StepInputs:
    """The step means and gyro FIFOs of row arrays (board axes, g, °/s, µT) for `frame` with N = `n`."""
    a, w, m = hal_axes(to_counts(accel_g, ACCEL_COUNTS_PER_G), to_counts(gyro_dps, GYRO_COUNTS_PER_DPS),
                       to_counts(mag_ut, MAG_COUNTS_PER_UT), frame)
    steps = a.shape[0] // n
    a_mean, w_mean, m_mean = truncated_means(a, n), truncated_means(w, n), truncated_means(m, n)
    return StepInputs(
        n=n,
        accel_g=(a_mean.astype(np.float32) * G_PER_COUNT).astype(np.float32),
        mag_counts=m_mean,
        mag_ut=(m_mean.astype(np.float32) * UT_PER_COUNT).astype(np.float32),
        gyro_dps=(w_mean.astype(np.float32) * DPS_PER_COUNT).astype(np.float32),
        gyro_counts=np.ascontiguousarray(w[: steps * n].reshape(steps, n, 3)),
    )
