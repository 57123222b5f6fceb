"""Typed estimator state an `Orientation` carries: flags, the magnetometer's status, Kalman and reference internals.

In the manner of x-io Fusion's FusionAhrsFlags / FusionAhrsInternalStates and VQF's state: every estimator
fills what it knows and leaves the rest None (or the defaults), so the page and the exports read one
spelling of each fact, whichever algorithm produced it. Every value here is frozen. Vectors in these
values are in the frame's axes of the `Orientation` that carries them (device axes for rates and
offsets, global axes for orientation errors).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

_Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Flags:
    """What an estimator is doing now, yes or no (False where it has no such detector).

    at_rest: the board lies still (Kalman rest detector, VQF's rest detection); accel_rejected: the
    accelerometer is ignored for tilt (linear acceleration); fast_rotation: the board turns faster than
    the Kalman's `fast_rotation_dps`; startup, accel_recovery, mag_recovery, gyro_overrange: x-io Fusion's
    own flags (its start-up gain ramp, a rejection timeout running out, a gyro reading beyond its range).
    Whether the magnetometer corrects the heading is `MagStatus.disturbed`, not a flag here.
    """

    at_rest: bool = False
    accel_rejected: bool = False
    fast_rotation: bool = False
    startup: bool = False
    accel_recovery: bool = False
    mag_recovery: bool = False
    gyro_overrange: bool = False


NO_FLAGS = Flags()


@dataclass(frozen=True, slots=True)
class MagStatus:
    """Whether an estimator trusts the magnetometer for the heading now, and why (one value, read by the page and exports).

    disturbed: the heading is not corrected from the magnetometer (it coasts on the gyro); field_ut,
    dip_deg: the field measured now, |B| in µT and its dip below the horizon in degrees (positive down;
    NaN when unknown); reference_field_ut, reference_dip_deg: the field learned while undisturbed (NaN
    when the estimator keeps none, 0 µT before it has one); since_s: sample time at which the current
    disturbance began (None when not disturbed); disturbed_s: how long the field has been off the
    reference, s (grows through a disturbance; 0 when it fits); reason: plain words for a user, empty when
    not disturbed.
    """

    disturbed: bool
    field_ut: float = math.nan
    dip_deg: float = math.nan
    reference_field_ut: float = math.nan
    reference_dip_deg: float = math.nan
    since_s: float | None = None
    reason: str = ""
    disturbed_s: float = 0.0


@dataclass(frozen=True, slots=True)
class KalmanState:
    """The Kalman filters' internals after the last fusion period (docs/fusion.md, "Reading the state").

    error_deg: the last posterior orientation error fed back (global axes); offset_error_dps: the last
    gyro-offset correction fed back (device axes); sigma_deg: 1σ orientation uncertainty from P (global
    axes); refused_steps: fusion periods whose Kalman step was refused (S not positive definite, or a
    non-finite result; the last finite state was kept); tilt_innovation_deg: angle between the measured
    and the predicted "up"; heading_innovation_deg: the last heading measurement (NaN for kalman6);
    accel_rejected_s: how long the accelerometer has been rejected; turn_rate_dps: the 0.5 s low-passed
    gyro rate, offset removed; orientation_locks: times the orientation was re-locked to the eCompass;
    offset_limit_reason: plain words when the gyro-offset estimate was held at its bound
    (KalmanParams.gyro_offset_max_dps) in the last period, which axes and why; empty otherwise.
    """

    error_deg: _Vec3
    offset_error_dps: _Vec3
    sigma_deg: _Vec3
    refused_steps: int
    tilt_innovation_deg: float
    heading_innovation_deg: float
    accel_rejected_s: float
    turn_rate_dps: float
    orientation_locks: int = 0
    offset_limit_reason: str = ""


@dataclass(frozen=True, slots=True)
class ReferenceState:
    """The reference libraries' figures (VQF, x-io Fusion) beside their flags; NaN where a library has none.

    sample_rate_hz: the rate the library was made with; gyro_offset_sigma_dps: VQF's bias uncertainty
    (1σ); heading_offset_deg: VQF's getDelta(), the heading from its 6-D to its 9-D quaternion;
    accel_error_deg, mag_error_deg: Fusion's accelerometer and magnetic errors.
    """

    sample_rate_hz: float
    gyro_offset_sigma_dps: float = math.nan
    heading_offset_deg: float = math.nan
    accel_error_deg: float = math.nan
    mag_error_deg: float = math.nan


@dataclass(frozen=True, slots=True)
class ECompassReading:
    """The eCompass's inputs as it used them: the inclination δ of the reading (positive down), |B| and |a|."""

    delta_deg: float
    field_ut: float
    accel_norm_g: float
