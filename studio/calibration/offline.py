"""Offline magnetic calibration of a file's samples (`studio magcal`'s work): the live calibrator run over
them, its result worded for a file, checking a calibration on them, and saving one to a board's history.

The calibrator words its reasons for a live session ("the calibration in use"); offline there is none in
use, so `offline_reason` rewords them.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from studio.calibration import formats
from studio.calibration.check import SWEEP_CHECK_PARAMS, CalibrationCheck, check_calibration
from studio.calibration.history import HardIronChange
from studio.calibration.magcal import MagCalibrator, MagCalParams, inclination_deg
from studio.calibration.magnetic import MODELS, MagCalibration
from studio.calibration.quality import quality_of
from studio.errors import StudioError

FIT_CALLS = 400
"""About how many refits an offline run does, whatever the file length (live runs refit every N samples)."""


def calibrate_samples(samples, model: str = "auto", params: MagCalParams | None = None) -> MagCalibrator:
    """Runs the live calibrator over a list of `Sample`s; returns it after a final forced refit."""
    base = params or MagCalParams()
    if model != "auto":
        base = MagCalParams(**{**{f: getattr(base, f) for f in base.__dataclass_fields__}, "models": (int(model),)})
    cal = MagCalibrator(base)
    with_mag = [s for s in samples if s.mag_ut is not None]
    every = max(20, len(with_mag) // FIT_CALLS)
    for i, s in enumerate(with_mag):
        cal.add_sample(s)
        if i % every == every - 1:
            cal.step()
    cal.step(force=True)
    return cal


def file_calibration(cal: MagCalibrator, samples) -> MagCalibration | None:
    """The calibrator's accepted calibration, with the dip angle of the whole file (None when none accepted).

    The calibrator's own inclination comes from its buffer, which keeps directions rather than time: on a
    fast sweep that favours the moments of fastest motion, when the accelerometer is furthest from gravity
    (20° off on BROAD's fast trial). Offline every reading is at hand, so the dip is the median over the
    readings near rest with the final calibration: the same estimate `magcal --check` makes
    (`magcal.inclination_deg`), so a calibration checked on its own file agrees with itself.
    """
    c = cal.calibration
    if c is None:
        return None
    mag, accel = _mag_and_accel(samples)
    if not np.any(np.all(np.isfinite(accel), axis=1)):
        return c
    with np.errstate(all="ignore"):
        incl = inclination_deg(c.apply_array(mag), accel)
    return dataclasses.replace(c, inclination_deg=incl if incl is not None else c.inclination_deg)


def _mag_and_accel(samples) -> tuple[np.ndarray, np.ndarray]:
    """(N×3 magnetometer readings, N×3 accelerometer beside them, NaN rows where there is none)."""
    mag = np.array([s.mag_ut for s in samples if s.mag_ut is not None], dtype=float).reshape(-1, 3)
    nan3 = (math.nan, math.nan, math.nan)
    accel = np.array([s.accel_g if s.accel_g is not None else nan3 for s in samples if s.mag_ut is not None],
                     dtype=float).reshape(-1, 3)
    return mag, accel


def result_json(cal: MagCalibrator, model: str = "auto", calibration: MagCalibration | None = None) -> dict:
    """The `studio magcal --json` object for a calibrator's state (reasons worded for an offline run);
    `calibration` stands for the accepted one when given (`file_calibration`)."""
    accepted = cal.calibration is not None
    progress = cal.progress
    if accepted:
        c = calibration if calibration is not None else cal.calibration
    else:
        trial = cal.last_trial
        if trial is not None:
            q = quality_of(trial.apply_array(cal.points()))
            c = MagCalibration(trial.model, trial.hard_iron_ut, trial.soft_iron_inv, trial.field_ut,
                               trial.fit_error_pct, q.gaps_pct, q.variance_pct, q.wobble_pct, None,
                               trial.points_used)
        else:
            c = MagCalibration(model=int(model) if model != "auto" else MODELS[0], gaps_pct=progress.gaps_pct,
                               variance_pct=progress.variance_pct, wobble_pct=progress.wobble_pct,
                               points_used=progress.points)
    return formats.result_object(c, accepted, [offline_reason(r) for r in progress.reasons],
                                 ready_reasons(cal))


def ready_reasons(cal: MagCalibrator) -> list[str]:
    """What the page's ready rule still misses for the calibrator's result (empty: ready), worded for a file.

    The rule is the calibrator's own (`MagCalProgress.ready`/`ready_reasons`, the function the page's cue
    uses), so a file and a live session are judged alike: the first seconds of a sweep are not ready.
    """
    progress = cal.progress
    if progress.ready:
        return []
    return [offline_reason(r) for r in progress.ready_reasons] or ["The calibration is not ready."]


_OFFLINE_WORDING = (
    # the calibrator's live wording (current and earlier) → what it means at the end of a file
    (re.compile(r"^(?:A|the) new (\d+-element )?fit \((.*?)\) is not better than the (\d+-element )?calibration in use "
                r"\((.*?)\)(?:: keeping it)?\.?$", re.IGNORECASE),
     r"A later \1refit (\2) was not better than the \3fit accepted earlier in this file (\4), so that fit is the "
     r"result."),
    (re.compile(r"\bthe (\d+-element )?calibration in use\b", re.IGNORECASE), r"the \1fit accepted earlier in this file"),
    (re.compile(r"\bcalibration in use\b", re.IGNORECASE), "fit accepted earlier in this file"),
    (re.compile(r":\s*keeping it\.?$", re.IGNORECASE), ", so that fit is the result."),
    (re.compile(r"turn the board to fill the red regions", re.IGNORECASE),
     "the readings leave that much of the sphere empty; record the board turned through more orientations"),
)


def offline_reason(reason: str) -> str:
    """A calibrator reason worded for a live session, reworded for an offline run (nothing is "in use")."""
    text = str(reason)
    for pattern, repl in _OFFLINE_WORDING:
        text = pattern.sub(repl, text)
    return text


def check_on_samples(calibration: MagCalibration, samples) -> tuple[CalibrationCheck, bool]:
    """(the check of `calibration` on the samples' magnetometer readings, whether there were accelerometer
    readings beside them to compare the inclination with)."""
    mag, accel = _mag_and_accel(samples)
    has_accel = bool(np.any(np.all(np.isfinite(accel), axis=1)))
    return check_calibration(calibration, mag, accel if has_accel else None, SWEEP_CHECK_PARAMS), has_accel


def load_calibration(path: str) -> formats.LoadedCalibration:
    """The calibration in a `studio magcal --json` result or a board's stored file; `StudioError` if none."""
    try:
        return formats.load_calibration_file(path)
    except ValueError as exc:
        raise StudioError(exc) from exc


@dataclass(frozen=True, slots=True)
class SaveOutcome:
    """Where a calibration was saved and how it compares with the board's one before."""

    path: Path
    """The board's file in the store."""
    count: int
    """Calibrations in the board's history, this one included."""
    change: HardIronChange | None
    """How far V moved since the one before (None for the first)."""
    already: bool = False
    """It was the board's current calibration already (the same numbers): nothing new was recorded."""


def save_calibration(key: str, calibration: MagCalibration) -> SaveOutcome:
    """Appends `calibration` to board `key`'s history in the store; `StudioError` when it cannot be written."""
    from studio.calibration import history, store

    before, _ = history.board_calibrations(key)
    if before and store.same_magnetic(before[-1].calibration, calibration):
        return SaveOutcome(store.board_file(key), len(before), history.previous_change(before), already=True)
    try:
        path = store.save_magnetic(key, calibration)
    except OSError as exc:
        where = getattr(exc, "filename", None) or store.default_store_dir()
        raise StudioError(f"could not save the calibration of board {key}: {where}: {exc.strerror or exc}") from exc
    saved, _ = history.board_calibrations(key)
    return SaveOutcome(path, len(saved), history.previous_change(saved))
