"""`studio export --to nxp-csv`: the NXP Sensor Fusion Toolbox's data-logging CSV, so old analysis scripts keep working.

The Windows Toolbox (Toolbox/Form.cs, V4.22) logs one row per update with these 49 columns, numbers
in its text boxes' fixed-point formats, and ends every line (the header too) with a bare CR. This
writer does the same, one row per decoded sample:

- On Time (s): board time; without one, host time; without that, 0.01 s per sample.
- Algorithm / Coordinates: the Toolbox's names (Acc, Mag, Gyro, Acc+Mag, Acc+Gyro, Acc+Mag+Gyro;
  Aerospace, Android, Windows 8) of the studio estimator and frame used. The reference algorithms
  (vqf, fusion; vqf6d, fusion6d), which the Toolbox never had, get the name of their sensor set
  (Acc+Mag+Gyro; Acc+Gyro).
- Roll, Pitch, Compass, q0–q3: that estimator's output in the frame (q0 ≥ 0, as the Toolbox rebuilds
  q0 from q1–q3). Before it has an orientation: 0° and (1, 0, 0, 0), the Toolbox's power-on values.
- Accelerometer, Magnetometer: calibrated, in the frame's device axes and accelerometer sign (what the
  firmware sends). Gyroscope: raw, offset not removed (also what the firmware sends). A sensor missing
  from a sample holds its last value, as the Toolbox display does (0 before the first).
- Ang Vel: Kalman filters and the reference algorithms (their own offset estimate): gyro minus the
  estimated offset; gyro-only: the gyro; other algorithms: the NXP "virtual gyro" from successive
  orientations (not low-pass filtered here).
- Acceleration (g): computed from Acc and the quaternion with the Toolbox's own per-frame formulas.
- Hard iron, Soft iron, Measurements, Fit Error %, Geomagnetic field, Inclination: the board's own
  magnetic calibration packets when the stream has them (NXP boards), else the export's magnetic
  calibration, else NXP's power-on calibration (V = 0, invW = I, B = 50 µT, fit error 100 %); all in
  the frame's device axes.
- Orientation error, Gyro offset error: from the board's V4.22 Kalman packets when present, else 0.
  Gyro offset: the studio Kalman filter's or the reference algorithm's estimate (or the board's
  packets), else 0.
- Altitude (m), Temp (C): the studio altitude estimator on the pressure readings, or the board's
  altitude packets; the temperature reading; else 0.
"""

from __future__ import annotations

import math
from typing import TextIO

import numpy as np

from studio.calibration.magnetic import MagCalibration
from studio.export.progress import SILENT, Progress
from studio.export.session import Session, fuse
from studio.rotations import quat_mul_np
from studio.samples import Event

NXP_COLUMNS = (
    "On Time (s)", "Algorithm", "Coordinates", "Roll (deg)", "Pitch (deg)", "Compass (deg)",
    "Accelerometer (g) X", "Accelerometer (g) Y", "Accelerometer (g) Z",
    "Magnetometer (uT) X", "Magnetometer (uT) Y", "Magnetometer (uT) Z",
    "Gyroscope (deg/s) X", "Gyroscope (deg/s) Y", "Gyroscope (deg/s) Z",
    "q0", "q1", "q2", "q3",
    "Ang Vel (deg/s) X", "Ang Vel (deg/s) Y", "Ang Vel (deg/s) Z",
    "Acceleration (g) X", "Acceleration (g) Y", "Acceleration (g) Z",
    "Hard iron (uT) X", "Hard iron (uT) Y", "Hard iron (uT) Z",
    "Soft iron XX", "Soft iron YY", "Soft iron ZZ", "Soft iron XY", "Soft iron XZ", "Soft iron YZ",
    "Measurements", "Fit Error %", "Geomagnetic field (uT)", "Inclination (deg)",
    "Orientation error (deg) X", "Orientation error (deg) Y", "Orientation error (deg) Z",
    "Gyro offset (deg/s) X", "Gyro offset (deg/s) Y", "Gyro offset (deg/s) Z",
    "Gyro offset error (deg/s) X", "Gyro offset error (deg/s) Y", "Gyro offset error (deg/s) Z",
    "Altitude (m)", "Temp (C)",
)
"""The Toolbox's header, in its order (Form.cs checkBoxRecord_CheckedChanged)."""

_DECIMALS = (3, None, None, 1, 1, 1, 3, 3, 3, 1, 1, 1, 2, 2, 2, 4, 4, 4, 4, 2, 2, 2, 3, 3, 3, 1, 1, 1,
             3, 3, 3, 3, 3, 3, 0, 1, 1, 1, 3, 3, 3, 3, 3, 3, 4, 4, 4, 3, 2)
"""Digits after the point of each column, as the Toolbox's ToString("F<n>") formats (None: text)."""

TOOLBOX_ALGORITHMS = {"tilt": "Acc", "compass2d": "Mag", "gyro": "Gyro", "ecompass": "Acc+Mag",
                      "kalman6": "Acc+Gyro", "kalman9": "Acc+Mag+Gyro",
                      # the reference algorithms have no Toolbox entry: the column names their sensor set
                      "vqf": "Acc+Mag+Gyro", "vqf6d": "Acc+Gyro", "fusion": "Acc+Mag+Gyro", "fusion6d": "Acc+Gyro"}
TOOLBOX_COORDINATES = {"NED": "Aerospace", "Android": "Android", "Win8": "Windows 8"}
LINE_END = "\r"

_P_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def _device_matrix(frame: str | None) -> np.ndarray:
    """Board axes → the frame's device axes (its own inverse: the NED map is a 180° turn)."""
    return _P_NED if frame == "NED" else np.eye(3)


def _accel_sign_matrix(frame: str) -> np.ndarray:
    """Board specific force → the frame's accelerometer reading (studio.fusion.frames.device_accel)."""
    if frame == "NED":
        return -_P_NED
    if frame == "Win8":
        return -np.eye(3)
    return np.eye(3)


def _ffill(a: np.ndarray, default: np.ndarray | float) -> np.ndarray:
    """Forward-fills non-finite rows of a (N,) or (N, k) array; rows before the first value get `default`."""
    a = np.array(a, dtype=float, copy=True)
    ok = np.isfinite(a) if a.ndim == 1 else np.isfinite(a).all(axis=1)
    idx = np.where(ok, np.arange(len(a)), -1)
    np.maximum.accumulate(idx, out=idx)
    out = a[np.maximum(idx, 0)]
    out[idx < 0] = default
    return out


def _event_rows(session: Session, kind: str, width: int, getter) -> np.ndarray:
    """(N, width) values of the latest `kind` event before each row (NaN where none yet)."""
    n = len(session)
    out = np.full((n, width), np.nan)
    for logged in session.events:
        item = logged.item
        if isinstance(item, Event) and item.kind == kind and logged.sample_index < n:
            try:
                vals = getter(item.fields)
            except (KeyError, TypeError, ValueError, IndexError):
                continue
            if vals is not None:
                out[logged.sample_index] = vals
    return _ffill(out, np.nan)


def _mag_fields(cal: MagCalibration) -> list[float]:
    w = cal.soft_iron_inv
    return [*cal.hard_iron_ut, *np.ravel(w), float(cal.points_used), cal.fit_error_pct, cal.field_ut,
            math.nan if cal.inclination_deg is None else cal.inclination_deg]


def _mag_event_fields(f) -> list[float] | None:
    v = [float(c) for c in f["hard_iron_ut"]]
    w = np.asarray(f["soft_iron_inv"], dtype=float).reshape(9)
    inc = f.get("inclination_deg")
    return [*v, *w, float(f.get("buffer_count") or 0), float(f["fit_error_pct"]), float(f["field_ut"]),
            math.nan if inc is None else float(inc)]


def _reframe_mag(rows: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Hard iron and invW rows (N, ≥12) moved by the axis change m: V → m·V, invW → m·invW·mᵀ."""
    out = rows.copy()
    out[:, 0:3] = rows[:, 0:3] @ m.T
    w = rows[:, 3:12].reshape(-1, 3, 3)
    out[:, 3:12] = (m @ w @ m.T).reshape(-1, 9)
    return out


def virtual_gyro_dps(t_s: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """Device-frame angular rate from successive orientations (NaN where either is missing or dt ≤ 0).

    q rotates device vectors into the global frame, so q_k = q_{k-1} ⊗ δq with δq in device axes:
    ω = 2·vec(conj(q_{k-1}) ⊗ q_k) / dt (the small-angle form, as NXP's virtual gyro).
    """
    out = np.full((len(t_s), 3), np.nan)
    if len(t_s) < 2:
        return out
    prev, cur = quat_wxyz[:-1], quat_wxyz[1:]
    conj = prev * np.array([1.0, -1.0, -1.0, -1.0])
    d = quat_mul_np(conj, cur)
    d = d * np.where(d[:, :1] < 0, -1.0, 1.0)
    dt = np.diff(t_s)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = 2.0 * d[:, 1:] / dt[:, None] * (180.0 / math.pi)
    ok = np.isfinite(w).all(axis=1) & (dt > 0)
    out[1:][ok] = w[ok]
    return out


def toolbox_acceleration_g(frame: str, acc: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The Toolbox's linear acceleration from its Acc column and quaternion (Form.cs UpdateGUI)."""
    q0, q1, q2, q3 = q.T
    rxz = 2.0 * q1 * q3 - 2.0 * q0 * q2
    ryz = 2.0 * q2 * q3 + 2.0 * q0 * q1
    rzz = 2.0 * q0 * q0 + 2.0 * q3 * q3 - 1.0
    r = np.stack([rxz, ryz, rzz], axis=1)
    if frame == "NED":  # gravity positive
        return -acc + r
    if frame == "Win8":  # ENU, gravity positive
        return -acc - r
    return acc - r  # Android: ENU, acceleration positive


def nxp_table(session: Session, algorithm: str, frame: str, progress: Progress = SILENT) -> np.ndarray:
    """The (N, 47) numeric columns of the Toolbox CSV (every column but Algorithm and Coordinates)."""
    n = len(session)
    task = progress.task("fusing", 2)
    res, est = fuse(session, algorithm, frame)
    task.advance(1)
    p = _device_matrix(frame)
    t = session.t_s.copy()
    if not np.isfinite(t).any():
        t = session.host_t_s - (np.nanmin(session.host_t_s) if np.isfinite(session.host_t_s).any() else 0.0)
    if not np.isfinite(t).any():
        t = np.arange(n) * 0.01
    t = _ffill(t, 0.0)

    quat = res.quat_wxyz.copy()
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    have_q = np.isfinite(quat).all(axis=1)
    quat[~have_q] = (1.0, 0.0, 0.0, 0.0)
    ang = np.where(np.isfinite(res.angles_deg), res.angles_deg, 0.0)

    acc = _ffill(session.cal["accel_g"] @ _accel_sign_matrix(frame).T, 0.0)
    mag = _ffill(session.cal["mag_ut"] @ p.T, 0.0)
    gyr_dev = session.raw["gyro_dps"] @ p.T
    gyr = _ffill(gyr_dev, 0.0)

    offset = res.gyro_offset_dps
    if offset is not None:  # the Kalman filters, and the reference algorithms' own offset estimates
        angvel = gyr_dev - offset
    elif algorithm == "gyro":
        angvel = gyr_dev
    else:
        angvel = virtual_gyro_dps(_fusion_t(session), np.where(have_q[:, None], quat, np.nan))
    angvel = _ffill(angvel, 0.0)
    lin = toolbox_acceleration_g(frame, acc, quat)

    # magnetics: the board's packets (already in its frame's device axes), else the export's calibration
    board_frame = session.frame or frame
    mag_rows = _event_rows(session, "mag_cal", 16, _mag_event_fields)
    mag_rows = _reframe_mag(mag_rows, p @ _device_matrix(board_frame))
    fallback = np.array(_mag_fields(session.calibration.magnetic or MagCalibration()), dtype=float)
    fallback[:12] = _reframe_mag(fallback[None, :], p)[0, :12]
    missing = ~np.isfinite(mag_rows[:, :15]).all(axis=1)
    mag_rows[missing] = fallback
    mag_rows = np.where(np.isfinite(mag_rows), mag_rows, 0.0)
    w = mag_rows[:, 3:12]
    soft = w[:, [0, 4, 8, 1, 2, 5]]  # XX, YY, ZZ, XY, XZ, YZ

    # Kalman state: the board's V4.22 packets; the gyro offset from the studio filter first
    kal_err = _event_rows(session, "kalman", 3, lambda f: f["orientation_error_deg"])
    kal_off = _event_rows(session, "kalman", 3, lambda f: f["gyro_offset_dps"])
    kal_off_err = _event_rows(session, "kalman", 3, lambda f: f["gyro_offset_error_dps"])
    if offset is not None:
        kal_off = np.where(np.isfinite(offset), offset, kal_off)
    kal_err, kal_off, kal_off_err = (np.where(np.isfinite(a), a, 0.0) for a in (kal_err, kal_off, kal_off_err))

    # altitude and temperature
    alt = np.full(n, np.nan)
    if np.isfinite(session.raw["pressure_pa"]).any():
        ares, _ = fuse(session, "altitude", frame)
        alt = ares.columns.get("altitude_m", alt)
    alt_ev = _event_rows(session, "altitude", 2, lambda f: [f["altitude_m"], f["temperature_c"]])
    alt = np.where(np.isfinite(alt), alt, alt_ev[:, 0])
    temp = np.where(np.isfinite(session.raw["temperature_c"]), session.raw["temperature_c"], np.nan)
    temp = np.where(np.isfinite(temp), temp, alt_ev[:, 1])
    alt, temp = _ffill(alt, 0.0), _ffill(temp, 0.0)
    task.advance(1)
    task.done()

    cols = [t[:, None], ang[:, [0, 1, 3]], acc, mag, gyr, quat, angvel, lin, mag_rows[:, 0:3], soft,
            mag_rows[:, 12:16], kal_err, kal_off, kal_off_err, alt[:, None], temp[:, None]]
    table = np.hstack(cols)
    return np.where(np.isfinite(table), table, 0.0)


def _fusion_t(session: Session) -> np.ndarray:
    return session.fusion_inputs()[0]


def export_nxp_csv(session: Session, out: TextIO, algorithm: str, frame: str, progress: Progress = SILENT) -> int:
    """Writes the Toolbox CSV of `session` (one algorithm, one frame) to `out`; returns the row count."""
    if algorithm not in TOOLBOX_ALGORITHMS:
        raise ValueError(f"the NXP Toolbox has no algorithm for {algorithm!r}; choose one of "
                         f"{', '.join(TOOLBOX_ALGORITHMS)}")
    table = nxp_table(session, algorithm, frame, progress)
    fields = []
    for name, d in zip(NXP_COLUMNS, _DECIMALS):
        if name == "Algorithm":
            fields.append(TOOLBOX_ALGORITHMS[algorithm])
        elif name == "Coordinates":
            fields.append(TOOLBOX_COORDINATES[frame])
        else:
            fields.append(f"%.{d}f")
    fmt = ",".join(fields)
    out.write(",".join(NXP_COLUMNS) + LINE_END)
    task = progress.task("writing NXP CSV", len(table))
    for start in range(0, len(table), 20000):
        block = table[start:start + 20000].tolist()
        out.write("".join(fmt % tuple(row) + LINE_END for row in block))
        task.advance(len(block))
    task.done()
    return len(table)
