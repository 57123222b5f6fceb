"""The Kalman filters' error-state arithmetic: filterpy's predict and Joseph-form update for unit-row measurements (some with an added coupling), refusing singular steps.

One implementation for the live `update()` and the batch `update_batch()` (`studio fuse`). The equations
are those of filterpy's `KalmanFilter.predict` and `update`, operation for operation:
  x⁻ = F·x, P⁻ = F·P·Fᵀ + Q;
  S = H·P·Hᵀ + R, K = P·Hᵀ·S⁻¹, x⁺ = x + K·(z − H·x), P⁺ = (I − K·H)·P·(I − K·H)ᵀ + K·R·Kᵀ.
The Kalman filters' measurement rows are unit rows (each reads one state component: H = I[idx]) and R
is diagonal, so the caller passes idx and the variances; H, Hᵀ and R are built once per idx set, and
adding R is adding the variances to the diagonal of H·P·Hᵀ (its zeros add nothing): the very same
floating-point operations as filterpy's. Only S⁻¹ is computed differently (closed form or Cholesky
in plain floats instead of LAPACK's LU), so results agree with filterpy to rounding (≈ 1e-16
relative); tests/test_kalman_core.py checks every step of a real run against filterpy itself, which
is a test dependency only.

Why our own filter and not filterpy's `KalmanFilter` at run time (figures from this machine, a shared
2-core AMD EPYC, where imufusion's Python loop runs at ≈ 0.35 M samples/s):
  * speed: filterpy's public `update` copies x and P and deep-copies z on every call. With it behind
    this interface the batch core ran at 27–30 k samples/s against 52–58 k with this filter
    (200 k samples, kalman9). `np.linalg.inv` alone costs ≈ 12 µs for a 3×3 S, mostly its
    floating-point error-state context and checks, against ≈ 3.5 µs for the plain-float inverse with
    its conversions. That is why the former batch path swapped in a stand-in writing filterpy's
    private attributes and calling numpy's private inverse kernel; this filter needs neither.
  * singular steps: that private kernel returned NaN silently for a NaN S, and a NaN then spreads
    through P for good. Here a period whose S is not positive definite, or whose result is not
    finite, is refused: counted in `singular_updates`, with the last finite state kept.
  * start-up: importing filterpy loads scipy; `studio fuse` on a 100-row file now takes ≈ 0.7 s
    instead of ≈ 2.1 s.
Measured on 1 M samples (kalman9), the former code run interleaved with this one (medians): `studio
fuse` in process 58 k samples/s against 51 k, the batch core 69 k against 53 k, with the garbage
collector left running (benchmarks/fusion_throughput.py alone: 57 k in process).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.linalg import LinAlgError

_INF = math.inf


class ErrorStateFilter:
    """Error state x (dim,) and covariance P, with filterpy's predict and update for unit-row measurements.

    `x` is a shared read-only zero between feedbacks (`take_error`), so the products with it are
    skipped: F·0 is exactly 0 and z − H·0 exactly z. `step` is one fusion period (predict, then the
    update if there are measurements) and refuses a period whose S is not positive definite or whose
    result is not finite: `singular_updates` counts those, and the state stays the last finite one.
    """

    def __init__(self, dim: int) -> None:
        self.dim = dim
        self._zero = np.zeros(dim)
        self._zero.flags.writeable = False  # shared by every feedback: never written in place
        self._eye = np.eye(dim)
        # H = I[idx], Hᵀ and an R buffer by idx (a handful of combinations); R's zeros are never written
        self._rows: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.reset(np.eye(dim))

    def reset(self, P: np.ndarray) -> None:
        """Zero error, covariance P, no refused period."""
        self.x = self._zero
        self.P = P
        self.singular_updates = 0

    def step(self, F: np.ndarray, Q: np.ndarray, idx: tuple[int, ...], z: list[float], r_var: list[float],
             gain_map: tuple[tuple[int, ...], np.ndarray] | None = None,
             coupling: tuple[tuple[int, ...], np.ndarray] | None = None) -> bool:
        """One fusion period: `predict(F, Q)`, then `update(idx, z, r_var, gain_map, coupling)` when idx is not empty.

        False when the period is refused (counted in `singular_updates`): S not positive definite, or a
        non-finite result. The predicted state is then kept if it is finite, else the state before.
        """
        x0, P0 = self.x, self.P
        self.predict(F, Q)
        # one finiteness test of P covers x too: P⁺ holds K·R·Kᵀ (and F·P·Fᵀ), whose diagonal a
        # non-finite K (or F) entry always reaches, and x = F·x or x + K·(z − H·x) with z tested finite
        if not idx:
            if _finite(self.P):
                return True
            self.x, self.P = x0, P0
            self.singular_updates += 1
            return False
        x1, P1 = self.x, self.P
        try:
            if not math.isfinite(sum(z)):  # (a non-finite variance fails S's positivity test)
                raise LinAlgError("measurement not finite")
            if gain_map is None and coupling is None:
                self.update(idx, z, r_var)
            else:
                self.update(idx, z, r_var, gain_map, coupling)
            if _finite(self.P):
                return True
        except LinAlgError:
            pass
        self.singular_updates += 1
        self.x, self.P = (x1, P1) if _finite(P1) else (x0, P0)
        return False

    def predict(self, F: np.ndarray, Q: np.ndarray) -> None:
        """x = F·x, P = F·P·Fᵀ + Q (filterpy's `predict(F=F, Q=Q)`; its fading factor is 1)."""
        if self.x is not self._zero:
            self.x = F.dot(self.x)
        self.P = F.dot(self.P).dot(F.T) + Q

    def update(self, idx: tuple[int, ...], z: list[float], r_var: list[float],
               gain_map: tuple[tuple[int, ...], np.ndarray] | None = None,
               coupling: tuple[tuple[int, ...], np.ndarray] | None = None) -> None:
        """Rows reading state components `idx` (H = I[idx]), values z, variances r_var (R diagonal).

        filterpy's `update(z, R, H)`; LinAlgError when S = H·P·Hᵀ + R is not positive definite.
        gain_map = (rows, M): the gain columns of those measurement rows (positions in idx) are replaced
        by M·K, so that those rows do not correct what M removes (e.g. a state they cannot observe). The
        Joseph form keeps P right for any gain, so P then says what the state still does not know.
        coupling = (rows, C): those rows (positions in idx) read C's rows (len(rows) × dim) besides their
        state component, H = I[idx] + C there (the tilt rows' lag, `kalman_lag`).
        """
        rows = self._rows.get(idx)
        if rows is None:
            H = self._eye[list(idx)]
            rows = self._rows[idx] = (H, H.T.copy(), np.zeros((len(idx), len(idx))))
        H, HT, R = rows
        if coupling is not None:
            H = H.copy()
            H[list(coupling[0])] += coupling[1]
            HT = H.T.copy()
        k = len(idx)
        P = self.P
        PHT = P.dot(HT)
        s = H.dot(PHT).tolist()
        for i, r in enumerate(r_var):
            s[i][i] += r  # + R: its zeros off the diagonal add nothing
        SI = np.array(spd_inverse(s)).reshape(k, k)
        K = PHT.dot(SI)
        if gain_map is not None:
            cols, M = gain_map
            K[:, cols] = M.dot(K[:, cols])
        if self.x is self._zero:
            self.x = K.dot(z)
        else:
            self.x = self.x + K.dot(np.subtract(z, H.dot(self.x)))
        I_KH = self._eye - K.dot(H)
        R.flat[::k + 1] = r_var
        self.P = I_KH.dot(P).dot(I_KH.T) + K.dot(R).dot(K.T)

    def take_error(self) -> list[float]:
        """The error estimate as floats, and x back to zero (the caller has fed it back into its state)."""
        x = self.x
        if x is self._zero:
            return [0.0] * self.dim
        self.x = self._zero
        return x.tolist()


def _finite(a: np.ndarray) -> bool:
    # a plain-float sum of the entries: any NaN or infinity makes it non-finite (cheaper than a numpy reduction)
    return math.isfinite(sum(a.ravel().tolist()))


def spd_inverse(s: list[list[float]]) -> list[float]:
    """The inverse of a symmetric positive definite matrix given as rows of floats, flat (row by row);
    LinAlgError if it is not positive definite.

    Closed forms for 1 to 3 rows (the usual measurement sets: heading, tilt, both, or the rest offset),
    Cholesky for more. The leading minors (pivots) must be positive and finite: a NaN anywhere fails
    the tests (comparisons with NaN are false), and so does an infinite variance.
    """
    k = len(s)
    if k == 1:
        a = s[0][0]
        if not 0.0 < a < _INF:
            raise LinAlgError("innovation covariance is not positive definite")
        return [1.0 / a]
    if k == 2:
        (a, b), (_, d) = s
        det = a * d - b * b
        if not (0.0 < a < _INF and 0.0 < det < _INF):
            raise LinAlgError("innovation covariance is not positive definite")
        r = 1.0 / det
        return [d * r, -b * r, -b * r, a * r]
    if k == 3:
        (a, b, c), (_, e, f), (_, _, i) = s
        # cofactors (symmetric); Sylvester's criterion: leading minors a, a·e − b², det all positive
        ca, cb, cc = e * i - f * f, c * f - b * i, b * f - c * e
        det = a * ca + b * cb + c * cc
        if not (0.0 < a < _INF and 0.0 < a * e - b * b < _INF and 0.0 < det < _INF):
            raise LinAlgError("innovation covariance is not positive definite")
        r = 1.0 / det
        ce, cf, ci = (a * i - c * c) * r, (b * c - a * f) * r, (a * e - b * b) * r
        ca, cb, cc = ca * r, cb * r, cc * r
        return [ca, cb, cc, cb, ce, cf, cc, cf, ci]
    return _cholesky_inverse(s)


def _cholesky_inverse(s: list[list[float]]) -> list[float]:
    """S⁻¹ = L⁻ᵀ·L⁻¹ from S = L·Lᵀ, in plain floats (any size)."""
    k = len(s)
    L = [[0.0] * k for _ in range(k)]
    for j in range(k):
        lj = L[j]
        d = s[j][j]
        for m in range(j):
            d -= lj[m] * lj[m]
        if not 0.0 < d < _INF:
            raise LinAlgError("innovation covariance is not positive definite")
        d = math.sqrt(d)
        lj[j] = d
        for i in range(j + 1, k):
            li = L[i]
            v = s[i][j]
            for m in range(j):
                v -= li[m] * lj[m]
            li[j] = v / d
    W = [[0.0] * k for _ in range(k)]  # W = L⁻¹, lower triangular
    for j in range(k):
        W[j][j] = 1.0 / L[j][j]
        for i in range(j + 1, k):
            li = L[i]
            v = 0.0
            for m in range(j, i):
                v -= li[m] * W[m][j]
            W[i][j] = v / li[i]
    out = [0.0] * (k * k)
    for i in range(k):
        for j in range(i, k):
            v = 0.0
            for m in range(j, k):
                v += W[m][i] * W[m][j]
            out[i * k + j] = out[j * k + i] = v
    return out


__all__ = ["ErrorStateFilter", "spd_inverse"]
