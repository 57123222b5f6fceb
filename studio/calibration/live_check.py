"""The live validity check: once a second, does the magnetic calibration in use still fit the readings?

A calibration is stored per board and loaded whenever that board connects, so it can be applied where
it does not belong: a new enclosure, another desk, another board with the same id. The check
(`studio.calibration.check.check_calibration`) compares the field after calibration, the dip angle and
the residual fit with the calibration's own, on the newest raw readings. Its verdict goes into the
snapshot for the page, which warns and offers two choices: recalibrate, or use it anyway. "Use it
anyway" holds for that calibration only: a new or reloaded one is checked afresh.

It runs on the reader thread at most every `every_s`, on at most `points` readings (about 1 ms for 800).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.calibration.check import DEFAULT_CHECK_PARAMS, CalibrationCheck, CheckParams, check_calibration
from studio.calibration.magnetic import MagCalibration


@dataclass(frozen=True, slots=True)
class LiveCheckParams:
    """How often and on how much the calibration in use is checked."""

    every_s: float = 1.0
    """Seconds between checks (host time, default 1). Lower reacts sooner and costs more."""
    points: int = 300
    """Newest raw readings each check uses (default 300: 3 s at 100 Hz). More smooths a noisy verdict but
    reacts later to a change."""
    check: CheckParams = DEFAULT_CHECK_PARAMS
    """The limits of the verdict (studio.calibration.check)."""


@dataclass(frozen=True, slots=True)
class MagCheckView:
    """The live verdict on the calibration in use, for the snapshot."""

    check: CalibrationCheck
    ignored: bool
    """The user chose "use it anyway" for this calibration: the page shows the figures without the alarm."""
    calibration_made_utc: str | None
    """When the calibration checked was made, to name it in the page and in recordings."""

    @property
    def warn(self) -> bool:
        """True when the page must show the prominent warning."""
        return not self.check.fits and not self.ignored

    def to_json(self) -> dict:
        return {**self.check.to_json(), "ignored": self.ignored, "calibration_made_utc": self.calibration_made_utc}


def _identity(cal: MagCalibration) -> tuple:
    return (tuple(cal.hard_iron_ut), cal.field_ut, cal.model, cal.created_utc)


class LiveCheck:
    """Owned by the reader thread (the pipeline): `maybe_run` per sample, `view` for the snapshot."""

    def __init__(self, params: LiveCheckParams = LiveCheckParams()) -> None:
        self.params = params
        self._last_s: float | None = None
        self._checked: tuple | None = None
        self._ignored: tuple | None = None
        self._view: MagCheckView | None = None

    @property
    def view(self) -> MagCheckView | None:
        return self._view

    def due(self, now_s: float) -> bool:
        return self._last_s is None or now_s - self._last_s >= self.params.every_s

    def run(self, cal: MagCalibration | None, mag_raw_ut: np.ndarray, accel_raw_g: np.ndarray | None,
            now_s: float) -> MagCheckView | None:
        """Checks `cal` on the given newest raw readings (N×3, NaN rows allowed); None without a calibration
        or before there are the check's `min_points` usable readings (no verdict yet)."""
        self._last_s = now_s
        if cal is None or not cal.is_calibrated:
            self._view = self._checked = None
            return None
        identity = _identity(cal)
        n = self.params.points
        check = check_calibration(cal, mag_raw_ut[-n:], None if accel_raw_g is None else accel_raw_g[-n:],
                                  self.params.check)
        self._checked = identity
        if check.points_used < self.params.check.min_points:
            # too few readings is no verdict: just after a connect the page must not call a calibration
            # that fits "not fitting this board" for a second
            self._view = None
            return None
        self._view = MagCheckView(check, self._ignored == identity, cal.created_utc)
        return self._view

    def use_anyway(self) -> None:
        """The user keeps the calibration in use despite the warning (until another one comes into use)."""
        if self._checked is None:
            raise ValueError("no calibration is in use")
        self._ignored = self._checked
        if self._view is not None:
            self._view = MagCheckView(self._view.check, True, self._view.calibration_made_utc)

    def reset(self) -> None:
        """Forgets the verdict (a new board or a restarted calibration)."""
        self._last_s = None
        self._view = self._checked = None
