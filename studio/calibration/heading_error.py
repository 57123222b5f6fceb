"""How wrong would my heading be: a calibration's heading against a fresh fit of the same readings, with its uncertainty.

A compass heading is the direction of the field's horizontal part about the vertical. Two calibrations of
one reading m give two calibrated fields c₁ = invW₁·(m − V₁) and c₂; with u the unit "up" from the
accelerometer (specific force, +1 g up at rest), their horizontal parts are hₖ = cₖ − (cₖ·u)·u, and the
headings differ by the signed angle between them about u:

    Δψ = atan2(u · (h₂ × h₁), h₁ · h₂)

This is the same for every forward axis of the board (it cancels), so no axis convention enters. The
heading error is the 95th percentile of |Δψ| over the readings taken near rest (|a| within 0.1 g of 1 g):
the attitudes the board was actually held in.

What it is compared with. The readings are fitted afresh (the NXP 10-element fit, `magnetic.fit_robust`).
On readings that cover enough of the sphere that fit is the calibration those readings call for, so the
calibration's heading error is its Δψ against the fit. Its own uncertainty comes from a bootstrap: the fit
is repeated on `bootstrap` block resamples of its inliers (runs of consecutive readings), and `heading_uncertainty_deg` is the 95th percentile of
|Δψ| of those refits against the fit. Judging needs (`HeadingParams`):
- an accelerometer beside the magnetometer, with at least `min_rest_points` readings near rest;
- a fresh fit that is accepted, with gaps (MotionCal's coverage figure, `quality.quality_of`) at most
  `max_gaps_pct`;
- an uncertainty at most `max_uncertainty_deg`, and an error that stands clear of the limit by more than it: error + uncertainty ≤ 2° fits,
  error − uncertainty > 2° does not; in between the readings cannot tell (a fresh fit good to ±3° cannot
  tell a 1° error from a 3° one, but it can tell a 9° one).
Otherwise `can_judge` is False and `reason` says why (too little coverage, no accelerometer, ...).

One thing no sphere fit sees: a rotation common to the magnetometer and the calibration. The fresh fit's
invW is symmetric (NXP's convention), so a calibration whose invW carries a rotation (invW' = R·invW) shows
the rotation as a heading difference: that is what a rotated soft iron does to a compass against the
accelerometer's level. Cost: one robust fit and `bootstrap` plain fits of at most `max_points` readings
(about 20 ms for 2000 readings).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.calibration.magnetic import MagFit, fit_robust, solve
from studio.calibration.quality import quality_of, regions_of


@dataclass(frozen=True, slots=True)
class HeadingParams:
    """The limits of `estimate_heading_error` (unit, default, what raising/lowering does).

    max_heading_error_deg: a calibration whose estimated heading error (95th percentile) is above this does
        not fit (°, default 2). 2° is what a carefully calibrated eCompass keeps indoors (datasheets quote
        1–2° after calibration); a hard iron off by 1 µT in a 23 µT horizontal field is ≈2.5° at worst.
        Lowering it flags smaller errors but needs better coverage to judge; raising it tolerates more.
    max_uncertainty_deg: largest heading uncertainty of the fresh fit at which it judges at all (°, default
        4). Beyond it the fit is not a reference: on a few seconds of a sweep it can be 170° off with a ±60°
        scatter, and "170 − 60 > 2" would call a good calibration wrong. Raising it judges from poorer fits.
    max_gaps_pct: largest MotionCal gap figure of the fresh fit at which it can judge (%, default 50, the
        calibrator's `figures_trusted_max_gaps_pct`: on less than half the sphere a fit can look good and
        be wrong). The page's ready rule (15 %) is for accepting a calibration; judging one needs less,
        since the uncertainty says whether the coverage pinned the heading.
    min_rest_points: readings near rest needed to evaluate headings (count, default 30).
    bootstrap: refits for the uncertainty (count, default 16). More gives a steadier figure, costs more.
    blocks: the number of runs of consecutive readings a bootstrap resample is made of (default 40). Fewer,
        longer runs widen the uncertainty (they keep more of the readings' correlation); more runs narrow it
        towards the too-small figure of independent draws.
    per_region: readings kept at most per MotionCal region for the fresh fit (default 30, 3000 over the
        whole sphere): the fit weighs directions, not the time spent in each, as the calibrator's buffer does.
    max_points: readings used at most, evenly spaced over the input (default 2000), to bound the cost.
    seed: the bootstrap's random seed (default 0): the same readings always give the same figures.
    """

    max_heading_error_deg: float = 2.0
    max_uncertainty_deg: float = 4.0
    max_gaps_pct: float = 50.0
    min_rest_points: int = 30
    bootstrap: int = 16
    blocks: int = 40
    per_region: int = 30
    max_points: int = 2000
    seed: int = 0


DEFAULT_HEADING_PARAMS = HeadingParams()


@dataclass(frozen=True, slots=True)
class HeadingEstimate:
    """The heading error of a calibration on a set of readings, or why it cannot be judged."""

    can_judge: bool
    heading_error_deg: float | None
    """95th percentile of |Δψ| against the fresh fit (°); None when it could not be computed."""
    heading_uncertainty_deg: float | None
    """95th percentile of |Δψ| of the bootstrap refits against the fresh fit (°)."""
    gaps_pct: float | None
    """The fresh fit's coverage (MotionCal gaps, %); None without a fit."""
    rest_points: int
    """Readings near rest the headings were evaluated on."""
    reason: str | None
    """Why it cannot judge (a sentence), None when it can."""
    for_coverage: bool = False
    """It cannot judge for lack of coverage (no fresh fit, gaps, uncertainty), not for lack of an accelerometer."""


def heading_differences_deg(calibrated_a: np.ndarray, calibrated_b: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Signed heading of field b minus field a about the unit vectors `up` (N×3 each), in degrees."""
    ha = calibrated_a - np.einsum("ij,ij->i", calibrated_a, up)[:, None] * up
    hb = calibrated_b - np.einsum("ij,ij->i", calibrated_b, up)[:, None] * up
    sin = np.einsum("ij,ij->i", up, np.cross(hb, ha))
    cos = np.einsum("ij,ij->i", ha, hb)
    return np.degrees(np.arctan2(sin, cos))


def _p95_abs(x: np.ndarray) -> float:
    return float(np.percentile(np.abs(x), 95.0))


def _apply(w: np.ndarray, v: np.ndarray, mag: np.ndarray) -> np.ndarray:
    return (mag - v) @ w.T


def _fit_of(fit: MagFit) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(fit.soft_iron_inv, dtype=float), np.asarray(fit.hard_iron_ut, dtype=float)


def _balanced(calibrated: np.ndarray, usable: np.ndarray, per_region: int) -> np.ndarray:
    """Row indices (time order) keeping at most `per_region` usable readings per MotionCal region, evenly
    spread in time within it: a board that lingers in one attitude would otherwise outweigh the rest of the
    sphere, as the calibrator's buffer prevents (studio/calibration/buffer.py spends its room on directions)."""
    rows = np.flatnonzero(usable)
    regions = regions_of(calibrated[rows])
    keep = []
    for r in np.unique(regions):
        members = rows[regions == r]
        if len(members) > per_region:
            members = members[np.linspace(0, len(members) - 1, per_region).round().astype(int)]
        keep.append(members)
    return np.sort(np.concatenate(keep)) if keep else rows


def _block_resample(n: int, blocks: int, rng: np.random.Generator) -> np.ndarray:
    """Row indices of a moving-block bootstrap resample of n rows in time order, about `blocks` blocks.

    Whole runs of consecutive readings are drawn, not single readings: neighbouring readings share their
    attitude and their slow noise, so drawing them one by one would count them as independent and give an
    uncertainty too small (by about 2× on a 100 Hz tumble).
    """
    size = max(1, n // max(1, blocks))
    starts = rng.integers(0, max(1, n - size + 1), -(-n // size))
    return (starts[:, None] + np.arange(size)[None, :]).ravel()[:n] % n


def _cannot(reason: str, gaps: float | None = None, rest: int = 0, error: float | None = None,
            uncertainty: float | None = None, for_coverage: bool = False) -> HeadingEstimate:
    return HeadingEstimate(False, error, uncertainty, gaps, rest, reason, for_coverage)


def estimate_heading_error(soft_iron_inv: np.ndarray, hard_iron_ut: np.ndarray, mag_ut: np.ndarray,
                           accel_g: np.ndarray | None, params: HeadingParams = DEFAULT_HEADING_PARAMS
                           ) -> HeadingEstimate:
    """The heading error of invW, V (3×3, 3) on raw readings `mag_ut` (N×3, finite, outliers already out),
    with `accel_g` (N×3, g, row i beside mag row i; NaN rows allowed) or None. Never raises."""
    p = params
    mag = np.asarray(mag_ut, dtype=float).reshape(-1, 3)
    if len(mag) > p.max_points:
        pick = np.linspace(0, len(mag) - 1, p.max_points).round().astype(int)
        mag = mag[pick]
        accel_g = None if accel_g is None else np.asarray(accel_g, dtype=float).reshape(-1, 3)[pick]
    if accel_g is None:
        return _cannot("There is no accelerometer beside the magnetometer, so no heading can be computed.")
    acc = np.asarray(accel_g, dtype=float).reshape(-1, 3)
    with np.errstate(all="ignore"):
        na = np.linalg.norm(acc, axis=1)
        rest = np.isfinite(na) & (np.abs(na - 1.0) < 0.1)
    n_rest = int(np.count_nonzero(rest))
    if n_rest < p.min_rest_points:
        return _cannot(f"Only {n_rest} readings were taken near rest (at least {p.min_rest_points} are needed to "
                       "compute headings).", rest=n_rest)
    fit, inliers = fit_robust(mag, 10)
    if isinstance(fit, MagFit):
        balanced = _balanced(_apply(*_fit_of(fit), mag), inliers, p.per_region)
        refit, kept = fit_robust(mag[balanced], 10)
        if isinstance(refit, MagFit):
            fit, inliers = refit, np.zeros(len(mag), dtype=bool)
            inliers[balanced[kept]] = True
    if not isinstance(fit, MagFit):
        return _cannot("The readings cannot be fitted afresh (" + "; ".join(fit.reasons).rstrip(".") +
                       "): turn the board through more orientations.", rest=n_rest, for_coverage=True)
    fw, fv = _fit_of(fit)
    gaps = quality_of(_apply(fw, fv, mag[inliers])).gaps_pct
    up = acc[rest] / na[rest, None]
    with np.errstate(all="ignore"):
        fresh = _apply(fw, fv, mag[rest])
        diff = heading_differences_deg(fresh, _apply(np.asarray(soft_iron_inv, float), np.asarray(hard_iron_ut, float),
                                                     mag[rest]), up)
    error = _p95_abs(diff) if np.all(np.isfinite(diff)) else None
    rng = np.random.default_rng(p.seed)
    pts = mag[inliers]
    spreads = []
    for _ in range(p.bootstrap):
        refit = solve(pts[_block_resample(len(pts), p.blocks, rng)], 10)
        if not isinstance(refit, MagFit):
            continue
        with np.errstate(all="ignore"):
            spreads.append(heading_differences_deg(fresh, _apply(*_fit_of(refit), mag[rest]), up))
    uncertainty = _p95_abs(np.concatenate(spreads)) if spreads else None
    if uncertainty is not None and not math.isfinite(uncertainty):
        uncertainty = None
    if gaps > p.max_gaps_pct:
        return _cannot(f"The readings cover too little of the sphere to judge the heading (gaps {gaps:.0f} %, at "
                       f"most {p.max_gaps_pct:g} % are needed): turn the board through more orientations.",
                       gaps, n_rest, error, uncertainty, True)
    if error is None:
        return _cannot("The calibration gives headings that are not numbers on these readings.", gaps, n_rest)
    limit = p.max_heading_error_deg
    if uncertainty is None or uncertainty > p.max_uncertainty_deg or abs(error - limit) <= uncertainty:
        shown = "an unknown amount" if uncertainty is None else f"±{uncertainty:.1f}°"
        return _cannot(f"The heading error is {error:.1f}°, but a fresh fit of these readings pins the heading "
                       f"only to {shown}, so it cannot say whether the error is within {limit:g}°: turn the "
                       "board through more orientations.", gaps, n_rest, error, uncertainty, True)
    return HeadingEstimate(True, error, uncertainty, gaps, n_rest, None)
