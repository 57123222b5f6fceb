"""`run_nxp_v7`: one NXP V7 algorithm over row arrays, NXP's stored or live magnetic calibration, one output row per input row.

Each input row shows the newest completed fusion step (step k closes at row kN+N−1); rows before the
first step closes are empty (NaN), rows of a final incomplete step hold the last step's result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.fusion.nxp_v7 import kalman, magcal
from studio.fusion.nxp_v7.angles import angles_deg
from studio.fusion.nxp_v7.data_path import (FRAME_CODES, apply_calibration, calibration_for_frame, oversample_for,
                                            step_inputs)
from studio.fusion.nxp_v7.f32 import F
from studio.fusion.nxp_v7.steps import (ALGORITHM_CODES, LOWPASS_TAU_S, Q6AG, Q9, lowpass_factor, new_step_state,
                                        run_steps)

V7_NAMES = {"3DOF_G_BASIC": "Q3", "3DOF_B_BASIC": "Q3M", "3DOF_Y_BASIC": "Q3G", "6DOF_GB_BASIC": "Q6MA",
            "6DOF_GY_KALMAN": "Q6AG", "9DOF_GBY_KALMAN": "Q9"}
"""NXP's V7 algorithm names → its packet codes (the studio's names for NXP's algorithms)."""
STORED_MODEL = 10
"""The calibration model a stored calibration counts as (valid: Q9 locks to the eCompass on its first step)."""


@dataclass(frozen=True)
class StoredCalibration:
    """A magnetic calibration loaded as NXP's stored one (board axes): Bc = invW·(B − V), field B."""

    hard_iron_ut: tuple[float, float, float]
    soft_iron_inv: tuple[tuple[float, float, float], ...]
    field_ut: float


@dataclass(frozen=True)
class NxpV7Result:
    """Per input row: quaternion (scalar first, sensor → global), angles, gyro offset; and per step."""

    quat_wxyz: np.ndarray
    angles_deg: np.ndarray
    gyro_offset_dps: np.ndarray | None
    step_rows: np.ndarray
    """Index of each step's closing row."""
    step_quat_wxyz: np.ndarray
    oversample: int
    magcal_events: tuple = ()


def nxp_code(name: str) -> str | None:
    """The NXP packet code (Q3 … Q9) for an NXP algorithm name or V7 name (case-insensitive), else None."""
    low = str(name).lower()
    for code in ALGORITHM_CODES:
        if code.lower() == low:
            return code
    for v7, code in V7_NAMES.items():
        if v7.lower() == low:
            return code
    return None


def step_constants(c: int, rate_hz: float, n: int) -> tuple[int, np.ndarray, np.float32]:
    """(round(fusion rate), the Kalman filters' constants, the basic algorithms' low-pass factor) of algorithm
    `c` sampled at `rate_hz` with `n` samples per fusion step."""
    fusion_hz = F(rate_hz / n)
    fdeltat = F(F(1.0) / fusion_hz)
    return (int(round(float(fusion_hz))), kalman.filter_constants(fdeltat, fusion_hz),
            lowpass_factor(fdeltat, LOWPASS_TAU_S.get(c, 1.0)))


def stored_for_frame(calibration: StoredCalibration, frame: str) -> tuple[np.ndarray, np.ndarray, np.float32]:
    """(V, invW, B) of a stored calibration in the build's magnetometer axes for `frame`."""
    v, w = calibration_for_frame(calibration.hard_iron_ut, calibration.soft_iron_inv, frame)
    return v, w, F(calibration.field_ut)


def reported_angles(code: str, quats: np.ndarray, frame: str, first_step: int) -> np.ndarray:
    """(S, 4) roll, pitch, yaw, compass NXP reports for steps `first_step`… of (S, 4) quaternions."""
    ang = angles_deg(quats.astype(np.float64), frame) if len(quats) else np.zeros((0, 4))
    return as_reported(code, ang, first_step)


def as_reported(code: str, ang: np.ndarray, first_step: int) -> np.ndarray:
    """(S, 4) angles of `code`'s steps `first_step`… (`angles_deg` of its quaternions) as NXP reports them, in place."""
    if code == "Q3":  # NXP forces the tilt's yaw and compass to zero
        ang[:, 2:] = 0.0
    if len(ang) and first_step == 0:  # the reset step returns before NXP computes any angle
        ang[0] = 0.0
    return ang


def run_nxp_v7(code: str, rate_hz: float, accel_g, gyro_dps, mag_ut, frame: str,
               calibration: StoredCalibration | None = None, oversample: int | None = None) -> NxpV7Result:
    """NXP V7.20's `code` algorithm (Q3 … Q9) over (rows, 3) board-axis arrays sampled at `rate_hz`."""
    n = oversample_for(rate_hz, oversample)
    rows = len(accel_g)
    ins = step_inputs(accel_g, gyro_dps, mag_ut, frame, n)
    steps = ins.accel_g.shape[0]
    c = ALGORITHM_CODES[code]
    loop_hz, params, flpf = step_constants(c, rate_hz, n)
    events: tuple = ()
    if calibration is not None:
        v, w, b = stored_for_frame(calibration, frame)
        bc = apply_calibration(ins.mag_ut, v, w)
        valid = np.full(steps, STORED_MODEL, dtype=np.int32)
        field = np.full(steps, b, dtype=np.float32)
    else:  # NXP runs its live calibration whatever the algorithm (Q3, Q3G, Q6AG just never read it)
        live = magcal.run_live(ins.mag_counts, ins.mag_ut, loop_hz)
        bc, valid, field, events = live.mag_ut, live.valid, live.field_ut, live.events
    quats = np.zeros((steps, 4), dtype=np.float32)
    offsets = np.zeros((steps, 3), dtype=np.float32)
    if steps:
        run_steps(c, FRAME_CODES[frame], ins.accel_g, np.ascontiguousarray(bc, dtype=np.float32), ins.gyro_dps,
                  ins.gyro_counts, valid.astype(np.int32), field.astype(np.float32),
                  params, flpf, quats, offsets, *new_step_state())
    newest = (np.arange(rows) + 1) // n - 1
    newest = np.minimum(newest, steps - 1)
    have = newest >= 0
    q_rows = np.full((rows, 4), np.nan)
    q_rows[have] = quats[newest[have]]
    ang_steps = reported_angles(code, quats, frame, 0)
    ang_rows = np.full((rows, 4), np.nan)
    ang_rows[have] = ang_steps[newest[have]]
    off_rows = None
    if c in (Q6AG, Q9):
        off_rows = np.full((rows, 3), np.nan)
        off_rows[have] = offsets[newest[have]]
    return NxpV7Result(quat_wxyz=q_rows, angles_deg=ang_rows, gyro_offset_dps=off_rows,
                       step_rows=np.arange(steps) * n + n - 1, step_quat_wxyz=quats.astype(np.float64),
                       oversample=n, magcal_events=events)
