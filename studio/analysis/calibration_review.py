"""Whether the calibration a session was recorded with fits that session's own magnetometer readings.

The recording header's `calibration` object holds what was in use (`{"magnetic", "accel", "gyro"}`, each
a calibration's JSON or null). The magnetic one is checked on the session's raw readings with
`studio.calibration.check.check_calibration`, the check behind `studio magcal --check`.

A board lying still shows the magnetometer one direction of the field: the check can then compare the
field strength and the dip with the calibration's, but a hard-iron error along that direction looks
like a change of place, and the residual about the sphere measures only noise. So a still session that
passes is "cannot judge fully" (`fits` None), never a false "fits"; a still session that fails is a
real finding (|B| or the dip is off), and stays a failure.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from studio.calibration.check import DEFAULT_CHECK_PARAMS, CalibrationCheck, check_calibration


@dataclass(frozen=True, slots=True)
class ReviewParams:
    """When readings are too few directions of the field to judge a calibration's shape."""

    min_spread_deg: float = 30.0
    """The readings must point at least this far from their median direction (the largest angle, °,
    default 30) for the check's verdict to stand. A still board spreads by its noise (well under 1°); a
    tumble by up to 180°. Lowering it trusts a verdict from a small patch of the sphere (where an error of
    V along the patch's direction hides); raising it needs a wider turn."""


@dataclass(frozen=True, slots=True)
class CalibrationReview:
    """The calibrations in use and the magnetic one's validity on this session, in words."""

    recorded: bool
    """False when the file has no `calibration` in its header (a CSV, a `studio record` recording)."""
    magnetic: Mapping[str, Any] | None
    accel: Mapping[str, Any] | None
    gyro: Mapping[str, Any] | None
    check: CalibrationCheck | None
    """The magnetic check on this session (None: no magnetic calibration, or not readable)."""
    spread_deg: float | None
    """Largest angle of a reading from the median field direction, ° (None without readings)."""
    fits: bool | None
    """True: fits; False: does not; None: no calibration, or it cannot be judged (`verdict` says why)."""
    verdict: str
    """One or two sentences for the report."""


def _calibration(obj: Any) -> Mapping[str, Any] | None:
    return obj if isinstance(obj, Mapping) else None


def direction_spread_deg(mag_ut) -> float | None:
    """Largest angle between a reading's direction and the median direction of all finite readings, °."""
    m = np.asarray(mag_ut, dtype=float).reshape(-1, 3)
    m = m[np.all(np.isfinite(m), axis=1)]
    norms = np.linalg.norm(m, axis=1)
    m = m[norms > 0] / norms[norms > 0, None]
    if not len(m):
        return None
    centre = np.median(m, axis=0)
    size = float(np.linalg.norm(centre))
    if not size > 0:
        return 180.0  # directions cancel out: spread all round
    cos = np.clip(m @ (centre / size), -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def review_calibration(header_calibration: Any, mag_ut, accel_g=None,
                       params: ReviewParams = ReviewParams()) -> CalibrationReview:
    """Reviews the header's calibration object on raw readings `mag_ut` (N×3 µT; `accel_g` N×3 g, row i
    with mag row i, NaN allowed). Never raises."""
    from studio.calibration.magnetic import MagCalibration

    if not isinstance(header_calibration, Mapping):
        return CalibrationReview(False, None, None, None, None, None, None,
                                 "This file does not record which calibration was in use, so none is checked.")
    magnetic, accel, gyro = (_calibration(header_calibration.get(k)) for k in ("magnetic", "accel", "gyro"))
    if magnetic is None:
        return CalibrationReview(True, None, accel, gyro, None, None, None,
                                 "No magnetic calibration was in use: the magnetometer readings are raw, "
                                 "so there is nothing to check.")
    try:
        cal = MagCalibration.from_json(dict(magnetic))
    except (ValueError, TypeError) as exc:
        return CalibrationReview(True, magnetic, accel, gyro, None, None, None,
                                 f"The magnetic calibration in the header cannot be read ({exc}), so it is "
                                 "not checked.")
    mag = np.asarray(mag_ut, dtype=float).reshape(-1, 3)
    acc = None if accel_g is None else np.asarray(accel_g, dtype=float).reshape(-1, 3)
    check = check_calibration(cal, mag, acc)
    spread = direction_spread_deg(mag)
    p = params
    if check.points_used < DEFAULT_CHECK_PARAMS.min_points:
        fits, verdict = None, ("Cannot judge: " + " ".join(check.reasons) if check.reasons
                               else "Cannot judge: too few magnetometer readings.")
    elif not check.fits:
        fits, verdict = False, "Does not fit this session: " + " ".join(check.reasons)
    elif spread is None or not spread >= p.min_spread_deg:
        turned = "no direction" if spread is None else f"only {spread:.1f}° around one direction"
        dip = check.inclination_deg is not None and check.cal_inclination_deg is not None
        compared = "the field strength and the dip could be compared, and they agree" if dip else \
            "the field strength could be compared, and it agrees"
        fits, verdict = None, (
            f"Cannot judge fully: the readings cover {turned} of the field (the board lay still), so only "
            f"{compared}. An error of the hard iron "
            f"along that direction would look the same; turn the board through every orientation and run "
            f"`studio magcal RECORDING --check CAL.json` for a verdict.")
    else:
        fits, verdict = True, (f"Fits this session: the field, its dip and the readings' scatter about the "
                               f"calibrated sphere are within the check's limits ({check.points_used} readings "
                               f"spread over {spread:.0f}°).")
    return CalibrationReview(True, magnetic, accel, gyro, check, spread, fits, verdict)

