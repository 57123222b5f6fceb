"""The Kalman filters' per-sample work over arrays: fusion periods cut from a batch, and every row's output from the periods' closes.

Per sample, the live `update()` multiplies gyro increments into the fusion period's rotation and adds
the readings to the period's sums; only the once-per-period Kalman step (`KalmanCore.close_block`) is
sequential. Here the increments are built with numpy, the period's rotation up to each row is a
segmented prefix product (Hillis–Steele scan, log₂ of the period length in numpy passes) and the sums
are `np.add.reduceat` (`fusion_periods`). `KalmanEstimator.update_batch` runs `close_block` once per
closed period, and `row_outputs` turns the states after the closes into the outputs between them,
q_start ⊗ D ⊗ exp(−b·τ), for all rows at once. Results equal the live path to rounding.

No filter math and no estimator state here: this module imports neither, so nothing imports in a circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.fusion import frames
from studio.rotations import quat_from_rotvec_np, quat_mul_np, quat_normalise_np, quat_rotate_np

_RAD = math.pi / 180.0
_DEG = 180.0 / math.pi

_CHUNK_ROWS = 65536
"""Rows per slice of the elementwise output maths: its dozens of passes run in cache, not from memory."""


def _chunks(n: int):
    return (slice(a, a + _CHUNK_ROWS) for a in range(0, n, _CHUNK_ROWS))


def _segmented_prefix_product(q: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Inclusive prefix quaternion product within runs of equal `seg` (earlier factors on the left)."""
    out = q.copy()
    n = len(q)
    s = 1
    while s < n:
        same = seg[s:] == seg[:-s]
        if not same.any():
            break
        idx = np.nonzero(same)[0] + s
        out[idx] = quat_mul_np(out[idx - s], out[idx])
        s *= 2
    return out


def _tuples(a: np.ndarray) -> list[tuple]:
    """The rows of a 2-D array as tuples of floats.

    Zipped from the columns: `a.tolist()` would first build a list per row, and a few hundred thousand
    lists alive at once set off the garbage collector's full passes (0.5 s of a 1 M-sample run),
    whereas a tuple of floats drops out of its bookkeeping at the first young-generation pass.
    """
    return list(zip(*a.T.tolist()))


def _means(a: np.ndarray) -> list:
    """Mean readings as tuples, None for a NaN row (a period without a reading: what Block holds)."""
    out = _tuples(a)
    for j in np.flatnonzero(np.isnan(a[:, 0])).tolist():
        out[j] = None
    return out


@dataclass(frozen=True)
class Periods:
    """A batch's fusion periods: row arrays over the batch's valid rows, and the closed periods' inputs.

    seg: period index of each row; seg_start: first row of each period; close_idx: the rows that close
    one (each belongs to the period it closes); gyro_delta: (n, 4) rotation of the held gyro rates from
    the period's start through each row; tau_s: (n,) time from the period's start through each row;
    closed: the closed periods' inputs as arrays, one row per closed period, in the order of `Block`'s
    fields (t_s, tau_s, accel_g, mag_ut, gyro_dps (k, 3), NaN rows where the period had no such
    reading, gyro_seen, gyro_delta (k, 4)); `closed_columns` gives them as Python values; grid_index: the last row's fusion
    grid line count (⌊(t − t₀)·fusion_hz⌋); rate_rad_s: the gyro rate held at the last row, None before
    any; open_sums: the readings after the last close, {"accel"|"mag"|"gyro": ([sum x, y, z], count)};
    relock_periods: the period of each relock row (`fusion_periods`), in order.
    """

    seg: np.ndarray
    seg_start: np.ndarray
    close_idx: np.ndarray
    gyro_delta: np.ndarray
    tau_s: np.ndarray
    closed: tuple[list, ...]
    grid_index: int
    rate_rad_s: tuple[float, float, float] | None
    open_sums: dict[str, tuple[list[float], int]]
    relock_periods: np.ndarray

    def closed_columns(self, j0: int = 0, j1: int | None = None) -> tuple[list, ...]:
        """Closed periods j0 … j1 − 1 as columns of Python values, in `Block`'s order (None: no reading):
        built in C loops, since the Python loop over them must see no numpy scalars or per-item conversions."""
        sl = slice(j0, j1)
        t, tau, acc, mag, gyr, seen, D = (c[sl] for c in self.closed)
        return (t.tolist(), tau.tolist(), _means(acc), _means(mag), _means(gyr), seen.tolist(), _tuples(D))

    @property
    def n_rows(self) -> int:
        return len(self.seg)

    @property
    def open_rows(self) -> bool:
        """Whether rows follow the last close (a period still open at the end of the batch)."""
        return self.n_rows > (int(self.close_idx[-1]) + 1 if len(self.close_idx) else 0)


def fusion_periods(t_s: np.ndarray, dt_s: np.ndarray, readings: dict[str, tuple[np.ndarray, np.ndarray]],
                   fusion_hz: float, relock_rows: np.ndarray | None = None) -> Periods:
    """The fusion periods of finite, ordered-as-received sample times t_s with integration steps dt_s.

    readings: {"accel": (accel_g, ok), "mag": (mag_ut, ok), "gyro": (gyro_dps, ok)}, (n, 3) arrays and
    the rows where each is a reading. A sample crossing a 1/fusion_hz grid line closes the period it
    belongs to, as in `update()`. relock_rows: sorted rows before which the magnetic calibration changed
    (`magnetic_calibration_changed`): the magnetometer readings of their period before them are
    dropped, as `update()` drops them, and `relock_periods` names their periods.
    """
    n = len(t_s)
    gyr, gyr_ok = readings["gyro"]
    # held gyro rate (rad/s) and the increments; identity before the first reading
    last = np.maximum.accumulate(np.where(gyr_ok, np.arange(n), -1))
    seen = last >= 0
    rate = np.where(seen[:, None], gyr[np.maximum(last, 0)], 0.0) * _RAD

    k = np.floor((t_s - t_s[0]) * fusion_hz)
    close = np.zeros(n, bool)
    close[1:] = k[1:] != k[:-1]
    seg = np.cumsum(close) - close  # period index of each row (closes belong to their own period)
    seg_start = np.r_[0, np.nonzero(close)[0] + 1]
    D = np.empty((n, 4))
    # in cache-sized slices that each begin a period, so that no product runs across a slice's edge
    starts = np.r_[seg_start, n]
    edges = np.unique(np.r_[0, starts[np.searchsorted(seg_start, np.arange(_CHUNK_ROWS, n, _CHUNK_ROWS))], n])
    for a, b in zip(edges[:-1].tolist(), edges[1:].tolist()):
        inc = quat_from_rotvec_np(rate[a:b] * dt_s[a:b, None])
        D[a:b] = _segmented_prefix_product(inc, seg[a:b])
    cum = np.cumsum(dt_s)
    start_of_row = seg_start[seg]
    tau = cum - cum[start_of_row] + dt_s[start_of_row]

    relock = np.zeros(0, int) if relock_rows is None else np.asarray(relock_rows, int)
    if len(relock):
        mag, mag_ok = readings["mag"]
        mag_ok = mag_ok.copy()
        for r in relock.tolist():
            mag_ok[seg_start[seg[r]]:r] = False
        readings = dict(readings, mag=(mag, mag_ok))
    close_idx = np.nonzero(close)[0]
    nclose = len(close_idx)
    end = int(close_idx[-1]) + 1 if nclose else 0
    # accelerometer and magnetometer readings in the period's start frame, as `update()` sums them
    readings = dict(readings)
    for key in ("accel", "mag"):
        a, m = readings[key]
        turned = np.full_like(a, np.nan)  # rows that are no reading stay no reading (and raise no float warning)
        turned[m] = quat_rotate_np(D[m], a[m])
        readings[key] = (turned, m)

    def means(a, m):
        """Each closed period's mean reading, a NaN row when it had none."""
        if not nclose:
            return np.empty((0, 3))
        v = np.where(m[:end, None], a[:end], 0.0)
        s = np.add.reduceat(v, seg_start[:nclose], axis=0)
        c = np.add.reduceat(m[:end].astype(int), seg_start[:nclose])
        # s / c is Python's s[i] / c (one IEEE division each)
        out = s / np.maximum(c, 1)[:, None]
        out[c == 0] = np.nan
        return out

    closed = (t_s[close_idx], tau[close_idx], means(*readings["accel"]), means(*readings["mag"]),
              means(gyr, gyr_ok), seen[close_idx], D[close_idx])
    open_sums = {}
    for key, (a, m) in readings.items():
        s = [0.0, 0.0, 0.0]
        rows = a[end:][m[end:]].tolist()
        for row in rows:  # one reading at a time, as `update()` adds them (numpy's pairwise sum would not)
            s[0] += row[0]; s[1] += row[1]; s[2] += row[2]
        open_sums[key] = (s, len(rows))
    return Periods(seg, seg_start, close_idx, D, tau, closed, int(k[-1]) if n else 0,
                   tuple(rate[-1].tolist()) if n and seen[-1] else None, open_sums, seg[relock])


def timed_rows(rows: np.ndarray, at_rows) -> tuple[np.ndarray, bool]:
    """(positions among the timed `rows` of the rows `at_rows` (None: none), whether one falls after the
    last): a change before a row without a time takes effect at the next timed row."""
    pos = np.unique(np.searchsorted(rows, np.asarray(at_rows if at_rows is not None else [], int)))
    return pos[pos < len(rows)], bool(len(pos) and pos[-1] == len(rows))


def row_states(per: Periods, after_close: list, before=math.nan) -> np.ndarray:
    """(n,) per-row value of a state recorded after each close: a row sees the state its period started
    from (after the previous close), a close row the state after its own close; `before` (NaN) before any
    close. Numbers give a float array, anything else (the reasons' text) an object array."""
    after = np.asarray(after_close, dtype=float if isinstance(before, float) else object)
    start = np.r_[np.array([before], dtype=after.dtype), after]
    out = start[np.minimum(per.seg, len(after))]
    out[per.close_idx] = after
    return out


def row_outputs(per: Periods, q_close: list, b_close: list, frame: str, stage=None):
    """(quat_wxyz (n, 4), angles_deg (n, 4), gyro_offset_dps (n, 3)) of every row, in `frame`.

    q_close, b_close: (k, 4) and (k, 3) arrays, the core's orientation (board → ENU) and gyro offset
    (rad/s, board axes) after each close, NaN rows where the filter had not started; rows before the
    first start are NaN. stage: None, or stage(q (n, 4) board → ENU, offset (n, 3) rad/s) → the output
    poses (the filters' output tilt stage, `tilt_stage.TiltStage.rows`).
    """
    n, close_idx = per.n_rows, per.close_idx
    nseg = len(per.seg_start)
    q_start = np.full((nseg, 4), np.nan)  # state each period starts from
    b_start = np.zeros((nseg, 3))
    q_at_close = np.asarray(q_close, dtype=float).reshape(-1, 4)
    done = ~np.isnan(q_at_close[:, 0])
    q_start[1:][done] = q_at_close[done]
    b_start[1:][done] = np.asarray(b_close, dtype=float).reshape(-1, 3)[done]

    qs = q_start[per.seg]
    bs = b_start[per.seg]
    tau, D = per.tau_s, per.gyro_delta
    q = np.empty((n, 4))
    for sl in _chunks(n):
        corr = quat_from_rotvec_np(-bs[sl] * tau[sl, None])
        q[sl] = quat_normalise_np(quat_mul_np(quat_mul_np(qs[sl], D[sl]), corr))
    q[np.isnan(qs[:, 0])] = np.nan
    q[close_idx] = q_at_close
    off = np.where(np.isnan(q[:, :1]), np.nan, bs)
    off[close_idx] = b_start[np.minimum(np.arange(len(close_idx)) + 1, nseg - 1)]
    off[close_idx[np.isnan(q_at_close[:, 0])]] = np.nan
    if stage is not None:
        q = stage(q, off)
    q, off = frames.frame_quat_from_enu_np(frame, q), frames.device_vec_np(frame, off * _DEG)
    ang = np.full((n, 4), np.nan)
    for sl in _chunks(n):
        good = ~np.isnan(q[sl, 0])
        ang[sl][good] = frames.angles_from_quat_np(frame, q[sl][good])
    return q, ang, off


__all__ = ["Periods", "fusion_periods", "row_outputs"]
