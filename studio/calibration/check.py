"""Does a magnetic calibration fit these readings? Its heading error, |B|, dip angle and sphere residual.

A calibration (mag_cal = invW · (mag_raw − V), fitted in a field of B = `field_ut`) belongs to one board in
one magnetic environment. Applied to readings of that board, the calibrated points lie on a sphere of
radius B centred on the origin, and the field dips below the horizontal by the calibration's inclination.
`check_calibration` measures how far a set of raw readings is from that:

- `field_ut`: the median |invW · (m − V)| of the readings (µT). `field_error_pct` = 100·|field − B| / B.
- `residual_fit_error_pct`: 100 · rms(|mag_cal| − F) / B, the rms distance of the calibrated readings from
  the sphere centred on the origin (where the calibration puts the centre) of radius F = `field_ut`, as a
  share of the calibration's B. For residuals small against B this is NXP's fit-error figure, the one
  `fit_error_pct` is (50·√mean((|c|² − B²)²)/B² ≈ 100·rms(|c| − B)/B), so the two compare directly. The
  radius is the readings' own so that a field of another strength (judged by `field_error_pct`) is not
  counted twice; what is left is shape: a wrong V leaves the sphere off-centre, a wrong invW leaves it an
  ellipsoid. For a hard iron off by d µT on a well-covered sphere it is ≈ 100·d/(√3·B) ≈ 57.7·d/B %.
  It is divided by B, not F, so that the readings of another board (a sphere of 48 µT about a point
  1000 µT away) score as the 50–60 % they are off its sphere, not as a few % of 1000 µT.
- `inclination_deg`: the median dip angle of the calibrated field against the accelerometer's readings near
  rest (`studio.calibration.magcal.inclination_deg`), compared with the calibration's `inclination_deg`.
  Either is None when there is no accelerometer reading near rest, or the calibration has none (the
  `studio magcal --json` object carries no inclination); the comparison is then skipped.

Non-finite rows are dropped, then gross outliers (`magnetic.gross_outlier_mask`: spikes far from the bulk
of the cloud, judged without any fit), so a passing magnet or a glitch does not decide the verdict;
`points_used` counts what is left. The function is pure, vectorised and O(N) (a few medians and norms:
about 1 ms for 800 points on this machine), and it never raises: degenerate input gives `fits=False` with a
reason, and every number is finite or None, so `to_json()` is always valid JSON.

- `heading_error_deg` (studio/calibration/heading_error.py): how wrong the headings would be, the 95th
  percentile of the heading difference against a fresh fit of the same readings, with that fit's own
  `heading_uncertainty_deg`. It needs an accelerometer and enough of the sphere: `can_judge` says whether
  the readings were enough. With an accelerometer but too little coverage (or a fresh fit too uncertain),
  `fits` is False and a reason says the readings cannot judge the calibration, rather than calling it
  fitting. Without accelerometer readings near rest no heading exists; `can_judge` is False, `heading_note`
  says why, and the other figures decide. The estimate runs when `CheckParams.heading` is set
  (`SWEEP_CHECK_PARAMS`, what `studio magcal --check` uses); the default leaves it out, for the callers
  that check a few seconds or a still board (the live check, the report, `studio export`'s note), whose
  readings seldom cover the sphere and which would call every calibration unjudgeable.

`fits` is True only when there are at least `min_points` usable readings and every figure that can be
computed is within its limit; `reasons` then is empty. Otherwise `reasons` says why, in sentences for
people. A small patch of the sphere (the board held in one attitude) checks |B| and the dip well, the
residual weakly: an error of V along the patch's direction only changes |B|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.calibration.heading_error import DEFAULT_HEADING_PARAMS, HeadingEstimate, HeadingParams, estimate_heading_error
from studio.calibration.magcal import inclination_deg
from studio.calibration.magnetic import MagCalibration, gross_outlier_mask


@dataclass(frozen=True, slots=True)
class CheckParams:
    """The limits of `check_calibration` (VQF-params style: unit, default, what raising/lowering does).

    max_field_error_pct: largest accepted |field after calibration − calibration's B| / B (%, default 10).
        A good calibration on its own board and place is within 1–3 % (its fit error and the noise); the
        earth field differs by more than 10 % between places a few thousand km apart (25–65 µT over the
        globe), and a board or case with other hard iron is off by hundreds of %. Indoors, steel in a desk
        or a wall changes |B| by a few %, up to ≈10 % close to it. Lowering the limit flags smaller changes
        of place or scale, but also a steel desk; raising it lets a calibration made elsewhere pass.
    max_inclination_error_deg: largest accepted difference of the dip angle (°, default 8). The dip
        changes about 1° per 100–150 km north–south at mid latitudes; a tumble's own estimate scatters by
        1–3° (motion makes the accelerometer a poor level), and a soft-iron error of 5 % tilts the field
        by up to ≈3°. 8° leaves room for those and for indoor disturbance while flagging another continent,
        a wrong soft iron or another board. Lowering it flags smaller soft-iron or location changes but
        fails more checks on readings taken while moving; raising it tolerates more.
    max_residual_fit_error_pct: largest accepted residual fit error about the calibrated sphere (%,
        default 6). A fitting calibration gives about its own fit error (1–3 % for a good one; MotionCal
        sends below 5 %, NXP's Toolbox shows four bars up to 6.5 %). A hard iron off by d gives ≈57.7·d/B %
        (see the module text), so 6 % is a V error of ≈5 µT in a 48 µT field, together with the usual
        noise: the same size as the history's drift warning (`history.DriftParams.max_step_ut`). Lowering
        it flags smaller hard-iron changes, and noisy parts; raising it tolerates larger ones.
    min_points: usable readings needed before any verdict (count, default 50). Fewer give figures that
        swing with every new reading (and `fits` is False with a reason). Raise it for steadier verdicts;
        lowering it gives an earlier but jumpier one.
    heading: the heading-error estimate's limits (`heading_error.HeadingParams`: 2° error, judged with its
        uncertainty); None (the default) leaves the estimate out. `SWEEP_CHECK_PARAMS` sets it.
    """

    max_field_error_pct: float = 10.0
    max_inclination_error_deg: float = 8.0
    max_residual_fit_error_pct: float = 6.0
    min_points: int = 50
    heading: HeadingParams | None = None


DEFAULT_CHECK_PARAMS = CheckParams()
SWEEP_CHECK_PARAMS = CheckParams(heading=DEFAULT_HEADING_PARAMS)
"""The check of a sweep (`studio magcal --check`): with the heading-error estimate."""

CANNOT_JUDGE = "These readings cannot judge the calibration's heading error."
"""How the reason starts when the readings are too few or too one-sided to judge the heading."""


@dataclass(frozen=True, slots=True)
class CalibrationCheck:
    """The verdict of `check_calibration`: the DESIGN.md `studio magcal --check` object (see `to_json`)."""

    fits: bool
    field_ut: float | None
    """Median |B| of the readings after calibration (µT); None without a usable reading."""
    cal_field_ut: float | None
    """The field the calibration was fitted in, its B (µT); None when it is not a finite number."""
    field_error_pct: float | None
    """100·|field_ut − cal_field_ut| / cal_field_ut (%); None when either is missing or B ≤ 0."""
    residual_fit_error_pct: float | None
    """100·rms(|mag_cal| − field_ut) / cal_field_ut (%): the readings' distance from an origin-centred sphere."""
    inclination_deg: float | None
    """Median dip of the calibrated field near rest (°); None without accelerometer readings near rest."""
    cal_inclination_deg: float | None
    """The calibration's dip (°); None when it has none."""
    reasons: tuple[str, ...]
    """Why it does not fit, one sentence each for people; empty when it fits."""
    points_used: int
    """Readings the figures were computed from (finite, not gross outliers)."""
    heading_error_deg: float | None = None
    """95th percentile of the heading difference against a fresh fit of the readings (°); None when not computed."""
    heading_uncertainty_deg: float | None = None
    """The fresh fit's own heading uncertainty (95th percentile over bootstrap refits, °)."""
    can_judge: bool = False
    """True when the readings were enough to estimate the heading error (accelerometer, coverage, uncertainty)."""
    gaps_pct: float | None = None
    """The readings' coverage after the fresh fit (MotionCal gaps, %); None without a fit."""
    heading_note: str | None = None
    """Why the heading error was not judged (a sentence), None when it was."""

    def to_json(self) -> dict:
        return {
            "fits": bool(self.fits),
            "field_ut": self.field_ut,
            "cal_field_ut": self.cal_field_ut,
            "field_error_pct": self.field_error_pct,
            "residual_fit_error_pct": self.residual_fit_error_pct,
            "inclination_deg": self.inclination_deg,
            "cal_inclination_deg": self.cal_inclination_deg,
            "reasons": list(self.reasons),
            "points_used": int(self.points_used),
            "heading_error_deg": self.heading_error_deg,
            "heading_uncertainty_deg": self.heading_uncertainty_deg,
            "can_judge": bool(self.can_judge),
            "gaps_pct": self.gaps_pct,
            "heading_note": self.heading_note,
        }


def _finite(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError, OverflowError):
        return None
    return v if math.isfinite(v) else None


def _rows(values) -> np.ndarray:
    """An N×3 float array of `values` (anything array-like); an empty one when it is not N×3-shaped."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return np.zeros((0, 3))
    if arr.ndim == 2 and arr.shape[1] == 3:
        return arr
    if arr.ndim == 1 and arr.size == 3:
        return arr.reshape(1, 3)
    return np.zeros((0, 3))


def _ut(x: float) -> str:
    """A field for a sentence: 48.1 µT, 1012 µT."""
    return f"{x:.0f} µT" if abs(x) >= 100.0 else f"{x:.1f} µT"


def _matrix_and_offset(cal: MagCalibration) -> tuple[np.ndarray, np.ndarray] | None:
    try:
        w = np.asarray(cal.soft_iron_inv, dtype=float).reshape(3, 3)
        v = np.asarray(cal.hard_iron_ut, dtype=float).reshape(3)
    except (TypeError, ValueError, OverflowError):
        return None
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(v))):
        return None
    return w, v


def check_calibration(cal: MagCalibration, mag_ut, accel_g=None,
                      params: CheckParams = DEFAULT_CHECK_PARAMS) -> CalibrationCheck:
    """Checks `cal` on raw magnetometer readings `mag_ut` (N×3, µT, board axes).

    `accel_g` (N×3, g, specific force, row i taken with mag row i; NaN rows allowed) adds the dip-angle
    comparison; with another number of rows it is ignored. Never raises; see the module text.
    """
    reasons: list[str] = []
    cal_field = _finite(getattr(cal, "field_ut", None))
    cal_incl = _finite(getattr(cal, "inclination_deg", None))
    mag = _rows(mag_ut)
    acc = _rows(accel_g) if accel_g is not None else None
    if acc is not None and len(acc) != len(mag):
        acc = None
    wv = _matrix_and_offset(cal)
    if wv is None or cal_field is None:
        reasons.append("This calibration has values that are not numbers, so it cannot be applied.")
        return CalibrationCheck(False, None, cal_field, None, None, None, cal_incl, tuple(reasons), 0)
    w, v = wv
    with np.errstate(all="ignore"):
        keep = ~gross_outlier_mask(mag)  # non-finite rows are never kept
        calibrated = (mag[keep] - v) @ w.T
        ok = np.all(np.isfinite(calibrated), axis=1)
        calibrated = calibrated[ok]
        radius = np.linalg.norm(calibrated, axis=1)
        ok_r = np.isfinite(radius)
        calibrated, radius = calibrated[ok_r], radius[ok_r]
    n = int(len(radius))

    field = residual = field_err = incl = None
    estimate: HeadingEstimate | None = None
    if n and params.heading is not None and n >= params.min_points:
        idx_h = np.flatnonzero(keep)[ok][ok_r]
        with np.errstate(all="ignore"):
            estimate = estimate_heading_error(w, v, mag[idx_h], None if acc is None else acc[idx_h], params.heading)
    if n:
        with np.errstate(all="ignore"):
            field = _finite(np.median(radius))
            if field is not None and cal_field > 0.0:
                field_err = _finite(100.0 * abs(field - cal_field) / cal_field)
                residual = _finite(100.0 * math.sqrt(float(np.mean((radius - field) ** 2))) / cal_field)
        if acc is not None:
            idx = np.flatnonzero(keep)[ok][ok_r]
            with np.errstate(all="ignore"):
                incl = _finite(inclination_deg(calibrated, acc[idx]))

    p = params
    if n == 0:
        reasons.append(f"No usable magnetometer readings: at least {p.min_points} are needed to check a "
                       "calibration.")
    elif n < p.min_points:
        reasons.append(f"Only {n} reading{'s' if n != 1 else ''}: at least {p.min_points} are needed to check "
                       "a calibration.")
    if cal_field <= 0.0:
        reasons.append(f"This calibration's field is {_ut(cal_field)}, so no field can be compared with it.")
    if field_err is not None and field is not None and field_err > p.max_field_error_pct:
        reasons.append(f"The field after calibration is {_ut(field)}, but this calibration was made in a "
                       f"{_ut(cal_field)} field ({field_err:.0f} % off, the limit is "
                       f"{p.max_field_error_pct:g} %): it belongs to another board or another place, or steel "
                       "or a magnet is near the board.")
    if n and field is not None and cal_field > 0.0 and residual is None:
        reasons.append("The readings are spread too far apart to be compared with a sphere.")
    if residual is not None and residual > p.max_residual_fit_error_pct:
        fitted = _finite(getattr(cal, "fit_error_pct", None))
        own = f"; this calibration fitted its own readings with {fitted:.1f} %" if fitted is not None else ""
        reasons.append(f"After calibration the readings scatter {residual:.1f} % about a sphere (the limit is "
                       f"{p.max_residual_fit_error_pct:g} %{own}): the hard or soft iron is no longer this "
                       "calibration's (a new case, a battery, a magnet moved), so calibrate again.")
    if incl is not None and cal_incl is not None:
        d = abs(incl - cal_incl)
        if d > p.max_inclination_error_deg:
            reasons.append(f"The field dips {incl:.1f}° after calibration, but {cal_incl:.1f}° when this "
                           f"calibration was made ({d:.1f}° apart, the limit is {p.max_inclination_error_deg:g}°): "
                           "the soft iron has changed, this is another place, or steel nearby bends the field.")
    note = None
    if estimate is not None:
        if estimate.can_judge and estimate.heading_error_deg is not None:
            limit = params.heading.max_heading_error_deg  # type: ignore[union-attr]
            if estimate.heading_error_deg > limit:
                reasons.append(f"With this calibration headings would be off by up to {estimate.heading_error_deg:.1f}° "
                               f"(95th percentile, against a fresh fit of these readings that is good to "
                               f"±{estimate.heading_uncertainty_deg:.1f}°; the limit is {limit:g}°): the hard or soft "
                               "iron is not this calibration's any more, so calibrate again.")
        elif estimate.for_coverage:
            # an accelerometer was there: what is missing is coverage, so no verdict rather than "fits"
            reasons.append(f"{CANNOT_JUDGE} " + (estimate.reason or ""))
        else:
            note = estimate.reason
    elif params.heading is not None and n < params.min_points:
        note = "Too few readings to estimate the heading error."
    return CalibrationCheck(fits=not reasons, field_ut=field, cal_field_ut=cal_field, field_error_pct=field_err,
                            residual_fit_error_pct=residual, inclination_deg=incl, cal_inclination_deg=cal_incl,
                            reasons=tuple(reasons), points_used=n,
                            heading_error_deg=None if estimate is None else _finite(estimate.heading_error_deg),
                            heading_uncertainty_deg=None if estimate is None else _finite(estimate.heading_uncertainty_deg),
                            can_judge=bool(estimate is not None and estimate.can_judge),
                            gaps_pct=None if estimate is None else _finite(estimate.gaps_pct), heading_note=note)
