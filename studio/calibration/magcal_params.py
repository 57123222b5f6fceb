"""The live magnetic calibrator's settings (`MagCalParams`), its states and the progress it reports.

The calibrator itself, its state machine and what "ready" means are described in `magcal.py`; these
are the values it takes and gives, kept apart so that the page, the session and the CLI can name them
without the fitting code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Mapping

from studio.calibration.buffer import BufferParams, BufferStats
from studio.calibration.earthfield import ExpectedField, as_expected_field
from studio.calibration.magnetic import MODELS, SolverParams
from studio.calibration.quality import READY_LIMITS, REGION_CENTRES

FIGURES = (*READY_LIMITS, "field_ut")
"""The keys of `MagCalProgress.figure_passes`."""


class MagCalState(str, Enum):
    COLLECTING = "collecting"
    FITTING = "fitting"
    VALID = "valid"


@dataclass(frozen=True, slots=True)
class MagCalParams:
    """Everything the calibrator decides by. Defaults follow NXP V7 where NXP has a value.

    min_points_4/7/10: active points before each model is tried (counts; NXP V7 110/220/330). Lower ones give
        a first calibration sooner and noisier; higher ones delay each model until the cloud is denser.
    min_spread_ratio_4/7/10: the thinnest principal spread (std-dev) of the raw cloud over B (default 0.1,
        0.2, 0.25; a full sphere gives 0.58, a hemisphere 0.29, a 60° cap 0.14, turning about one axis ≈
        noise/B). Checked before the fit and again against the B the trial found, since an arc also fits a
        smaller sphere exactly. Raising them demands more varied rotation; lowering them lets planar data
        through to fits that cannot locate V along the plane's normal.
    max_gaps_pct_7/10: MotionCal gap figure above which the model is not tried (%, default 80, 50). The
        10-element model on a small patch of the sphere fits noise: lowering these protects accuracy at the
        cost of a longer tumble.
    min_field_ut, max_field_ut: accepted range of the fitted B (µT, NXP V7 10 and 90). The earth field is
        25–65 µT; a B outside the range means a scale error or a magnet moving with the board.
    max_fit_error_pct: no fit above this is accepted (%, NXP V7 15).
    higher_model_fit_pct: a higher-order trial replaces the model in use when its fit error is at most this
        (%, NXP V7 3.5), even if it is above the aged fit error in use.
    min_improvement_pct: a higher model must lower the fit error on the same points by at least this share
        of the lower model's (%, default 10). Raise it to prefer the simpler model more strongly.
    fit_error_aging_s: e-folding time of the fit error in use (s of sample time, default 60). Shorter lets
        newer data replace a calibration sooner; longer protects a good calibration from noisier refits.
    refit_min_changes: buffer changes (stored/merged/retired points) needed before `step` fits again
        (count, default 20). Lower refits more often for the same information.
    max_point_age_s: points not refreshed for this long are retired (s of sample time, default 300). This is
        how a changed environment (a new case, a magnet moved) takes over the buffer; shorter follows changes
        sooner, but a board left still loses its coverage sooner (the calibration in use stays).
    rate_hz: assumed sample rate when samples carry no time, for aging (Hz, default 100).
    models: the models allowed (default all three); `(10,)` forces one model, as `--model 10` does.
    expected_field: the earth's field where the board is (an `ExpectedField`, or a number of µT, 15–80;
        default None: not known). Only "ready" uses it: a calibration whose B is off by more than
        `expected_field_tolerance_pct` is not ready. From a location: `earthfield.expected_field(lat, lon)`.
    expected_field_tolerance_pct: how far B may be from the expected field and still be ready (%, default
        10). Soft iron scales B by det(W)^⅓ (a few % on most boards), and the WMM leaves out local
        anomalies (a few % indoors, near steel). Lower it to demand a closer match; raise it for a board
        whose soft iron changes the scale a lot.
    ready_min_field_ut, ready_max_field_ut: the B a ready calibration may have (µT, default 15 and 80, wider
        than the earth's 22–67 µT). Narrower than the acceptance range above: a calibration outside it
        stays in use but is never called ready.
    figures_trusted_max_gaps_pct: above this gap figure no figure passes (%, default 50): on less than half
        of the sphere a fit can have a small fit error, variance and wobble and still a B and V far off.
        Lower it to withhold the ✓ longer.
    """

    buffer: BufferParams = field(default_factory=BufferParams)
    solver: SolverParams = field(default_factory=SolverParams)
    min_points_4: int = 110
    min_points_7: int = 220
    min_points_10: int = 330
    min_spread_ratio_4: float = 0.1
    min_spread_ratio_7: float = 0.2
    min_spread_ratio_10: float = 0.25
    max_gaps_pct_7: float = 80.0
    max_gaps_pct_10: float = 50.0
    min_field_ut: float = 10.0
    max_field_ut: float = 90.0
    max_fit_error_pct: float = 15.0
    higher_model_fit_pct: float = 3.5
    min_improvement_pct: float = 10.0
    fit_error_aging_s: float = 60.0
    refit_min_changes: int = 20
    max_point_age_s: float = 300.0
    rate_hz: float = 100.0
    models: tuple[int, ...] = MODELS
    expected_field: ExpectedField | float | None = None
    expected_field_tolerance_pct: float = 10.0
    ready_min_field_ut: float = 15.0
    ready_max_field_ut: float = 80.0
    figures_trusted_max_gaps_pct: float = 50.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "expected_field", as_expected_field(self.expected_field))
        if not (math.isfinite(self.expected_field_tolerance_pct) and self.expected_field_tolerance_pct > 0.0):
            raise ValueError("the expected-field tolerance must be a positive number of %")

    def min_points(self, model: int) -> int:
        return {4: self.min_points_4, 7: self.min_points_7, 10: self.min_points_10}[model]

    def min_spread_ratio(self, model: int) -> float:
        return {4: self.min_spread_ratio_4, 7: self.min_spread_ratio_7, 10: self.min_spread_ratio_10}[model]

    def max_gaps_pct(self, model: int) -> float:
        return {4: 100.0, 7: self.max_gaps_pct_7, 10: self.max_gaps_pct_10}[model]


@dataclass(frozen=True, slots=True)
class MagCalProgress:
    """What the page shows while calibrating: state, figures, coverage and plain-language reasons."""

    state: MagCalState
    model: int | None
    """Model of the calibration in use (None before the first)."""
    fit_error_pct: float | None
    aged_fit_error_pct: float | None
    gaps_pct: float
    variance_pct: float
    wobble_pct: float
    field_ut: float | None
    inclination_deg: float | None
    points: int
    max_points: int
    reasons: tuple[str, ...]
    """Why the last fit was rejected or a lower model chosen, and what to do about it."""
    region_counts: tuple[int, ...]
    """Calibrated points per MotionCal region (100), under the calibration in use (or the provisional one)."""
    suggested_direction: tuple[float, float, float] | None
    """Unit vector (board axes): turn the board so the field points here next. None: every region is filled."""
    fits_tried: int
    fits_accepted: int
    last_step_ms: float
    buffer: BufferStats
    region_centres: tuple[tuple[float, float, float], ...] = REGION_CENTRES
    ready: bool = False
    """True when the calibration in use can be accepted: every MotionCal figure passes and B is plausible."""
    ready_reasons: tuple[str, ...] = ()
    """What is still missing before `ready`, in plain sentences (empty when ready)."""
    figure_passes: Mapping[str, bool] = field(default_factory=lambda: dict.fromkeys(FIGURES, False))
    """✓ (True) or ✗ per figure: the READY_LIMITS keys (gaps_pct, variance_pct, wobble_pct, fit_error_pct) and
    field_ut (B plausible). All False while `figures_trusted` is False."""
    figures_trusted: bool = False
    """False while the figures say little: no calibration in use, B implausible, or gaps above
    `figures_trusted_max_gaps_pct`. The page may then show the figures without ✓/✗."""
    expected_field: ExpectedField | None = None
    """The expected field the calibrator judges B by (None: not given)."""
    field_error_pct: float | None = None
    """(B − expected) / expected × 100 for the calibration in use (None without either)."""

    @property
    def region_filled(self) -> tuple[bool, ...]:
        return tuple(c > 0 for c in self.region_counts)

    @property
    def coverage_pct(self) -> float:
        """100 − gaps: the number the coverage bar shows."""
        return max(0.0, 100.0 - self.gaps_pct)
