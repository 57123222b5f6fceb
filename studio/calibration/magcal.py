"""The live magnetic calibrator: a buffer that keeps coverage, fits that grow with the data, NXP acceptance.

What it corrects. A magnetometer on a board reads m = W·b + V + noise: `b` the earth field rotated into
the board (≈25–65 µT), `V` the hard iron of magnets, speakers and magnetised steel on the board (up to
≈1000 µT in a phone), `W` the soft iron of nearby ferrous metal and the sensor's own gains and cross-axis
terms. Turning the board moves `m` over an ellipsoid; fitting it gives mag_cal = invW·(m − V) on a sphere
of radius B.

State machine (every transition goes through `_enter`):

    COLLECTING ──(enough points for the 4-element model)──► FITTING ──(a fit passes acceptance)──► VALID
         ▲                                                                                          │
         └────────────────────────────── reset() ◄──────────────────────────────────────────────────┘

- COLLECTING: fewer active points than the 4-element model needs; no calibration yet.
- FITTING: fits are being tried, none has been accepted.
- VALID: a calibration is in use (its model is 4, 7 or 10). Refits continue as data arrives; a rejected
  refit leaves the last good calibration in place. A calibration loaded from the store starts here.

Per step (at most one fit attempt, never on the `add` path):
1. The fit error of the calibration in use ages (e-folding time `fit_error_aging_s`), so that one lucky
   fit cannot lock out later ones (NXP ages it, MotionCal ×1.02 per run).
2. The model is the highest one that both the point count (`min_points_*`) and the coverage allow:
   the cloud's principal spreads (`min_spread_ratio_*`: turning about one axis leaves one spread near the
   noise) and the MotionCal gap figure (`max_gaps_pct_*`). Each step down is given a reason.
3. The fit is robust (gross outliers then residual outliers are left out). When it is of a higher order
   than the model below it, that lower model is fitted to the same points too: the higher one is used
   only if its fit error is at least `min_improvement_pct` lower ("clearly better") — more parameters
   always fit a little better, which is not evidence of soft iron.
4. Acceptance (NXP V7): `min_field_ut` ≤ B ≤ `max_field_ut` and fit ≤ `max_fit_error_pct`; then, with a
   calibration in use, the trial must have a fit error ≤ the aged one, or be of a higher order with fit ≤
   `higher_model_fit_pct`.
5. On acceptance the buffer is re-binned around the new calibration. Outliers are left out of the fit but
   kept in the buffer, so that a changed environment can take over once it is the majority.

Ready. A calibration in use is not yet a calibration to accept. `progress.ready` is True only when
- a calibration is in use (VALID), and
- every MotionCal figure passes (`READY_LIMITS`: gaps < 15 %, variance < 4.5 %, wobble < 4 %, fit error
  < 5 %), and
- its field B is plausible: within `ready_min_field_ut`…`ready_max_field_ut`, and within
  `expected_field_tolerance_pct` of the expected field when one is given (a number, or the World Magnetic
  Model at the user's location: studio/calibration/earthfield.py).
`ready` is derived from the state, not a state of its own: it depends on figures that move with every
step (a buffer change can lift the gaps over 15 % again), so a READY state would need transitions both
ways on every step and every reader of VALID would have to learn a second name for "a calibration is in
use". `ready_reasons` says, in plain sentences, what is still missing. `figure_passes` gives each figure's
✓/✗; none passes while the figures cannot be trusted: no calibration, an implausible B, or gaps above
`figures_trusted_max_gaps_pct` (a fit on part of the sphere can have a small fit error and a wrong B).

Cost: `add` is O(1) (a few µs). `step` is O(N) for N ≤ `buffer.max_points`; the benchmark measures it
(about 2–6 ms for 800 points).

The settings (`MagCalParams`), the states and the progress report are in `magcal_params.py` (importable
from here too).
"""

from __future__ import annotations

import dataclasses
import math
import time
from datetime import datetime, timezone
from typing import Sequence

import numpy as np

from studio.calibration.buffer import MagBuffer
from studio.calibration.earthfield import ExpectedField, as_expected_field
from studio.calibration.magcal_params import FIGURES, MagCalParams, MagCalProgress, MagCalState  # noqa: F401
from studio.calibration.magnetic import MagCalibration, MagFit, MagFitRejection, fit_robust, principal_spread
from studio.calibration.quality import EMPTY_QUALITY, READY_LIMITS, Quality, quality_of, suggest_direction


def _utc_now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def inclination_deg(calibrated_ut: np.ndarray, accel_g: np.ndarray) -> float | None:
    """Median dip angle of the field below the horizontal, from calibrated mag and specific-force accel.

    With a specific force (+1 g up at rest), sin δ = −(a·B)/(|a||B|): the field dips below the horizontal
    in the northern hemisphere (δ > 0). Only readings with |a| within 0.1 g of 1 g count (near rest).
    """
    b = np.asarray(calibrated_ut, dtype=float).reshape(-1, 3)
    a = np.asarray(accel_g, dtype=float).reshape(-1, 3)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    if not ok.any():
        return None
    a, b = a[ok], b[ok]
    na = np.linalg.norm(a, axis=1)
    nb = np.linalg.norm(b, axis=1)
    rest = (np.abs(na - 1.0) < 0.1) & (nb > 0.0)
    if not rest.any():
        return None
    s = -np.einsum("ij,ij->i", a[rest], b[rest]) / (na[rest] * nb[rest])
    return float(np.degrees(np.arcsin(np.clip(np.median(s), -1.0, 1.0))))


class MagCalibrator:
    """Live magnetic calibration: `add` readings from the reader thread, `step` when there is time."""

    def __init__(self, params: MagCalParams = MagCalParams(), initial: MagCalibration | None = None) -> None:
        self.params = params
        self._buffer = MagBuffer(params.buffer)
        self._initial = initial if initial is not None and initial.is_calibrated else None
        self.reset()

    # --- the live path ---------------------------------------------------------------------------------
    def add(self, mag_ut: Sequence[float] | None, accel_g: Sequence[float] | None = None,
            t_s: float | None = None) -> bool:
        """Offers one raw reading (µT, board axes) with the accel (g) of the same instant when known.

        O(1): binning and a look at one bin. Returns True when the buffer kept it. Never raises on bad
        values (NaN, None, spikes are counted in `progress.buffer`).
        """
        if isinstance(t_s, (int, float)) and math.isfinite(t_s):
            self._clock_s = float(t_s)
        else:
            self._clock_s += 1.0 / max(self.params.rate_hz, 1e-9)
        if mag_ut is None:
            return False
        return self._buffer.add(mag_ut, accel_g, self._clock_s)

    def add_sample(self, sample) -> bool:
        """`add` for a `studio.samples.Sample`."""
        return self.add(sample.mag_ut, sample.accel_g, sample.t_s)

    # --- the bounded work --------------------------------------------------------------------------------
    def step(self, force: bool = False) -> MagCalProgress:
        """Does at most one fit attempt (one model, plus the model below it for comparison); O(N).

        Without `force`, nothing is fitted until `refit_min_changes` buffer changes have happened since the
        last attempt, so calling it often is cheap.
        """
        t0 = time.perf_counter()
        self._age()
        n = len(self._buffer)
        due = force or self._buffer.changes - self._changes_at_fit >= self.params.refit_min_changes
        if due:
            self._changes_at_fit = self._buffer.changes
            if n < min(self.params.min_points(m) for m in self.params.models):
                if self._state is not MagCalState.VALID:
                    self._enter(MagCalState.COLLECTING)
                self._provisional_centre()
                self._reasons = self._collecting_reasons(n)
                self._refresh_quality()
            else:
                if self._state is MagCalState.COLLECTING:
                    self._enter(MagCalState.FITTING)
                self._attempt()
        self._last_step_ms = (time.perf_counter() - t0) * 1e3
        return self.progress

    # --- results -----------------------------------------------------------------------------------------
    @property
    def state(self) -> MagCalState:
        return self._state

    @property
    def calibration(self) -> MagCalibration | None:
        """The last accepted calibration (or the loaded one), None before any."""
        return self._cal

    @property
    def last_trial(self) -> MagFit | None:
        """The most recent finite fit, accepted or not (for display and the CLI's rejected output)."""
        return self._last_trial

    def points(self) -> np.ndarray:
        """Raw active points, N×3 µT, oldest first (for the sphere display)."""
        return self._buffer.points()

    @property
    def progress(self) -> MagCalProgress:
        q = self._quality
        cal = self._cal
        return MagCalProgress(
            state=self._state,
            model=cal.model if cal else None,
            fit_error_pct=cal.fit_error_pct if cal else None,
            aged_fit_error_pct=self._aged_fit if cal else None,
            gaps_pct=q.gaps_pct,
            variance_pct=q.variance_pct,
            wobble_pct=q.wobble_pct,
            field_ut=cal.field_ut if cal else None,
            inclination_deg=cal.inclination_deg if cal else None,
            points=len(self._buffer),
            max_points=self.params.buffer.max_points,
            reasons=tuple(self._reasons),
            region_counts=q.region_counts,
            suggested_direction=suggest_direction(q.region_counts),
            fits_tried=self._fits_tried,
            fits_accepted=self._fits_accepted,
            last_step_ms=self._last_step_ms,
            buffer=self._buffer.stats,
            **self._readiness(q),
        )

    def set_expected_field(self, value: ExpectedField | float | None) -> None:
        """Sets (or, with None, clears) the expected field; ValueError for a number outside 15–80 µT."""
        self.params = dataclasses.replace(self.params, expected_field=as_expected_field(value))

    def reset(self) -> None:
        """Back to COLLECTING with an empty buffer (a loaded calibration, if any, is kept in use)."""
        self._buffer.clear()
        self._buffer.recentre((0.0, 0.0, 0.0))
        self._cal: MagCalibration | None = self._initial
        self._aged_fit = self._initial.fit_error_pct if self._initial else math.inf
        self._state = MagCalState.COLLECTING
        if self._initial is not None:
            self._state = MagCalState.VALID
            self._buffer.recentre(self._initial.hard_iron_ut, self._initial.soft_iron_inv)
        self._reasons: list[str] = []
        self._quality: Quality = EMPTY_QUALITY
        self._last_trial: MagFit | None = None
        self._changes_at_fit = 0
        self._fits_tried = 0
        self._fits_accepted = 0
        self._last_step_ms = 0.0
        self._clock_s = 0.0
        """Sample time (s): the samples' t_s, or counted at rate_hz when they carry none."""
        self._aged_at = 0.0

    # --- internals -----------------------------------------------------------------------------------
    def _enter(self, state: MagCalState) -> None:
        """The one place the state changes."""
        if state is self._state:
            return
        if state is MagCalState.VALID and self._cal is None:
            raise AssertionError("VALID needs a calibration")
        self._state = state

    def _age(self) -> None:
        """Grows the fit error in use by exp(Δt/τ) for the sample time since the last call; expires old points."""
        dt = self._clock_s - self._aged_at
        self._aged_at = self._clock_s
        if self._cal is not None and dt > 0.0 and math.isfinite(self._aged_fit):
            self._aged_fit *= math.exp(dt / max(self.params.fit_error_aging_s, 1e-9))
        self._buffer.expire(self._clock_s - self.params.max_point_age_s)

    def _readiness(self, q: Quality) -> dict:
        """The MagCalProgress fields about "ready": the flag, what is missing, and the per-figure ✓/✗."""
        p = self.params
        cal = self._cal
        expected = p.expected_field
        figures = {"gaps_pct": q.gaps_pct, "variance_pct": q.variance_pct, "wobble_pct": q.wobble_pct,
                   "fit_error_pct": cal.fit_error_pct if cal is not None else None}
        reasons: list[str] = []
        if cal is None:
            reasons.append("There is no calibration yet: keep turning the board slowly through every orientation.")
        limit = READY_LIMITS["gaps_pct"]
        if not q.gaps_pct < limit:
            trust = p.figures_trusted_max_gaps_pct
            reasons.append(f"Gaps are {q.gaps_pct:.0f} %: turn the board to fill the red regions (ready below "
                           f"{limit:g} %" + (f"; the other figures mean little until the gaps are below {trust:g} %)."
                                             if cal is not None and q.gaps_pct > trust else ")."))
        field_error = None
        field_ok = False
        if cal is not None:
            b = cal.field_ut
            if expected is not None:
                field_error = (b - expected.field_ut) / expected.field_ut * 100.0
            if not p.ready_min_field_ut <= b <= p.ready_max_field_ut:
                reasons.append(f"The calibration's field strength is {b:.1f} µT, outside the {p.ready_min_field_ut:g}–"
                               f"{p.ready_max_field_ut:g} µT the earth's field can be: check the magnetometer's scale, "
                               "or whether a magnet moves with the board.")
            elif field_error is not None and abs(field_error) > p.expected_field_tolerance_pct:
                reasons.append(f"The calibration's field strength is {b:.1f} µT, but {expected.field_ut:.1f} µT is "
                               f"expected here ({expected.source}): {abs(field_error):.0f} % off, more than the "
                               f"{p.expected_field_tolerance_pct:g} % allowed. Keep turning the board through every "
                               "orientation; if it stays off, check the expected field and the magnetometer's scale.")
            else:
                field_ok = True
        trusted = cal is not None and field_ok and q.gaps_pct <= p.figures_trusted_max_gaps_pct
        passes = {k: bool(trusted and v is not None and math.isfinite(v) and v < READY_LIMITS[k])
                  for k, v in figures.items()}
        passes["field_ut"] = trusted
        if trusted:
            advice = {
                "fit_error_pct": ("Fit error is {v:.1f} %: the readings do not lie on one smooth shape; keep the "
                                  "board's surroundings fixed and away from metal while turning it (ready below {lim:g} %)."),
                "variance_pct": ("Variance is {v:.1f} %: the field strength changes across the sphere; keep the board "
                                 "away from steel, magnets and the laptop while turning it (ready below {lim:g} %)."),
                "wobble_pct": ("Wobble is {v:.1f} %: the corrected readings are off-centre; keep turning the board "
                               "through every orientation so the fit can settle (ready below {lim:g} %)."),
            }
            for key, text in advice.items():
                if not passes[key]:
                    reasons.append(text.format(v=figures[key], lim=READY_LIMITS[key]))
        return {"ready": cal is not None and all(passes.values()), "ready_reasons": tuple(reasons),
                "figure_passes": passes, "figures_trusted": trusted, "expected_field": expected,
                "field_error_pct": field_error}

    def _collecting_reasons(self, n: int) -> list[str]:
        need = min(self.params.min_points(m) for m in self.params.models)
        if n <= 1:
            return ["Only one distinct reading so far: turn the board slowly through every orientation."
                    if n == 1 else "No readings yet: turn the board slowly through every orientation."]
        return [f"Collected {n} of the {need} distinct readings needed for a first fit: keep turning the board."]

    def _provisional_centre(self) -> None:
        """Before any fit, bins are centred on the cloud's mean: crude, but far better than the origin."""
        if self._cal is not None:
            return
        pts = self._buffer.points()
        if len(pts) >= 2:
            self._buffer.recentre(np.median(pts, axis=0))

    def _refresh_quality(self, cal: MagCalibration | MagFit | None = None) -> None:
        cal = cal or self._cal
        pts = self._buffer.points()
        if len(pts) == 0:
            self._quality = EMPTY_QUALITY
            return
        if cal is None:
            centred = pts - np.asarray(self._buffer.centre_ut)
        else:
            centred = cal.apply_array(pts)
        self._quality = quality_of(centred)

    def _spread_reason(self, model: int, spread: tuple[float, float, float], field_ut: float) -> str | None:
        """Why the cloud is too flat for `model`, judged by its thinnest principal spread against B."""
        p = self.params
        ratio = spread[2] / field_ut if field_ut > 0.0 else 0.0
        if ratio >= p.min_spread_ratio(model):
            return None
        if ratio < p.min_spread_ratio_4:
            return (f"The board was turned about one axis only: the readings lie close to one plane ({spread[2]:.1f} µT "
                    f"across it, in a field of about {field_ut:.0f} µT). Turn the board about another axis too.")
        return (f"The readings cover too few orientations for the {model}-element model (their thinnest spread is "
                f"{ratio * 100:.0f} % of the field, it needs {p.min_spread_ratio(model) * 100:.0f} %): tumble the "
                "board through more orientations.")

    def _choose_model(self, pts: np.ndarray, quality: Quality) -> tuple[int | None, list[str]]:
        """The highest allowed model the points can support, with a reason for every step down."""
        p = self.params
        reasons: list[str] = []
        spread = principal_spread(pts)
        # Before a fit the field is unknown; a full sphere has spread B/√3 on every axis, so √3·σ_max is
        # an upper bound for B on any cloud (a flat cloud is then judged against too large a B: strict).
        b_ref = self._cal.field_ut if self._cal else math.sqrt(3.0) * spread[0]
        for model in sorted(p.models, reverse=True):
            if len(pts) < p.min_points(model):
                reasons.append(f"The {model}-element model needs {p.min_points(model)} distinct readings; there are "
                               f"{len(pts)} so far.")
                continue
            why = self._spread_reason(model, spread, b_ref)
            if why:
                if why not in reasons:
                    reasons.append(why)
                continue
            if quality.gaps_pct > p.max_gaps_pct(model):
                reasons.append(f"Gaps are {quality.gaps_pct:.0f} %: the {model}-element model needs them at most "
                               f"{p.max_gaps_pct(model):.0f} %. Turn the board to fill the red regions of the "
                               "coverage map.")
                continue
            return model, reasons
        return None, reasons

    def _fit(self, pts: np.ndarray, model: int) -> tuple[MagFit | MagFitRejection, np.ndarray]:
        self._fits_tried += 1
        return fit_robust(pts, model, self.params.solver)

    def _attempt(self) -> None:
        p = self.params
        slots, pts, acc = self._buffer.snapshot()
        self._refresh_quality()
        model, reasons = self._choose_model(pts, self._quality)
        if model is None:
            self._reasons = reasons or ["No calibration model is allowed by the settings."]
            if self._cal is None:
                self._provisional_centre()
            return
        trial, inliers = self._fit(pts, model)
        lower_models = [m for m in p.models if m < model and len(pts) >= p.min_points(m)]
        current_model = self._cal.model if self._cal else 0
        if lower_models and (model > current_model or isinstance(trial, MagFitRejection)):
            lower = current_model if current_model in lower_models else max(lower_models)
            low_fit, low_inliers = self._fit(pts, lower)
            if isinstance(trial, MagFitRejection):
                reasons.append(_failed(trial))
                trial, inliers = low_fit, low_inliers
            elif isinstance(low_fit, MagFit):
                gain = 1.0 - trial.fit_error_pct / max(low_fit.fit_error_pct, 1e-12)
                if gain * 100.0 < p.min_improvement_pct:
                    hi, lo = trial.fit_error_pct, low_fit.fit_error_pct
                    digits = 1 if round(hi, 1) != round(lo, 1) else 2
                    reasons.append(f"The {model}-element fit is not clearly better than the {lower}-element one "
                                   f"(fit error {hi:.{digits}f} % against {lo:.{digits}f} %), "
                                   f"so the simpler {lower}-element model is used.")
                    trial, inliers = low_fit, low_inliers
        if isinstance(trial, MagFitRejection):
            self._reasons = reasons + [_failed(trial)]
            if self._cal is None:
                self._provisional_centre()
            return
        why = self._spread_reason(trial.model, principal_spread(pts[inliers]), trial.field_ut)
        if why:
            # an arc or a plane fits a smaller sphere exactly: judged again against the B it produced
            self._reasons = reasons + [why] if why not in reasons else reasons
            return
        self._last_trial = trial
        if self._cal is None:
            # a provisional centre from the trial makes the bins (and the coverage map) meaningful early
            self._buffer.recentre(trial.hard_iron_ut, trial.soft_iron_inv)
        cal_pts = trial.apply_array(pts[inliers])
        quality = quality_of(cal_pts)
        verdict = self._judge(trial, quality)
        if verdict:
            self._reasons = reasons + verdict
            return
        incl = inclination_deg(cal_pts, acc[inliers])
        self._cal = MagCalibration(
            model=trial.model, hard_iron_ut=trial.hard_iron_ut, soft_iron_inv=trial.soft_iron_inv,
            field_ut=trial.field_ut, fit_error_pct=trial.fit_error_pct, gaps_pct=quality.gaps_pct,
            variance_pct=quality.variance_pct, wobble_pct=quality.wobble_pct, inclination_deg=incl,
            points_used=trial.points_used, created_utc=_utc_now())
        self._aged_fit = trial.fit_error_pct
        self._fits_accepted += 1
        self._enter(MagCalState.VALID)
        # Outliers stay in the buffer (each fit leaves them out): a changed environment first looks like a
        # few outliers and must be able to grow into the majority, or the calibrator could never follow it.
        self._changes_at_fit = self._buffer.changes
        self._buffer.recentre(trial.hard_iron_ut, trial.soft_iron_inv)
        self._refresh_quality()
        self._reasons = reasons

    def _judge(self, trial: MagFit, quality: Quality) -> list[str]:
        """NXP V7 acceptance: an empty list means accept, else the reasons it was rejected."""
        p = self.params
        out: list[str] = []
        if not (p.min_field_ut <= trial.field_ut <= p.max_field_ut):
            out.append(f"A new fit found a field of {trial.field_ut:.1f} µT, outside the {p.min_field_ut:.0f}–"
                       f"{p.max_field_ut:.0f} µT a calibration may have: check the magnetometer's scale, or whether "
                       "a magnet moves relative to the sensor.")
        if trial.fit_error_pct > p.max_fit_error_pct:
            out.append(f"A new fit has a fit error of {trial.fit_error_pct:.1f} %, above the {p.max_fit_error_pct:.0f} % "
                       f"allowed: the field strength varies by {quality.variance_pct:.0f} % across the sphere. Move away "
                       "from steel, magnets or the laptop, and keep the board's surroundings fixed while turning it.")
        if out or self._cal is None:
            return out
        cur = self._cal
        if trial.fit_error_pct <= self._aged_fit:
            return []
        if trial.model > cur.model and trial.fit_error_pct <= p.higher_model_fit_pct:
            return []
        # A rejected trial is above the aged fit error, which is never below the one of the calibration in
        # use: comparing with the latter (the number the page shows) is always true, and needs no "aged".
        digits = 1 if round(trial.fit_error_pct, 1) != round(cur.fit_error_pct, 1) else 2
        return [f"A new fit (fit error {trial.fit_error_pct:.{digits}f} %) is not better than the calibration in use "
                f"({cur.fit_error_pct:.{digits}f} %)."]


def _failed(rejection: MagFitRejection) -> str:
    """A solver's rejection as one sentence: "The 10-element fit failed: <why>."."""
    why = "; ".join(r.rstrip(".") for r in rejection.reasons) or "no reason given"
    return f"The {rejection.model}-element fit failed: {why}."
