"""The page's live magnetic calibration over a whole recording in one pass: each row's field as the fusion gets it, and where the fusion re-locks.

What a person does on the page, done by rule: start the live calibration with the first reading, let it
fit as the readings arrive (the session's own `apply`: a fit step every `step_every` magnetometer
readings), and accept the calibration as soon as the page calls it ready (`MagCalProgress.ready`: every
MotionCal figure passes and B is plausible); from then on it stays, as after the page's Accept. After
the acceptance, the page's live check (`LiveCheck`, once a second on the newest raw readings) judges
whether the calibration still fits; its verdicts are counted, not acted on (on the page they are a
warning for a person to weigh).

Until the acceptance, what the fusion gets depends on whether there is a gyro:
- without one, each row is calibrated with the page's fit in use (raw before the first), and the fusion
  re-locks wherever that fit appears or moves its hard iron (`relock_needed`, the pipeline's rule);
- with one (`gyro_dps`), with the gyro's hard-iron estimate (`gyro_hard_iron`): a phone carried while
  walking never covers the sphere the page's fits and its ready rules need (tyrex's clean walks: the
  first fit at 7–115 s, 10–30 µT off Android's hard iron, never ready), while the gyro's estimate is
  usable within seconds and 1.5–6 µT off. The fusion re-locks when the estimate is first usable
  (the field jumps from the raw ≈ 420 µT to the earth's); later estimates are handed over without a
  re-lock (a re-lock takes the heading from one period's eCompass, a jump of several degrees while
  walking, and the filter's field reference follows a change of a few µT by itself), and so is the
  page's calibration once accepted. One exception: a second re-lock when the estimate, within 30 s of the
  first, has settled more than 4 µT from the V first locked (`SettledRelock`: the field strength the
  filter learned at the first lock would be off).
Every row's field uses only readings up to it (causal, as a live tool would run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.calibration.gyro_hard_iron import GyroHardIronParams, HardIronTrack, track_hard_iron
from studio.calibration.live_check import LiveCheck, LiveCheckParams
from studio.calibration.magnetic import MagCalibration
from studio.calibration.quality import quality_of
from studio.calibration.session import CalibrationSession
from studio.samples import Sample

RELOCK_HARD_IRON_UT = 0.8
"""A hard-iron change (µT) beyond which the fusion re-locks to the field (MotionCal resets its filter there)."""

HANDOVER_UT = 0.8
"""A change of the gyro's estimate (µT) beyond which it is handed to the fusion."""


@dataclass(frozen=True, slots=True)
class SettledRelock:
    """When the fusion re-locks a second time, to the gyro's estimate once it has settled (units in the names).

    Why. The first lock comes as soon as the estimate is usable (1.5 s into most walks), when V can still
    be 2–14 µT off where it settles: kalman9 learns the field's strength and dip at a lock, and a strength
    learned with that early V can be more than its tolerance off the true one, so the filter then coasts
    on the gyro, often for a minute (Guillaume's disturbed texting walk: 35.5 µT learned, 43 µT true, 71°
    off after 40 s). Locking later instead costs the seconds on the raw field (about 150° off each). So:
    one more lock, once V has settled far from the V first locked.
    """

    moved_ut: float = 4.0
    """The settled V must be more than this far from the V of the first lock."""
    settled_ut: float = 1.0
    """V counts as settled when it moved less than this over the last `settled_s`."""
    settled_s: float = 1.0
    within_s: float = 30.0
    """Only this long after the first lock (the start's convergence, not a later change of place)."""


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
    """Time of the first row calibrated (None: no calibration was ever in use)."""
    accepted_s: float | None
    """Time the page's calibration was ready and accepted (None: never ready)."""
    calibration: MagCalibration | None
    """The calibration in use at the end."""
    checks: int
    """Live checks after the acceptance, and those that found the calibration not fitting."""
    checks_failed: int
    handovers: int = 0
    """Calibrations handed to the fusion (re-locks included)."""
    source: str = "the page's fit"
    """What calibrated the field at the end, in words."""
    gyro_track: HardIronTrack | None = None
    """The gyro's hard-iron estimate after each reading (None without a gyro)."""

    def summary(self) -> str:
        """One line for `studio fuse`'s standard error."""
        cal = self.calibration
        if cal is None or not cal.is_calibrated:
            return "live magnetic calibration: no calibration fitted (turn the board through more directions)"
        when = (f"the page's fit ready and accepted at {self.accepted_s:.1f} s" if self.accepted_s is not None
                else "the page's fit never ready")
        return (f"live magnetic calibration: first fit in use at {self.first_in_use_s:.1f} s, {when}; at the end "
                f"{self.source}: model {cal.model}, B {cal.field_ut:.1f} µT, fit error {cal.fit_error_pct:.1f} %, "
                f"hard iron ({cal.hard_iron_ut[0]:.1f}, {cal.hard_iron_ut[1]:.1f}, {cal.hard_iron_ut[2]:.1f}) µT; "
                f"{self.handovers} handed over, {len(self.relock_rows)} re-locks; live check: "
                f"{self.checks_failed} of {self.checks} checks found it not fitting")


def live_calibration_pass(t_s: np.ndarray, accel_g: np.ndarray, mag_ut: np.ndarray,
                          check: LiveCheckParams = LiveCheckParams(), gyro_dps: np.ndarray | None = None,
                          gyro: GyroHardIronParams = GyroHardIronParams(),
                          settled: SettledRelock | None = SettledRelock(), page: PagePass | None = None) -> LivePass:
    """Runs the page's live magnetic calibration over rows (t_s (N,), accel_g and raw mag_ut (N, 3), NaN
    rows = no reading), as the module docstring describes; with gyro_dps (N, 3) (°/s, bias-compensated),
    the gyro's hard-iron estimate is what the fusion gets until the page's calibration is accepted
    (`settled`: its second re-lock, None: none). `page`: the page's pass over the same rows when already
    run (`page_pass`: it does not depend on the gyro's settings)."""
    n = len(t_s)
    page = page_pass(t_s, accel_g, mag_ut) if page is None else page
    track = None
    if gyro_dps is not None and np.isfinite(gyro_dps).all(axis=1).any():
        track = track_hard_iron(t_s, gyro_dps, mag_ut, gyro)
    handed = None if track is None else _gyro_hand_over(t_s, mag_ut, page, track, gyro, settled)
    if handed is None:
        out, relock, first_in_use, cal = page.mag_ut, page.relock_rows, page.first_in_use_s, page.calibration
        handovers = len(relock)
        source = "the page's fit"
    else:
        out, relock, first_in_use, cal, handovers = handed
        source = "the gyro's hard-iron estimate" if page.accepted_i is None else "the page's accepted fit"
    checks = failed = 0
    accepted = page.accepted_i
    if accepted is not None:
        # the accepted calibration is checked as the page checks it
        live = LiveCheck(check)
        for j in range(accepted + 1, n):
            if live.due(float(t_s[j])):
                lo = max(0, j + 1 - check.points)
                view = live.run(page.calibration, mag_ut[lo:j + 1], accel_g[lo:j + 1], float(t_s[j]))
                checks += 1
                failed += view is not None and not view.check.fits
    return LivePass(out, relock, first_in_use, None if accepted is None else float(t_s[accepted]), cal, checks,
                    failed, handovers, source, track)


@dataclass(frozen=True, slots=True)
class PagePass:
    """The page's calibration over the rows, alone: the field as the page calibrates it, where the
    fusion re-locks by the pipeline's rule, and the row of the acceptance."""

    mag_ut: np.ndarray
    relock_rows: np.ndarray
    first_in_use_s: float | None
    accepted_i: int | None
    calibration: MagCalibration | None


def page_pass(t_s: np.ndarray, accel_g: np.ndarray, mag_ut: np.ndarray) -> PagePass:
    """The page's calibration alone over rows (t_s (N,), accel_g and raw mag_ut (N, 3)), until it is ready
    and accepted (`PagePass`)."""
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
    # the rows until the acceptance, one Sample at a time through the session, as the pipeline feeds it
    for i in range(n):
        m = tuple(mag_ut[i].tolist()) if has_mag[i] else None
        a = tuple(accel_g[i].tolist()) if has_acc[i] else None
        cal_sample = session.apply(Sample(t_s=float(t_s[i]), accel_g=a, mag_ut=m))
        if cal_sample.mag_ut is not None:
            out[i] = cal_sample.mag_ut
        moved, last_v = relock_needed(session.magnetic, last_v)
        if moved:
            relock.append(i)
        if first_in_use is None and last_v is not None:
            first_in_use = float(t_s[i])
        if m is not None:
            seen += 1
            if seen % session.step_every == 0 and session.view().progress.ready:
                session.accept()
                accepted = i
                break
    cal = session.magnetic
    if accepted is not None:
        # the calibration stays: the rest is calibrated at once
        rest = np.arange(accepted + 1, n)[has_mag[accepted + 1:]]
        out[rest] = cal.apply_array(mag_ut[rest])
    return PagePass(out, np.asarray(relock, int), first_in_use, accepted, cal)


def _gyro_hand_over(t_s, mag_ut, page: PagePass, track: HardIronTrack, params: GyroHardIronParams,
                    settled: SettledRelock | None):
    """The field the fusion gets with the gyro's estimate: raw until the estimate is first usable (the
    first re-lock), then raw − V, V handed over whenever it moved by more than `HANDOVER_UT` (no re-lock;
    `settled`: the one exception), and the page's calibration from its acceptance on (no re-lock). Returns
    (field, re-lock rows, first time in use, calibration at the end, handovers), or None when the estimate
    is never usable."""
    n = len(t_s)
    usable = track.usable(params)
    if not usable.any():
        return None
    first = int(np.flatnonzero(usable)[0])
    v = track.hard_iron_ut
    t_read = t_s[track.rows]
    # the reading whose estimate is in use, after each reading: handed over when it moved enough
    in_use = np.full(len(track.rows), -1)
    locks = [first]
    cur = first
    for k in range(first, len(track.rows)):
        if usable[k] and len(locks) == 1 and _settled_far(settled, v, t_read, first, k):
            cur = k
            locks.append(k)
        elif usable[k] and math.dist(v[k], v[cur]) > HANDOVER_UT:
            cur = k
        in_use[k] = cur
    handovers = len(np.unique(in_use[in_use >= 0]))
    # each row takes the estimate of the newest reading at or before it
    latest = np.searchsorted(track.rows, np.arange(n), side="right") - 1
    idx = np.where(latest >= 0, in_use[np.clip(latest, 0, None)], -1)
    out = mag_ut.copy()
    calibrated = idx >= 0
    out[calibrated] -= v[idx[calibrated]]
    stop = n if page.accepted_i is None else page.accepted_i + 1
    out[stop:] = page.mag_ut[stop:]
    relock = np.asarray([r for r in track.rows[locks] if r < stop], int)
    cal = page.calibration if page.accepted_i is not None else _as_calibration(track, in_use[-1], t_s, mag_ut, params)
    return out, relock, float(t_s[track.rows[first]]), cal, handovers + (page.accepted_i is not None)


def _settled_far(settled: SettledRelock | None, v: np.ndarray, t_read: np.ndarray, first: int, k: int) -> bool:
    """Whether the estimate after reading k calls for `SettledRelock`'s re-lock (first: the first lock's reading)."""
    if settled is None or t_read[k] - t_read[first] > settled.within_s or math.dist(v[k], v[first]) <= settled.moved_ut:
        return False
    j = _first_within(t_read, k, settled.settled_s)
    return float(np.max(np.linalg.norm(v[j:k + 1] - v[k], axis=1))) < settled.settled_ut


def _first_within(t_read: np.ndarray, k: int, span_s: float) -> int:
    """The first reading at most span_s before reading k (t_read: the readings' times, s, ascending)."""
    return int(np.searchsorted(t_read, t_read[k] - span_s, side="left"))


def _as_calibration(track: HardIronTrack, k: int, t_s: np.ndarray, mag_ut: np.ndarray,
                    params: GyroHardIronParams) -> MagCalibration:
    """The gyro's estimate after reading k as a 4-element calibration, its figures from the readings of
    the last `memory_s` before it."""
    t_read = t_s[track.rows]
    first = _first_within(t_read, k, params.memory_s)
    v = track.hard_iron_ut[k]
    pts = mag_ut[track.rows[first:k + 1]] - v
    r = np.linalg.norm(pts, axis=1)
    b = float(r.mean())
    q = quality_of(pts)
    return MagCalibration(model=4, hard_iron_ut=tuple(float(x) for x in v), field_ut=b,
                          fit_error_pct=float(100.0 * np.sqrt(np.mean((r - b) ** 2)) / b), gaps_pct=q.gaps_pct,
                          variance_pct=q.variance_pct, wobble_pct=q.wobble_pct, points_used=len(pts))


__all__ = ["HANDOVER_UT", "LivePass", "RELOCK_HARD_IRON_UT", "PagePass", "SettledRelock",
           "live_calibration_pass", "page_pass", "relock_needed"]
