"""The one magnetic state every place on the page shows: calibrated, calibrating, uncalibrated, disturbed or not used, held against flicker.

`magnetic_state` words the selected algorithm's view of the magnetometer from a snapshot's parts;
`MagneticHold` (owned by the pipeline's reader, updated under its lock whenever a snapshot is taken)
holds "disturbed" against flicker in sample time: it is shown only once the estimator has ignored
the field for `ENTER_S` and cleared only after `LEAVE_S` of a field it accepts again. Only the sample
time between two looks less than `GAP_S` apart counts: when samples are shed under load, or a burst of
them is fused between two snapshots, the hold has not seen that time, so a gap neither shows a
disturbance nor ends one. The snapshot
carries the result (`StudioSnapshot.magnetic`), so the readout, the demo and the Mag cal banner say
the same words with the same dip. Dips are in degrees below the horizon, positive down (the sign
of VQF's and kalman9's `MagStatus.dip_deg` and of the calibration's inclination).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping

HEADING_WITHOUT_MAG = ("altitude", "tilt", "gyro", "kalman6", "vqf6d", "fusion6d")
"""Algorithms whose heading never uses the magnetometer (docs/fusion.md): no calibration makes it right."""

ENTER_S = 1.0
"""Sample time the estimator must have ignored the field before "disturbed" is shown, s (default 1)."""
LEAVE_S = 2.0
"""Sample time of an accepted field again before "disturbed" clears, s (default 2)."""
GAP_S = 0.4
"""Sample time between two looks from which on the hold counts none of it, s (default 0.4: the readout
looks 10 times a second, a loaded page 2-3 times)."""
_TIME_SLACK_S = 1e-9
"""Rounding of the summed steps (ten 0.1 s steps are 0.999… s)."""


@dataclass(frozen=True, slots=True)
class MagneticState:
    """Whether the heading can be trusted, in plain words.

    state: "calibrated", "calibrating" (a live fit in use, growing), "uncalibrated", "disturbed" or
    "not used"; short: a few words that fit one
    line after the state; reason: the whole story (the line's tooltip); dip_deg: the field's dip now,
    degrees below the horizon, positive down (NaN: unknown); field_ut: |B| now as the estimator saw it.
    """

    state: str
    reason: str = ""
    short: str = ""
    dip_deg: float = math.nan
    field_ut: float = math.nan


def magnetic_state(algorithm: str, orientation: Any, calibration: Any, mag_check: Any) -> MagneticState:
    """The magnetometer's part in the heading of `algorithm` now, without the hold (an `Orientation` or
    None, the snapshot's `CalibrationView` and `MagCheckView`)."""
    ms = orientation.mag_status if orientation is not None else None
    dip = ms.dip_deg if ms is not None else math.nan
    field = ms.field_ut if ms is not None else math.nan
    if algorithm in HEADING_WITHOUT_MAG:
        return MagneticState("not used", f"{algorithm} keeps its heading without the magnetometer",
                             f"{algorithm} does not use it")
    mag = calibration.magnetic
    fitted = mag is not None and mag.is_calibrated
    if ms is not None and ms.disturbed:
        # an uncalibrated magnetometer is the likeliest cause of a disturbance: say so first
        unfitted = "" if fitted else "no magnetic calibration in use; "
        since = f"since t = {ms.since_s:.1f} s: " if ms.since_s is not None else ""
        return MagneticState("disturbed", unfitted + since + (ms.reason or "the heading runs on the gyro alone"),
                             "heading on the gyro alone", dip, field)
    if calibration.running:
        # the live fit is in use while it grows: neither "uncalibrated" (beside a green "Ready") nor done
        p = calibration.progress
        pct = p.coverage_pct
        if p.ready:
            return MagneticState("calibrating", f"the live fit is ready ({pct:.0f} % of directions covered): "
                                 "accept it in Mag cal to keep it", "ready: accept it in Mag cal", dip, field)
        return MagneticState("calibrating", f"calibration in progress ({pct:.0f} % of directions covered)",
                             f"{pct:.0f} % covered", dip, field)
    if not fitted:
        return MagneticState("uncalibrated", "no magnetic calibration in use, so the heading may be off",
                             "calibrate it in Mag cal", dip, field)
    if mag_check is not None and mag_check.warn:
        why = "; ".join(mag_check.check.reasons) or "the readings do not fit it"
        return MagneticState("uncalibrated", f"the calibration in use does not fit this board: {why}",
                             "the calibration does not fit", dip, field)
    fit = f"{mag.model}-element fit" if mag.model else ""
    return MagneticState("calibrated", fit, fit, dip, field)


class MagneticHold:
    """Holds the shown state against flicker (see the module docstring); one per reader, used under its lock."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._algorithm: str | None = None
        self._last_t_s = -math.inf
        self._off_s: float | None = None  # sample time seen since the estimator began ignoring the field
        self._on_s: float | None = None  # sample time seen since it accepted the field again
        self._shown: MagneticState | None = None  # the disturbed state being shown, None: not disturbed

    def update(self, algorithm: str, orientations: Mapping[str, Any], calibration: Any,
               mag_check: Any) -> MagneticState | None:
        """The state to show now; None before `algorithm` has a pose (nothing to hold: the page words it
        from the calibration alone). A new algorithm, or sample time going back (a seek), starts afresh."""
        o = orientations.get(algorithm)
        if o is None:
            self.reset()
            return None
        now = magnetic_state(algorithm, o, calibration, mag_check)
        t_s = o.t_s
        if t_s is None or not math.isfinite(t_s) or now.state == "not used":
            self.reset()
            return now
        if algorithm != self._algorithm or t_s < self._last_t_s:
            self.reset()
            self._algorithm = algorithm
        step_s = t_s - self._last_t_s
        seen_s = step_s if step_s < GAP_S else 0.0  # a gap: what happened in it is unknown
        self._last_t_s = t_s
        if now.state == "disturbed":
            self._on_s = None
            self._off_s = 0.0 if self._off_s is None else self._off_s + seen_s
            if self._shown is not None or self._off_s >= ENTER_S - _TIME_SLACK_S:
                self._shown = now
                return now
            return self._calm(calibration, mag_check, o)
        self._off_s = None
        if self._shown is None:
            return now
        self._on_s = 0.0 if self._on_s is None else self._on_s + seen_s
        if self._on_s >= LEAVE_S - _TIME_SLACK_S:
            self._shown = None
            return now
        return replace(self._shown, dip_deg=now.dip_deg, field_ut=now.field_ut)

    @staticmethod
    def _calm(calibration: Any, mag_check: Any, orientation: Any) -> MagneticState:
        """What the state would be without the disturbance not yet held long enough to show."""
        ms = orientation.mag_status
        calm = replace(orientation, mag_status=replace(ms, disturbed=False))
        return magnetic_state("", calm, calibration, mag_check)
