"""The arrays an estimator's batch run takes from `SampleArrays`, and the `studio fuse` output table it gives."""

from __future__ import annotations

import math

import numpy as np

ORIENTATION_COLUMNS = ("t_s", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "compass_deg")
OFFSET_COLUMNS = ("gyro_offset_x_dps", "gyro_offset_y_dps", "gyro_offset_z_dps")
MAG_STATUS_COLUMNS = ("mag_disturbed_since_s", "mag_disturbed_reason", "mag_disturbed")
"""What `--mag-status` adds for the algorithms that judge the field (kalman9, vqf, fusion), from their
`MagStatusColumns`: the sample time the disturbance began and its reason (text; both empty when not
disturbed), then, last as it always was, the flag (1 while the heading coasts on the gyro, else 0)."""
REASON_COLUMN = "mag_disturbed_reason"


def samples_to_arrays(samples, nominal_dt_s: float = 0.01):
    """`fusion_arrays` of a list of samples."""
    from studio.sources import SampleArrays

    return fusion_arrays(SampleArrays.from_samples(samples), nominal_dt_s)


def fusion_arrays(arrays, nominal_dt_s: float = 0.01):
    """(t_as_given, t_for_fusion, accel, gyro, mag, pressure, temperature) arrays from `SampleArrays`.

    Missing readings are NaN rows; a present but non-finite vector becomes an all-inf row so the
    estimator drops and counts it rather than taking it for "no reading". A sample without time gets
    the previous time plus `nominal_dt_s`, as the live clock does.
    """
    present = arrays.present
    t_in = arrays.t_s.copy()
    t_in[~present["t_s"]] = np.nan
    t = _fusion_times(t_in, present["t_s"], nominal_dt_s)
    vecs = []
    for name in ("accel_g", "gyro_dps", "mag_ut"):
        v = getattr(arrays, name).copy()
        ok = present[name]
        v[~ok] = np.nan
        v[ok & ~np.isfinite(v).all(axis=1)] = np.inf
        vecs.append(v)
    pres = arrays.pressure_pa.copy()
    ok = present["pressure_pa"]
    pres[~ok] = np.nan
    pres[ok & ~np.isfinite(pres)] = np.inf
    temp = arrays.temperature_c.copy()
    temp[~present["temperature_c"]] = np.nan
    return (t_in, t, *vecs, pres, temp)


def _fusion_times(t_in: np.ndarray, has_t: np.ndarray, nominal_dt_s: float) -> np.ndarray:
    """Given times, and for rows without one the last finite time plus `nominal_dt_s` (0 at the start)."""
    t = t_in.copy()
    missing = np.flatnonzero(~has_t)
    if not len(missing):
        return t
    # the previous time is the last finite row before, given or itself made up: step by step, since
    # repeated additions round differently from a multiplication
    idx = np.arange(len(t))
    last_given = np.maximum.accumulate(np.where(has_t & np.isfinite(t_in), idx, -1)).tolist()
    given = t_in.tolist()
    made_i, made_t = -1, 0.0
    for i in missing.tolist():
        j = last_given[i]
        if made_i > j:
            cur = made_t + nominal_dt_s
        elif j >= 0:
            cur = given[j] + nominal_dt_s
        else:
            cur = 0.0
        t[i] = cur
        if math.isfinite(cur):
            made_i, made_t = i, cur
    return t


def result_table(t_in, res, est, mag_status: bool = False) -> tuple[tuple[str, ...], np.ndarray]:
    """Header and (N, k) float table of the fuse output (NaN = empty cell); `mag_status` adds
    MAG_STATUS_COLUMNS after the rest for an estimator that judges the field (the reason's cells are
    empty here: `result_texts` gives them)."""
    header = list(ORIENTATION_COLUMNS)
    cols = [t_in[:, None], res.quat_wxyz, res.angles_deg]
    if res.gyro_offset_dps is not None:
        header += OFFSET_COLUMNS
        cols.append(res.gyro_offset_dps)
    for name in getattr(est, "extra_columns", ()):
        header.append(name)
        cols.append(res.columns[name][:, None])
    status = res.mag_status
    if mag_status and status is not None:
        header += MAG_STATUS_COLUMNS
        cols += [status.since_s[:, None], np.full((len(t_in), 1), np.nan), status.disturbed[:, None]]
    return tuple(header), np.hstack(cols)


def result_texts(res, header) -> dict[int, np.ndarray]:
    """The text cells of a `result_table` by column (`number_csv.with_texts`): the reason, when it is there."""
    if REASON_COLUMN not in header:
        return {}
    return {list(header).index(REASON_COLUMN): res.mag_status.reason}
