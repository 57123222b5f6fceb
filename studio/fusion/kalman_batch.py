"""The Kalman filters' offline path: the same math as the live `update`, with the per-sample work vectorised.

Per sample, the live path multiplies gyro increments into the fusion period's delta D and adds the
readings to the period's sums; only the once-per-period Kalman step is sequential. Here the
increments are built with numpy, D is a segmented prefix product (Hillis–Steele scan, log₂ of the
period length in numpy passes), the sums are `np.add.reduceat`, and only `KalmanCore.close_block`
runs in a Python loop, once per fusion period. Outputs between closes are
q_start ⊗ D ⊗ exp(−b·τ), computed for all rows at once. Results equal the live path to rounding.
"""

from __future__ import annotations

import functools
import gc
import math

import numpy as np

from studio.fusion import frames
from studio.fusion.estimator import BatchResult, steps_np
from studio.fusion.kalman import ZERO_STATE, Block
from studio.fusion.rotations import (quat_from_rotvec_np, quat_mul, quat_mul_np, quat_normalise,
                                     quat_normalise_np, quat_from_rotvec)

_RAD = math.pi / 180.0
_DEG = 180.0 / math.pi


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


def _find_gufunc_inv():
    """numpy's inverse kernel itself, which `np.linalg.inv` wraps in checks costing twice the 3×3 inversion."""
    try:
        from numpy.linalg import _umath_linalg
    except ImportError:  # a numpy that moved it: np.linalg.inv, same bits, only slower
        return None
    return functools.partial(_umath_linalg.inv, signature="d->d")


_gufunc_inv = _find_gufunc_inv()


class _LeanFilter:
    """filterpy `KalmanFilter.predict`/`update`, operation for operation (so results are bit-identical),
    without the per-call copies, deepcopy and bookkeeping that cost more than the 6×6 math in a batch loop.
    The products with the zero state the feedback leaves (`ZERO_STATE`) are skipped: F·0 is exactly 0 and
    z − H·0 exactly z, so no bit changes.

    It stands in for `KalmanCore.kf` during `run_batch` only; `finish` hands x, P and the last
    prior/posterior back to the filterpy object so the live path continues from the same state.
    """

    def __init__(self, kf) -> None:
        self._kf = kf
        self.x, self.P = kf.x, kf.P
        self._I, self._alpha_sq = kf._I, kf._alpha_sq
        self.inv = _gufunc_inv if kf.inv is np.linalg.inv and _gufunc_inv is not None else kf.inv
        self._prior = self._post = None

    def predict(self, F, Q) -> None:
        if self.x is not ZERO_STATE:
            self.x = np.dot(F, self.x)
        FPFT = np.dot(np.dot(F, self.P), F.T)
        # the fading factor is 1 unless set: skipping the multiplication by 1.0 changes no bit
        self.P = (FPFT if self._alpha_sq == 1.0 else self._alpha_sq * FPFT) + Q
        self._prior = (self.x, self.P)

    def update(self, z, R, H) -> None:
        dot = np.dot
        y = z if self.x is ZERO_STATE else z - dot(H, self.x)
        PHT = dot(self.P, H.T)
        S = dot(H, PHT) + R
        SI = self.inv(S)
        K = dot(PHT, SI)
        self.x = self.x + dot(K, y)
        I_KH = self._I - dot(K, H)
        self.P = dot(dot(I_KH, self.P), I_KH.T) + dot(dot(K, R), K.T)
        self._post = (z, y, S, SI, K, self.x, self.P)

    def finish(self) -> None:
        kf = self._kf
        kf.x, kf.P = self.x, self.P
        if self._prior is not None:
            kf.x_prior, kf.P_prior = self._prior[0].copy(), self._prior[1].copy()
        if self._post is not None:
            z, kf.y, kf.S, kf.SI, kf.K, x, P = self._post
            kf.z = z.copy()
            kf.x_post, kf.P_post = x.copy(), P.copy()
            kf._log_likelihood = kf._likelihood = kf._mahalanobis = None


_CHUNK_ROWS = 65536
"""Rows per slice of the elementwise output maths: its dozens of passes run in cache, not from memory."""


def _chunks(n: int):
    return (slice(a, a + _CHUNK_ROWS) for a in range(0, n, _CHUNK_ROWS))


def _as3(a, n):
    if a is None:
        return np.full((n, 3), np.nan)
    return np.asarray(a, dtype=float).reshape(n, 3)


def run_batch(est, t_s, accel_g, gyro_dps, mag_ut) -> BatchResult:
    """Runs estimator `est` (a fresh or continuing KalmanEstimator) over arrays; NaN rows are no reading."""
    # The per-period loop allocates millions of small acyclic objects (float tuples, 6×6 arrays), and
    # the cyclic collector's passes over them found nothing while costing 5–10 % of the run: pause it.
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _run_batch(est, t_s, accel_g, gyro_dps, mag_ut)
    finally:
        if collecting:
            gc.enable()


def _run_batch(est, t_s, accel_g, gyro_dps, mag_ut) -> BatchResult:
    t_all = np.asarray(t_s, dtype=float)
    n_all = len(t_all)
    quat_out = np.full((n_all, 4), np.nan)
    off_out = np.full((n_all, 3), np.nan)
    if n_all == 0:
        return BatchResult(t_all, quat_out, np.full((0, 4), np.nan), off_out)
    if est.clock.t_s is not None or est.core.initialised:
        # continuing a live run: fall back to the exact per-sample path
        from studio.fusion.estimator import Estimator

        return Estimator.update_batch(est, t_all, accel_g, gyro_dps, mag_ut)
    acc_all, gyr_all, mag_all = _as3(accel_g, n_all), _as3(gyro_dps, n_all), _as3(mag_ut, n_all)
    valid = np.isfinite(t_all)
    est.dropped["time"] += int(n_all - valid.sum())
    rows = np.nonzero(valid)[0]
    t = t_all[rows]
    acc, gyr, mag = acc_all[rows], gyr_all[rows], mag_all[rows]
    n = len(t)
    if n == 0:
        return BatchResult(t_all, quat_out, np.full((n_all, 4), np.nan), off_out)

    def ok_rows(a, key):
        fin = np.isfinite(a).all(axis=1)
        est.dropped[key] += int((~fin & ~np.isnan(a).all(axis=1)).sum())
        return fin

    acc_ok, gyr_ok = ok_rows(acc, "accel"), ok_rows(gyr, "gyro")
    mag_ok = ok_rows(mag, "mag") if est.use_mag else np.zeros(n, bool)
    est.clock.backwards += int((np.diff(t) < 0).sum())
    est.clock.gaps += int((np.diff(t) > est.clock.params.max_dt_s).sum())
    est.clock.t_s = float(t[-1])
    dt = steps_np(t, est.clock.params)

    # held gyro rate (rad/s) and the increments; identity before the first reading
    last = np.maximum.accumulate(np.where(gyr_ok, np.arange(n), -1))
    seen = last >= 0
    rate = np.where(seen[:, None], gyr[np.maximum(last, 0)], 0.0) * _RAD

    # fusion periods: a sample crossing a 1/fusion_hz grid line closes the period it belongs to
    k = np.floor((t - t[0]) * est.params.fusion_hz)
    close = np.zeros(n, bool)
    close[1:] = k[1:] != k[:-1]
    seg = np.cumsum(close) - close  # period index of each row (closes belong to their own period)
    seg_start = np.r_[0, np.nonzero(close)[0] + 1]
    D = np.empty((n, 4))
    # in cache-sized slices that each begin a period, so that no product runs across a slice's edge
    starts = np.r_[seg_start, n]
    edges = np.unique(np.r_[0, starts[np.searchsorted(seg_start, np.arange(_CHUNK_ROWS, n, _CHUNK_ROWS))], n])
    for a, b in zip(edges[:-1].tolist(), edges[1:].tolist()):
        inc = quat_from_rotvec_np(rate[a:b] * dt[a:b, None])
        D[a:b] = _segmented_prefix_product(inc, seg[a:b])
    cum = np.cumsum(dt)
    start_of_row = seg_start[seg]
    tau = cum - cum[start_of_row] + dt[start_of_row]

    close_idx = np.nonzero(close)[0]
    nclose = len(close_idx)
    end = int(close_idx[-1]) + 1 if nclose else 0

    def means(a, m):
        """Each closed period's mean reading as a tuple, None when it had none (what Block holds)."""
        if not nclose:
            return []
        v = np.where(m[:end, None], a[:end], 0.0)
        s = np.add.reduceat(v, seg_start[:nclose], axis=0)
        c = np.add.reduceat(m[:end].astype(int), seg_start[:nclose])
        # s / c is Python's s[i] / c (one IEEE division each)
        out = list(map(tuple, (s / np.maximum(c, 1)[:, None]).tolist()))
        for j in np.flatnonzero(c == 0).tolist():
            out[j] = None
        return out

    core = est.core
    nseg = len(seg_start)
    q_start = np.full((nseg, 4), np.nan)  # state each period starts from
    b_start = np.zeros((nseg, 3))
    q_close = np.full((len(close_idx), 4), np.nan)
    # the periods' inputs as plain Python values, built in C loops: the sequential loop below is the
    # only per-period Python, so keep numpy scalars and per-item conversions out of it
    tau_c = tau[close_idx].tolist()
    blocks = list(map(Block._make, zip(t[close_idx].tolist(), tau_c, means(acc, acc_ok), means(mag, mag_ok),
                                       means(gyr, gyr_ok), seen[close_idx].tolist())))
    D_c = list(map(tuple, D[close_idx].tolist()))
    q_close_l: list = [None] * nclose
    b_close_l: list = [None] * nclose
    filterpy_kf = core.kf
    lean = core.kf = _LeanFilter(filterpy_kf)
    close_block = core.close_block
    try:
        for j in range(nclose):
            if core.initialised:
                b = core.b
                ta = tau_c[j]
                corr = quat_from_rotvec(-b[0] * ta, -b[1] * ta, -b[2] * ta)
                core.q = quat_normalise(quat_mul(quat_mul(core.q, D_c[j]), corr))
            close_block(blocks[j])
            if core.initialised:
                q_close_l[j] = core.q
                b_close_l[j] = core.b
    finally:
        core.kf = filterpy_kf
        lean.finish()
    # rows written per close in one pass (per-row numpy assignment cost more than the filter math)
    done = [j for j in range(nclose) if q_close_l[j] is not None]
    if done:
        q_close[done] = [q_close_l[j] for j in done]
        nxt = [j + 1 for j in done]
        q_start[nxt] = q_close[done]
        b_start[nxt] = [b_close_l[j] for j in done]

    qs = q_start[seg]
    bs = b_start[seg]
    q = np.empty((n, 4))
    for sl in _chunks(n):
        corr = quat_from_rotvec_np(-bs[sl] * tau[sl, None])
        q[sl] = quat_normalise_np(quat_mul_np(quat_mul_np(qs[sl], D[sl]), corr))
    q[np.isnan(qs[:, 0])] = np.nan
    q[close_idx] = q_close
    off = np.where(np.isnan(q[:, :1]), np.nan, bs * _DEG)
    off[close_idx] = b_start[np.minimum(np.arange(len(close_idx)) + 1, nseg - 1)] * _DEG
    off[close_idx[np.isnan(q_close[:, 0])]] = np.nan
    if est.frame == "NED":
        q = q[:, [0, 2, 1, 3]] * np.array([1.0, 1.0, 1.0, -1.0])
        off = off[:, [1, 0, 2]] * np.array([1.0, 1.0, -1.0])
    quat_out[rows] = q
    off_out[rows] = off
    ang = np.full((n_all, 4), np.nan)
    for sl in _chunks(n_all):
        good = ~np.isnan(quat_out[sl, 0])
        ang[sl][good] = frames.angles_from_quat_np(est.frame, quat_out[sl][good])
    # leave the live state consistent so update() can continue where the batch ended
    _restore_live(est, t, dt, close_idx, D, tau, seen, rate, acc, acc_ok, mag, mag_ok, gyr, gyr_ok, k)
    return BatchResult(t_all, quat_out, ang, off_out)


def _restore_live(est, t, dt, close_idx, D, tau, seen, rate, acc, acc_ok, mag, mag_ok, gyr, gyr_ok, k):
    n = len(t)
    est._t0 = float(t[0])
    est._k_prev = int(k[-1])
    est._gyro_seen = bool(seen[-1])
    est._rate = tuple(rate[-1]) if seen[-1] else None
    start = int(close_idx[-1]) + 1 if len(close_idx) else 0
    est._new_block()
    if start < n:
        est._D = tuple(D[-1])
        est._tau = float(tau[-1])
        for dst, a, m in ((est._acc, acc, acc_ok), (est._mag, mag, mag_ok), (est._gyr, gyr, gyr_ok)):
            s = a[start:][m[start:]].sum(axis=0) if m[start:].any() else np.zeros(3)
            dst[:] = [float(s[0]), float(s[1]), float(s[2])]
        est._acc_n, est._mag_n, est._gyr_n = (int(acc_ok[start:].sum()), int(mag_ok[start:].sum()),
                                              int(gyr_ok[start:].sum()))
    if est.core.initialised:
        est._extras = est._state_extras()
