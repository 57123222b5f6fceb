"""The page's live magnetic calibration over a whole recording in one pass: each row's field as the fusion gets it, and where the fusion re-locks.

What a person does on the page, done by rule: start the live calibration with the first reading, let it
fit as the readings arrive (the session's own `apply`: a fit step every `step_every` magnetometer
readings, each row calibrated with the calibration in use, raw before the first), and accept the
calibration as soon as the page calls it ready (`MagCalProgress.ready`: every MotionCal figure passes
and B is plausible); from then on it stays, as after the page's Accept. The fusion re-locks to the field
wherever the calibration in use appears or moves its hard iron (`relock_needed`, the pipeline's rule).
After the acceptance, the page's live check (`LiveCheck`, once a second on the newest raw readings)
judges whether the calibration still fits; its verdicts are counted, not acted on (on the page they
are a warning for a person to weigh).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.calibration.live_check import LiveCheck, LiveCheckParams
from studio.calibration.magnetic import MagCalibration
from studio.calibration.session import CalibrationSession
from studio.samples import Sample

RELOCK_HARD_IRON_UT = 0.8
"""A hard-iron change (µT) beyond which the fusion re-locks to the field (MotionCal resets its filter there)."""


def relock_needed(mag: MagCalibration | None, last_hard_iron_ut) -> tuple[bool, tuple[float, float, float] | None]:
    """(whether the fusion must re-lock, the hard iron to compare the next calibration with): True when
    the calibration in use (`mag`) appears, goes, or moves its hard iron by more than
    `RELOCK_HARD_IRON_UT` from `last_hard_iron_ut` (None: none was in use)."""
    v = tuple(mag.hard_iron_ut) if mag is not None and mag.is_calibrated else None
    if v is None and last_hard_iron_ut is None:
        return False, None
    if v is not None and last_hard_iron_ut is not None and math.dist(v, last_hard_iron_ut) <= RELOCK_HARD_IRON_UT:
        return False, last_hard_iron_ut
    return True, v


@dataclass(frozen=True, slots=True)
class LivePass:
    """The outcome of `live_calibration_pass`."""

    mag_ut: np.ndarray
    """(N, 3) the field as the fusion gets it: calibrated where a calibration was in use, raw before, NaN
    where there was no reading."""
    relock_rows: np.ndarray
    """Rows before which the fusion re-locks (`magnetic_calibration_changed`)."""
    first_in_use_s: float | None
    """Time of the first row calibrated (None: no calibration was ever accepted by the fit)."""
    accepted_s: float | None
    """Time the calibration was ready and accepted (None: never ready)."""
    calibration: MagCalibration | None
    """The calibration in use at the end."""
    checks: int
    """Live checks after the acceptance, and those that found the calibration not fitting."""
    checks_failed: int

    def summary(self) -> str:
        """One line for `studio fuse`'s standard error."""
        cal = self.calibration
        if cal is None or not cal.is_calibrated:
            return "live magnetic calibration: no calibration fitted (turn the board through more directions)"
        when = (f"ready and accepted at {self.accepted_s:.1f} s" if self.accepted_s is not None
                else "never ready (the fit in use at each row was applied)")
        return (f"live magnetic calibration: first fit in use at {self.first_in_use_s:.1f} s, {when}; "
                f"model {cal.model}, B {cal.field_ut:.1f} µT, fit error {cal.fit_error_pct:.1f} %, hard iron "
                f"({cal.hard_iron_ut[0]:.1f}, {cal.hard_iron_ut[1]:.1f}, {cal.hard_iron_ut[2]:.1f}) µT; "
                f"{len(self.relock_rows)} re-locks; live check: {self.checks_failed} of {self.checks} "
                "checks found it not fitting")


def live_calibration_pass(t_s: np.ndarray, accel_g: np.ndarray, mag_ut: np.ndarray,
                          check: LiveCheckParams = LiveCheckParams()) -> LivePass:
    """Runs the page's live magnetic calibration over rows (t_s (N,), accel_g and raw mag_ut (N, 3), NaN
    rows = no reading), as the module docstring describes."""
    n = len(t_s)
    session = CalibrationSession(None)
    session.start()
    out = np.full((n, 3), np.nan)
    relock: list[int] = []
    last_v = None
    first_in_use = accepted = None
    has_mag = ~np.isnan(mag_ut).any(axis=1)
    has_acc = ~np.isnan(accel_g).any(axis=1)
    seen = 0
    i = 0
    # the rows until the acceptance, one Sample at a time through the session, as the pipeline feeds it
    for i in range(n):
        m = tuple(mag_ut[i].tolist()) if has_mag[i] else None
        a = tuple(accel_g[i].tolist()) if has_acc[i] else None
        t = float(t_s[i])
        cal_sample = session.apply(Sample(t_s=t, accel_g=a, mag_ut=m))
        if cal_sample.mag_ut is not None:
            out[i] = cal_sample.mag_ut
        moved, last_v = relock_needed(session.magnetic, last_v)
        if moved:
            relock.append(i)
        if first_in_use is None and last_v is not None:
            first_in_use = t
        if m is not None:
            seen += 1
            if seen % session.step_every == 0 and session.view().progress.ready:
                session.accept()
                accepted = t
                break
    cal = session.magnetic
    checks = failed = 0
    if accepted is not None:
        # the calibration stays: the rest is calibrated at once, and checked as the page checks it
        rest = slice(i + 1, n)
        ok = has_mag[rest]
        out[rest][ok] = cal.apply_array(mag_ut[rest][ok])
        live = LiveCheck(check)
        for j in range(i + 1, n):
            if live.due(float(t_s[j])):
                lo = max(0, j + 1 - check.points)
                view = live.run(cal, mag_ut[lo:j + 1], accel_g[lo:j + 1], float(t_s[j]))
                checks += 1
                failed += view is not None and not view.check.fits
    return LivePass(out, np.asarray(relock, int), first_in_use, accepted, cal, checks, failed)


__all__ = ["LivePass", "RELOCK_HARD_IRON_UT", "live_calibration_pass", "relock_needed"]
