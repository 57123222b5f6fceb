"""Magnetometer hard/soft-iron solvers: the NXP 4-, 7- and 10-element least-squares fits, in numpy.

The model is the one the NXP library (V7 `magnetic.c`) and MotionCal use, written the way it is applied:

    mag_cal = invW · (mag_raw − V)

`V` is the hard-iron offset (µT), `invW` the inverse soft-iron matrix, normalised to unit determinant so
that the fitted `B` is the true magnitude of the local geomagnetic field (µT). Under rotation the raw
readings lie on the ellipsoid (m − V)ᵀ·A·(m − V) = B², A = invWᵀ·invW.

- 4 elements (V, B; invW = I): the linear least-squares sphere fit, rows [x, y, z, 1] → |m|².
- 7 elements (adds a diagonal invW): the homogeneous fit of rows [x², y², z², x, y, z, 1]; β is the
  eigenvector of XᵀX with the smallest eigenvalue.
- 10 elements (full symmetric invW): rows [x², 2xy, 2xz, y², 2yz, z², x, y, z, 1], same eigen method,
  invW = A^½ (symmetric square root), as NXP does.

The fit error is NXP's: fit% = 50·√(E/M)/B², E the sum of squared residuals (m−V)ᵀA(m−V) − B² over the M
points (field² units), with A and B normalised.

Numerics (why the code looks the way it does): the points are centred on their mean and scaled to unit rms
radius before any product is formed, otherwise 1000 µT offsets make x⁴ terms 10¹² and XᵀX loses every
digit that matters. Rank and conditioning are checked explicitly, and the linearised standard error of V is
computed for every fit so that a fit that is mathematically possible but undetermined (points in one plane)
is refused with a reason instead of returned. No function here returns NaN or raises on bad numbers: the
result is a `MagFit` or a `MagFitRejection` that says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

MODELS = (4, 7, 10)
MIN_POINTS = {4: 4, 7: 7, 10: 10}
"""The absolute minimum of distinct points each solver can use; the calibrator asks for far more."""


@dataclass(frozen=True, slots=True)
class MagFit:
    """One solved calibration: every number finite, invW symmetric with unit determinant."""

    model: int
    hard_iron_ut: Vec3
    soft_iron_inv: Mat3
    field_ut: float
    fit_error_pct: float
    points_used: int
    hard_iron_sigma_ut: float
    """Largest linearised standard error of a V component (µT): big means V is not determined by the data."""
    outliers: int = 0
    """Points left out by the robust fit (far from the ellipsoid)."""

    def apply(self, mag_ut: Sequence[float]) -> Vec3:
        """The calibrated field invW · (mag_raw − V) for one reading (µT)."""
        d = [mag_ut[i] - self.hard_iron_ut[i] for i in range(3)]
        w = self.soft_iron_inv
        return (
            w[0][0] * d[0] + w[0][1] * d[1] + w[0][2] * d[2],
            w[1][0] * d[0] + w[1][1] * d[1] + w[1][2] * d[2],
            w[2][0] * d[0] + w[2][1] * d[1] + w[2][2] * d[2],
        )

    def apply_array(self, mag_ut: np.ndarray) -> np.ndarray:
        """Calibrates an N×3 array of readings."""
        return (np.asarray(mag_ut, dtype=float) - np.asarray(self.hard_iron_ut)) @ np.asarray(self.soft_iron_inv).T


@dataclass(frozen=True, slots=True)
class MagFitRejection:
    """A solver could not produce a trustworthy fit; `reasons` are plain-language sentences."""

    model: int
    reasons: tuple[str, ...]
    points_used: int = 0


@dataclass(frozen=True, slots=True)
class SolverParams:
    """Numerical guards shared by the solvers.

    rank_tol: relative singular-value floor of the scaled design matrix (default 1e-9). Raising it rejects
        more near-degenerate point sets; lowering it lets exactly-planar or quantised sets through to the
        (then meaningless) solution.
    max_hard_iron_sigma_ut: largest accepted standard error of V (µT, default 2.0). Lowering it demands
        better-spread points before any fit is returned; raising it lets poorly determined offsets out.
    outlier_k: robust-fit cut in robust standard deviations of the residual (default 5.0). Lowering it
        trims more (risking real data at the edge of the noise); raising it keeps more spikes in.
    outlier_floor_pct: residuals below this fraction of B (%) are never called outliers (default 3.0), so a
        very clean data set is not trimmed into its own noise.
    """

    rank_tol: float = 1e-9
    max_hard_iron_sigma_ut: float = 2.0
    outlier_k: float = 5.0
    outlier_floor_pct: float = 3.0


DEFAULT_SOLVER_PARAMS = SolverParams()


def _as_points(points: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        arr = arr.reshape(-1, 3) if arr.size % 3 == 0 else np.zeros((0, 3))
    return arr[np.all(np.isfinite(arr), axis=1)]


def _tuple3(v: np.ndarray) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _tuple33(m: np.ndarray) -> Mat3:
    return (_tuple3(m[0]), _tuple3(m[1]), _tuple3(m[2]))


def _normalise(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centred, unit-rms-radius copy of the points, with the centre and scale to undo it."""
    centre = points.mean(axis=0)
    u = points - centre
    peak = float(np.max(np.abs(u))) if u.size else 0.0
    # rms radius via the peak, so that points near the float range do not overflow when squared
    scale = peak * float(np.sqrt(np.mean(np.sum((u / peak) ** 2, axis=1)))) if 0.0 < peak < math.inf else 0.0
    if not math.isfinite(scale) or scale <= 0.0:
        scale = 1.0
    return u / scale, centre, scale


def _sym_sqrt(a: np.ndarray) -> np.ndarray:
    w, q = np.linalg.eigh(a)
    return (q * np.sqrt(np.clip(w, 0.0, None))) @ q.T


def _hard_iron_sigma(u: np.ndarray, v: np.ndarray, a: np.ndarray, residual: np.ndarray, model: int) -> float:
    """Linearised standard error (scaled units) of V for the residual (u−v)ᵀA(u−v) − b².

    The residual is linear in (A entries, V offsets) around the solution: dr/dV = −2A(u − v), dr/dA_jk =
    d_j d_k. B² is held fixed to remove the scale degeneracy between A and B². For the 4-element model A
    is fixed (identity) and B² is free instead.
    """
    d = u - v
    cols = [-2.0 * (d @ a.T)]
    if model == 4:
        cols.append(-np.ones((len(u), 1)))
    elif model == 7:
        cols.append(d * d)
    else:
        cols.append(np.column_stack([d[:, 0] ** 2, 2 * d[:, 0] * d[:, 1], 2 * d[:, 0] * d[:, 2],
                                     d[:, 1] ** 2, 2 * d[:, 1] * d[:, 2], d[:, 2] ** 2]))
    j = np.hstack(cols)
    dof = max(len(u) - j.shape[1], 1)
    s2 = float(residual @ residual) / dof
    # Equilibrate the columns, then invert for real: a pseudo-inverse would hide exactly the undetermined
    # direction this figure exists to expose.
    norms = np.linalg.norm(j, axis=0)
    if not np.all(norms > 0.0):
        return math.inf
    jn = j / norms
    _, sv, vt = np.linalg.svd(jn, full_matrices=False)
    if sv[-1] <= 1e-10 * sv[0]:
        return math.inf
    # (JᵀJ)⁻¹ from the SVD itself: forming JᵀJ squares the condition number, and a J that passed the test
    # above could still make it singular in floating point (the fuzz test found one).
    cov = (vt.T / sv ** 2) @ vt / np.outer(norms, norms)
    var_v = np.diag(cov)[:3] * s2
    if not np.all(np.isfinite(var_v)):
        return math.inf
    return float(np.sqrt(np.max(np.clip(var_v, 0.0, None))))


def _solve_scaled(u: np.ndarray, model: int, rank_tol: float) -> tuple[np.ndarray, np.ndarray, float] | str:
    """Solves in scaled coordinates: (A unit-det, v, b) or the reason it cannot."""
    x, y, z = u[:, 0], u[:, 1], u[:, 2]
    ones = np.ones(len(u))
    if model == 4:
        design = np.column_stack([x, y, z, ones])
        target = x * x + y * y + z * z
        sv = np.linalg.svd(design, compute_uv=False)
        if sv[-1] <= rank_tol * sv[0]:
            return "the points lie in a plane or a line, so a sphere is not determined"
        beta, *_ = np.linalg.lstsq(design, target, rcond=None)
        v = beta[:3] / 2.0
        b2 = beta[3] + v @ v
        if not (math.isfinite(b2) and b2 > 0.0):
            return "no real sphere fits the points"
        return np.eye(3), v, math.sqrt(b2)
    if model == 7:
        design = np.column_stack([x * x, y * y, z * z, x, y, z, ones])
    else:
        design = np.column_stack([x * x, 2 * x * y, 2 * x * z, y * y, 2 * y * z, z * z, x, y, z, ones])
    # The SVD of the design matrix gives XᵀX's eigenvectors without squaring the condition number.
    _, sv, vt = np.linalg.svd(design, full_matrices=False)
    if len(sv) < design.shape[1]:
        return "too few points for this model"
    if sv[-2] <= math.sqrt(rank_tol) * sv[0]:
        return "the points do not determine a unique ellipsoid (rank-deficient)"
    beta = vt[-1]
    if model == 7:
        a = np.diag(beta[:3])
        lin = beta[3:6]
        const = beta[6]
    else:
        a = np.array([[beta[0], beta[1], beta[2]], [beta[1], beta[3], beta[4]], [beta[2], beta[4], beta[5]]])
        lin = beta[6:9]
        const = beta[9]
    if np.linalg.det(a) < 0.0:
        a, lin, const = -a, -lin, -const
    w = np.linalg.eigvalsh(a)
    if not (w[0] > 0.0 and w[-1] / w[0] < 1e6):
        return "the fitted surface is not an ellipsoid"
    try:
        v = -0.5 * np.linalg.solve(a, lin)
    except np.linalg.LinAlgError:
        return "the fitted surface is not an ellipsoid"
    b2 = float(v @ a @ v - const)
    if not (math.isfinite(b2) and b2 > 0.0):
        return "the fitted surface is not an ellipsoid"
    det = float(np.linalg.det(a))
    k = det ** (-1.0 / 3.0)
    return a * k, v, math.sqrt(b2 * k)


def _residuals(u: np.ndarray, a: np.ndarray, v: np.ndarray, b: float) -> np.ndarray:
    d = u - v
    return np.einsum("ij,jk,ik->i", d, a, d) - b * b


def solve(points: np.ndarray | Sequence[Sequence[float]], model: int,
          params: SolverParams = DEFAULT_SOLVER_PARAMS) -> MagFit | MagFitRejection:
    """One plain least-squares fit of `model` (4, 7 or 10) to N×3 raw readings in µT.

    Non-finite rows are ignored. Returns a MagFitRejection (never NaN, never an exception) when the points
    cannot determine the model.
    """
    if model not in MODELS:
        return MagFitRejection(model, (f"unknown model {model}: use 4, 7 or 10",))
    pts = _as_points(points)
    n = len(pts)
    if n < MIN_POINTS[model]:
        return MagFitRejection(model, (f"{n} usable points: the {model}-element model needs at least "
                                       f"{MIN_POINTS[model]}",), n)
    u, centre, scale = _normalise(pts)
    try:
        with np.errstate(all="ignore"):
            solved = _solve_scaled(u, model, params.rank_tol)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        solved = "the least-squares problem could not be solved"
    if isinstance(solved, str):
        return MagFitRejection(model, (solved,), n)
    a, v, b = solved
    with np.errstate(all="ignore"):
        resid = _residuals(u, a, v, b)
        fit_pct = 50.0 * math.sqrt(float(np.mean(resid * resid))) / (b * b)
        sigma = _hard_iron_sigma(u, v, a, resid, model) * scale
    hard = centre + v * scale
    field_ut = b * scale
    inv_w = _sym_sqrt(a)
    values = np.concatenate([hard, inv_w.ravel(), [field_ut, fit_pct]])
    if not np.all(np.isfinite(values)):
        return MagFitRejection(model, ("the solution is not finite (numerically degenerate points)",), n)
    if not math.isfinite(sigma) or sigma > params.max_hard_iron_sigma_ut:
        shown = "unbounded" if not math.isfinite(sigma) else f"±{sigma:.1f} µT"
        return MagFitRejection(model, (f"the hard iron is not determined by these points ({shown}): the "
                                       "readings cover too little of the sphere, e.g. only one axis was "
                                       "rotated",), n)
    return MagFit(model=model, hard_iron_ut=_tuple3(hard), soft_iron_inv=_tuple33(inv_w),
                  field_ut=float(field_ut), fit_error_pct=float(fit_pct), points_used=n,
                  hard_iron_sigma_ut=float(sigma))


def gross_outlier_mask(points: np.ndarray, k: float = 6.0, floor_ut: float = 10.0) -> np.ndarray:
    """True for points that cannot belong to the same ellipsoid as the bulk, judged without any fit.

    Two cheap screens, because one far point outweighs hundreds of good ones in an algebraic fit (its
    residual grows with the square of its distance):
    1. distance from the component-wise median against `k` times the median distance: catches spikes
       (10⁹ µT, saturated axes) whatever the coverage;
    2. that distance against its own median ± `k` robust standard deviations (MAD): on a shell around
       the median the distance is about the radius, so a point hundreds of µT off stands out. On a small
       cap the distances spread widely and this screen relaxes by itself.
    Neither screen flags anything closer than `floor_ut` to where it is expected.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    finite = np.all(np.isfinite(pts), axis=1)
    if not finite.any():
        return ~finite
    med = np.median(pts[finite], axis=0)
    with np.errstate(all="ignore"):
        dist = np.linalg.norm(pts - med, axis=1)
    typical = float(np.median(dist[finite]))
    bad = ~finite | ~(dist <= max(k * typical, floor_ut))
    if np.count_nonzero(~bad) >= 10:
        d = dist[~bad]
        centre = float(np.median(d))
        spread = 1.4826 * float(np.median(np.abs(d - centre)))
        bad |= ~(np.abs(dist - centre) <= max(k * spread, floor_ut))
    return bad


def fit_robust(points: np.ndarray | Sequence[Sequence[float]], model: int,
               params: SolverParams = DEFAULT_SOLVER_PARAMS,
               max_rounds: int = 4) -> tuple[MagFit | MagFitRejection, np.ndarray]:
    """`solve` with outliers removed: gross ones first (no fit needed), then by residual, refitting.

    The residual cut is |invW(m − V)| − B beyond `outlier_k` robust standard deviations (and beyond
    `outlier_floor_pct` of B); it is repeated up to `max_rounds` times, since a contaminated first fit
    hides some outliers. Returns the result and the boolean inlier mask over the input rows (non-finite
    rows are never inliers).
    """
    arr = np.asarray(points, dtype=float)
    pts = arr.reshape(-1, 3) if arr.size and arr.size % 3 == 0 else np.zeros((0, 3))
    inlier = ~gross_outlier_mask(pts)
    finite = np.all(np.isfinite(pts), axis=1)
    result: MagFit | MagFitRejection = MagFitRejection(model, ("no usable points",), 0)
    for _ in range(max(max_rounds, 1)):
        result = solve(pts[inlier], model, params)
        if isinstance(result, MagFitRejection):
            break
        idx = np.flatnonzero(inlier)
        with np.errstate(all="ignore"):
            r = np.linalg.norm(result.apply_array(pts[idx]), axis=1) - result.field_ut
        mad = 1.4826 * float(np.median(np.abs(r - np.median(r))))
        limit = max(params.outlier_k * mad, params.outlier_floor_pct / 100.0 * result.field_ut)
        drop = ~(np.abs(r) <= limit)
        if not drop.any():
            break
        inlier = inlier.copy()
        inlier[idx[drop]] = False
    else:
        # the last round still found outliers: fit once more without them so the mask and fit agree
        result = solve(pts[inlier], model, params)
    if isinstance(result, MagFit):
        result = _with_outliers(result, int(np.count_nonzero(finite & ~inlier)))
    return result, inlier


def _with_outliers(fit: MagFit, outliers: int) -> MagFit:
    return MagFit(fit.model, fit.hard_iron_ut, fit.soft_iron_inv, fit.field_ut, fit.fit_error_pct,
                  fit.points_used, fit.hard_iron_sigma_ut, outliers)


def principal_spread(points: np.ndarray) -> tuple[float, float, float]:
    """Standard deviations of the point cloud along its principal axes, largest first (µT).

    A tumble over the whole sphere gives three similar values (≈B/√3); turning about one axis only leaves
    the smallest near the noise level.
    """
    pts = _as_points(points)
    if len(pts) < 2:
        return (0.0, 0.0, 0.0)
    cov = np.cov(pts.T)
    if not np.all(np.isfinite(cov)):
        return (0.0, 0.0, 0.0)
    w = np.sqrt(np.clip(np.linalg.eigvalsh(cov), 0.0, None))[::-1]
    return (float(w[0]), float(w[1]), float(w[2]))


CONVENTION = "mag_cal = invW · (mag_raw − V)"
UNITS = {"hard_iron_ut": "µT", "field_ut": "µT", "soft_iron_inv": "unitless, det = 1",
         "fit_error_pct": "%", "gaps_pct": "%", "variance_pct": "%", "wobble_pct": "%", "inclination_deg": "°"}
_IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True, slots=True)
class MagCalibration:
    """An accepted magnetic calibration, applied as mag_cal = invW · (mag_raw − V).

    This is the value that is stored per board, drawn, and sent to the board (MotionCal packet, native
    calibration write). `soft_iron_inv` is invW with unit determinant, so `field_ut` is the local field B.
    The default value is NXP's power-on calibration: V = 0, invW = I, B = 50 µT, fit error 100 %.
    """

    model: int = 0
    """4, 7 or 10; 0 for the uncalibrated default."""
    hard_iron_ut: Vec3 = (0.0, 0.0, 0.0)
    soft_iron_inv: Mat3 = _IDENTITY
    field_ut: float = 50.0
    fit_error_pct: float = 100.0
    gaps_pct: float = 100.0
    variance_pct: float = 100.0
    wobble_pct: float = 100.0
    inclination_deg: float | None = None
    """Angle of the field below the horizontal (northern hemisphere > 0), when accel readings came along."""
    points_used: int = 0
    created_utc: str = ""
    """ISO 8601 UTC time of the fit, e.g. 2025-01-31T12:00:00Z."""

    def apply(self, mag_ut: Sequence[float]) -> Vec3:
        d = [float(mag_ut[i]) - self.hard_iron_ut[i] for i in range(3)]
        w = self.soft_iron_inv
        return (
            w[0][0] * d[0] + w[0][1] * d[1] + w[0][2] * d[2],
            w[1][0] * d[0] + w[1][1] * d[1] + w[1][2] * d[2],
            w[2][0] * d[0] + w[2][1] * d[1] + w[2][2] * d[2],
        )

    def apply_array(self, mag_ut: np.ndarray) -> np.ndarray:
        return (np.asarray(mag_ut, dtype=float) - np.asarray(self.hard_iron_ut)) @ np.asarray(self.soft_iron_inv).T

    @property
    def is_calibrated(self) -> bool:
        return self.model in MODELS

    def to_json(self) -> dict:
        return {
            "convention": CONVENTION,
            "model": self.model,
            "hard_iron_ut": list(self.hard_iron_ut),
            "soft_iron_inv": [list(r) for r in self.soft_iron_inv],
            "field_ut": self.field_ut,
            "fit_error_pct": self.fit_error_pct,
            "gaps_pct": self.gaps_pct,
            "variance_pct": self.variance_pct,
            "wobble_pct": self.wobble_pct,
            "inclination_deg": self.inclination_deg,
            "points_used": self.points_used,
            "created_utc": self.created_utc,
        }

    @classmethod
    def from_json(cls, obj: dict) -> "MagCalibration":
        """Parses `to_json` output; raises ValueError with a one-line reason on anything malformed."""
        try:
            model = int(obj.get("model", 0))
            v = tuple(float(c) for c in obj["hard_iron_ut"])
            w = tuple(tuple(float(c) for c in row) for row in obj["soft_iron_inv"])
            field_ut = float(obj["field_ut"])
            figures = {k: float(obj.get(k, 100.0)) for k in ("fit_error_pct", "gaps_pct", "variance_pct",
                                                              "wobble_pct")}
            incl = obj.get("inclination_deg")
            incl = None if incl is None else float(incl)
            points = int(obj.get("points_used", 0))
            created = str(obj.get("created_utc", ""))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ValueError(f"not a magnetic calibration: {exc!s}") from None
        if len(v) != 3 or len(w) != 3 or any(len(r) != 3 for r in w):
            raise ValueError("not a magnetic calibration: hard_iron_ut needs 3 values, soft_iron_inv 3x3")
        numbers = list(v) + [c for r in w for c in r] + [field_ut] + list(figures.values())
        if incl is not None:
            numbers.append(incl)
        if not all(math.isfinite(c) for c in numbers):
            raise ValueError("not a magnetic calibration: a value is not finite")
        if model not in (0,) + MODELS:
            raise ValueError(f"not a magnetic calibration: model {model} is not 4, 7 or 10")
        return cls(model, v, w, field_ut, figures["fit_error_pct"], figures["gaps_pct"],  # type: ignore[arg-type]
                   figures["variance_pct"], figures["wobble_pct"], incl, points, created)
