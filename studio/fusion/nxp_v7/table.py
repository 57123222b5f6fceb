"""`studio fuse`'s table for an NXP V7 algorithm: rate from the times, the run, the output columns and the live calibration's events."""

from __future__ import annotations

import numpy as np

from studio.fusion.nxp_v7.batch import StoredCalibration, run_nxp_v7
from studio.fusion.table import OFFSET_COLUMNS, ORIENTATION_COLUMNS

SENSORS_READ = {"Q3": ("accel_g",), "Q3M": ("mag_ut",), "Q3G": ("gyro_dps",), "Q6MA": ("accel_g", "mag_ut"),
                "Q6AG": ("accel_g", "gyro_dps"), "Q9": ("accel_g", "gyro_dps", "mag_ut")}
"""What each NXP algorithm reads (NXP fuses every sensor each step; these are the ones its output depends on)."""
MAGCAL_COLUMNS = ("t_s", "model", "V_x", "V_y", "V_z", *(f"invW_{i}{j}" for i in range(3) for j in range(3)),
                  "B_ut", "fit_error_pct", "accepted")
DEFAULT_RATE_HZ = 100.0


def sample_rate_hz(t_s: np.ndarray) -> float:
    """The rate of a fixed-rate input: 1 / median spacing of its finite times (100 Hz without any)."""
    t = np.asarray(t_s, dtype=np.float64)
    d = np.diff(t[np.isfinite(t)])
    d = d[d > 0]
    return float(1.0 / np.median(d)) if len(d) else DEFAULT_RATE_HZ


def stored_calibration(cal) -> StoredCalibration:
    """A `MagCalibration` (studio's) as NXP's stored calibration."""
    return StoredCalibration(tuple(float(x) for x in cal.hard_iron_ut),
                             tuple(tuple(float(x) for x in row) for row in cal.soft_iron_inv),
                             float(cal.field_ut))


def nxp_fuse_table(code: str, t_in, accel_g, gyro_dps, mag_ut, frame: str, calibration=None,
                   oversample: int | None = None):
    """(header, table, magcal header, magcal table) of NXP's `code` over rows; NaN = empty cell."""
    cal = stored_calibration(calibration) if calibration is not None else None
    res = run_nxp_v7(code, sample_rate_hz(t_in), accel_g, gyro_dps, mag_ut, frame, cal, oversample)
    header = list(ORIENTATION_COLUMNS)
    cols = [np.asarray(t_in, dtype=np.float64)[:, None], res.quat_wxyz, res.angles_deg]
    if res.gyro_offset_dps is not None:
        header += OFFSET_COLUMNS
        cols.append(res.gyro_offset_dps)
    t = np.asarray(t_in, dtype=np.float64)
    events = [(t[res.step_rows[e.step]], e.model, *e.hard_iron_ut, *np.ravel(e.soft_iron_inv), e.field_ut,
               e.fit_error_pct, 1.0 if e.accepted else 0.0) for e in res.magcal_events]
    ev = np.array(events, dtype=np.float64).reshape(len(events), len(MAGCAL_COLUMNS))
    return tuple(header), np.hstack(cols), MAGCAL_COLUMNS, ev
