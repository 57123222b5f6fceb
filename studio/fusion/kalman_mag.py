"""The 9-DOF Kalman filter's magnetic judgement: whether the field is the one learned, and if not, why and since when.

The field's magnitude |B| and dip in the global frame are compared to a tracked reference (this is the
inclination tracking); outside `mag_norm_tol` / `mag_dip_tol_deg` the heading update is skipped and the
heading coasts on the gyro. A new field that stays steady for `mag_new_field_s` of rotation (above
`mag_new_field_min_dps`) becomes the reference (recovery); after `mag_max_coast_s` the heading is
corrected again with inflated noise even if the field never settled. `MagneticGate.status` gives the
outcome as one `MagStatus`. Dips are in radians, positive below the horizon (ENU: −asin(h_up/|B|)).
"""

from __future__ import annotations

import math
from typing import Callable

from studio.estimator_state import MagStatus
from studio.fusion.kalman_params import KalmanParams

_RAD = math.pi / 180.0
_DEG = 180.0 / math.pi

GATE_FIGURES = ("held", "since_s", "norm_ut", "dip_rad", "field_ut", "ref_dip_rad", "candidate_s", "turn_rate_dps")
"""What `MagneticGate.figures` gives after a period, in this order (the batch paths' per-close record)."""


class MagneticGate:
    """The learned field and the disturbance state of one filter; `judge` runs once per fusion period."""

    def __init__(self, params: KalmanParams) -> None:
        self.p = params
        self.reset()

    def reset(self) -> None:
        self.field_ut = 0.0  # the learned reference: |B| (µT) and dip (rad)
        self.dip_rad = 0.0
        self.rejected = False
        self.disturbed_s = 0.0  # how long the field has been off the reference
        self.since_s: float | None = None  # sample time the current disturbance began
        self.seen: tuple[float, float] = (math.nan, math.nan)  # the last period's |B| (µT) and dip (rad)
        self.rejected_at = (math.nan, math.nan)
        self.cand: tuple[float, float] | None = None
        self.cand_s = 0.0
        self.fitted_s = 0.0  # how long the field has fitted the reference since it was learnt

    def learn(self, field_ut: float, dip_rad: float) -> None:
        """Takes this field as the reference and forgets any disturbance (start-up, a lock to the eCompass)."""
        self.field_ut, self.dip_rad = field_ut, dip_rad
        self.cand, self.cand_s, self.disturbed_s = None, 0.0, 0.0
        self.fitted_s = 0.0
        self.rejected, self.since_s = False, None

    def judge(self, norm: float, dip: float, T: float, t_s: float, turn_rate_dps: Callable[[], float],
              agrees: bool = True) -> bool | None:
        """Judges this period's field (|B| µT, dip rad) over a period of T s closing at t_s: None when the
        heading must not be corrected (disturbed), else whether the correction is forced (long coast).
        agrees: whether its heading agrees with the filter's (`heading_agrees`); a field that does not
        is off the reference whatever its |B| and dip."""
        p = self.p
        self.seen = (norm, dip)
        ok = (abs(norm - self.field_ut) < p.mag_norm_tol * self.field_ut
              and abs(dip - self.dip_rad) < p.mag_dip_tol_deg * _RAD and agrees)
        forced = False
        if ok:
            self.fitted_s += T
            self.disturbed_s = 0.0
            self.cand = None
            a = min(1.0, T / p.mag_ref_tau_s)
            self.field_ut += a * (norm - self.field_ut)
            self.dip_rad += a * (dip - self.dip_rad)
        else:
            self.disturbed_s += T
            c = self.cand
            if c is not None and abs(norm - c[0]) < p.mag_norm_tol * c[0] and abs(dip - c[1]) < p.mag_dip_tol_deg * _RAD:
                # only a field that stays the same while the board turns is a new homogeneous field; one
                # that stays the same while the board is still may be a magnet resting beside it (VQF)
                if turn_rate_dps() >= p.mag_new_field_min_dps:
                    self.cand_s += T
                a = min(1.0, T / 2.0)
                self.cand = (c[0] + a * (norm - c[0]), c[1] + a * (dip - c[1]))
            else:
                self.cand = (norm, dip)
                self.cand_s = 0.0
            # a reference learnt from one reading at the start (or a lock) that has not fitted for
            # mag_first_field_s yet may itself be the disturbed one: a steady field replaces it sooner
            new_s = p.mag_new_field_s if self.fitted_s >= p.mag_first_field_s else p.mag_first_field_s
            if self.cand_s >= new_s:
                # a new field that stayed steady: adopt it as the reference and correct again
                self.field_ut, self.dip_rad = self.cand
                self.cand = None
                self.disturbed_s = 0.0
                ok = True
            elif self.disturbed_s >= p.mag_max_coast_s:
                forced = True
        self.rejected = not (ok or forced)
        if not self.rejected:
            self.since_s = None
            return forced
        if self.since_s is None:
            self.since_s = t_s - self.disturbed_s  # the start of the first period it was off
        self.rejected_at = (norm, dip)  # the reason is worded only when someone reads the state
        return None

    def figures(self, turn_rate_dps: float) -> tuple[float, ...]:
        """The state after a period as `GATE_FIGURES`: 1.0 when the heading is held (else 0.0), since when
        (NaN when not held), the last rejected |B| and dip, the learned ones, the time a candidate field has
        held (NaN: none) and the turn rate; `disturbance_reason` words them."""
        held = bool(self.rejected)
        return (float(held), self.since_s if held else math.nan, *self.rejected_at, self.field_ut, self.dip_rad,
                self.cand_s if self.cand is not None else math.nan, turn_rate_dps)

    def reason(self, turn_rate_dps: float) -> str:
        """Why the magnetometer is not used for the heading now, in plain words (|B| and dip against the learned field)."""
        norm, dip = self.rejected_at
        return disturbance_reason(self.p, norm, dip, self.field_ut, self.dip_rad,
                                  None if self.cand is None else self.cand_s, turn_rate_dps)

    def status(self, turn_rate_dps: float) -> MagStatus:
        """The outcome of the last period's judgement, with the figures and (when disturbed) the reason."""
        norm, dip = self.seen
        return MagStatus(disturbed=self.rejected, field_ut=norm, dip_deg=dip * _DEG,
                         reference_field_ut=self.field_ut, reference_dip_deg=self.dip_rad * _DEG,
                         since_s=self.since_s if self.rejected else None,
                         reason=self.reason(turn_rate_dps) if self.rejected else "", disturbed_s=self.disturbed_s)


def predicted_heading_var(P, up_row, T: float, q_rate: float) -> float:
    """The heading's variance (rad²) after this period's predict, (F·P·Fᵀ + Q)[2, 2] with F's heading row
    [0 0 1 −T·up_row], from the covariance P before it; up_row: the attitude matrix's third row (the
    vertical in board axes), q_rate: the heading's process noise per second (rad²/s)."""
    u0, u1, u2 = up_row
    cross = u0 * P[2, 3] + u1 * P[2, 4] + u2 * P[2, 5]
    bb = (u0 * (u0 * P[3, 3] + u1 * P[3, 4] + u2 * P[3, 5]) + u1 * (u0 * P[4, 3] + u1 * P[4, 4] + u2 * P[4, 5])
          + u2 * (u0 * P[5, 3] + u1 * P[5, 4] + u2 * P[5, 5]))
    return P[2, 2] - 2.0 * T * cross + T * T * bb + q_rate * T


def heading_agrees(z_rad: float, prior_rad2: float, noise_deg: float, sigmas: float) -> bool:
    """Whether the heading innovation z is within `sigmas` σ, σ² = noise_deg² + prior (the heading's
    variance after the predict); always when sigmas is 0 (`KalmanParams.mag_innovation_sigmas`)."""
    if sigmas <= 0.0:
        return True
    n = noise_deg * _RAD
    return z_rad * z_rad <= sigmas * sigmas * (n * n + prior_rad2)


def disturbance_reason(p: KalmanParams, norm_ut: float, dip_rad: float, field_ut: float, ref_dip_rad: float,
                       candidate_s: float | None, turn_rate_dps: float) -> str:
    """`MagneticGate.reason` from its figures: the rejected field (|B| µT, dip rad), the learned one, the
    time a candidate new field has held while turning (None: no candidate) and the turn rate (°/s)."""
    parts = []
    if not abs(norm_ut - field_ut) < p.mag_norm_tol * field_ut:
        parts.append(f"|B| is {norm_ut:.1f} µT where the field learned is {field_ut:.1f} µT "
                     f"(more than {100 * p.mag_norm_tol:.0f} % off)")
    if not abs(dip_rad - ref_dip_rad) < p.mag_dip_tol_deg * _RAD:
        parts.append(f"the field dips {dip_rad * _DEG:.1f}° where the field learned dips {ref_dip_rad * _DEG:.1f}° "
                     f"(more than {p.mag_dip_tol_deg:g}° off)")
    # both fit: the heading it gives is off (`heading_agrees`)
    text = " and ".join(parts) or (f"the field has the learned strength and dip but points more than "
                                   f"{p.mag_innovation_sigmas:g} σ away from the heading the gyro holds")
    if turn_rate_dps >= p.fast_rotation_dps:
        text += f", while the board turns fast ({turn_rate_dps:.0f} °/s)"
    # what brings the heading back: the old field returning, or this one holding while the board turns
    turned = "" if candidate_s is None else f", {candidate_s:.0f} s so far"
    return (f"magnetometer ignored for the heading: {text}; a magnetic disturbance, or a calibration that "
            f"does not fit this board. If the board has moved to a new place, turn it: a field that keeps "
            f"its strength and dip for {p.mag_new_field_s:g} s of turning faster than "
            f"{p.mag_new_field_min_dps:g} °/s becomes the new reference{turned}")
