"""What every estimator shares: input screening (non-finite readings dropped and counted), the sample clock,
presentation as an `Orientation`, and the batch result with its per-sample fallback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from studio.fusion import frames
from studio.rotations import Quat
from studio.samples import MagStatus, Orientation, Sample, Vec3


@dataclass(frozen=True)
class ClockParams:
    """How sample times become integration steps.

    nominal_dt_s: step used when a sample carries no time at all (t_s None); default 0.01 s.
    max_dt_s: longest step integrated at once; a longer gap is clamped (and counted in `gaps`) so a
      stalled stream does not spin the orientation on a stale gyro rate; default 0.2 s. Raising it
      trusts the last rate over longer gaps; lowering it drops more rotation across gaps.
    """

    nominal_dt_s: float = 0.01
    max_dt_s: float = 0.2


class SampleClock:
    """Turns sample timestamps into steps: backwards time gives 0, long gaps are clamped, NaN time is refused."""

    def __init__(self, params: ClockParams) -> None:
        self.params = params
        self.reset()

    def reset(self) -> None:
        self.t_s: float | None = None
        self.backwards = 0
        self.gaps = 0

    def step(self, t_s: float | None) -> tuple[float, float] | None:
        """(t_s, dt_s) for this sample, or None when its time is not finite (the caller drops it)."""
        if t_s is None:
            t_s = 0.0 if self.t_s is None else self.t_s + self.params.nominal_dt_s
        elif not math.isfinite(t_s):
            return None
        if self.t_s is None:
            self.t_s = t_s
            return t_s, 0.0
        dt = t_s - self.t_s
        self.t_s = t_s
        if dt < 0.0:
            self.backwards += 1
            return t_s, 0.0
        if dt > self.params.max_dt_s:
            self.gaps += 1
            return t_s, self.params.max_dt_s
        return t_s, dt


def finite_or_none(v: Vec3 | None) -> tuple[Vec3 | None, bool]:
    """(v, dropped): v when present and finite, else None; dropped is True for a present non-finite v."""
    if v is None:
        return None, False
    if math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2]):
        return v, False
    return None, True


@dataclass
class BatchResult:
    """Per-row output of `update_batch`: NaN rows where the estimator had no orientation yet."""

    t_s: np.ndarray
    quat_wxyz: np.ndarray
    """(N, 4), the frame's output quaternion."""
    angles_deg: np.ndarray
    """(N, 4): roll, pitch, yaw, compass."""
    gyro_offset_dps: np.ndarray | None = None
    """(N, 3) in the frame's device axes (Kalman filters and reference algorithms only)."""
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    """Extra per-row columns (altitude_m, temperature_c)."""


class Estimator:
    """Base class: screening counters, frame, and the generic (per-sample) batch path."""

    name = "?"
    extra_columns: tuple[str, ...] = ()
    has_gyro_offset = False

    def __init__(self, frame: str = "NED", clock: ClockParams | None = None) -> None:
        self.frame = frames.check_frame(frame)
        self.clock = SampleClock(clock or ClockParams())
        self.dropped: dict[str, int] = {}
        self._reset_counts()

    def _reset_counts(self) -> None:
        self.dropped = {"time": 0, "accel": 0, "gyro": 0, "mag": 0, "pressure": 0}
        self.clock.reset()

    @property
    def skipped(self) -> int:
        """Readings dropped because they were NaN or infinite (time, accel, gyro, mag, pressure)."""
        return sum(self.dropped.values())

    def reset(self) -> None:
        self._reset_counts()

    def magnetic_calibration_changed(self) -> None:
        """Told when the magnetic calibration applied to the samples changes; filters with magnetic
        memory re-lock to the new field (the Kalman 9-DOF filter), the others need nothing."""

    def update(self, sample: Sample) -> Orientation | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _screened(self, sample: Sample, use_mag: bool = True):
        """(t_s, dt_s, accel_g, gyro_dps, mag_ut) of a sample, non-finite readings dropped (None) and counted;
        None when the sample's time is not finite (counted under "time")."""
        acc, bad_a = finite_or_none(sample.accel_g)
        gyr, bad_g = finite_or_none(sample.gyro_dps)
        mag, bad_m = finite_or_none(sample.mag_ut) if use_mag else (None, False)
        self.dropped["accel"] += bad_a
        self.dropped["gyro"] += bad_g
        self.dropped["mag"] += bad_m
        step = self.clock.step(sample.t_s)
        if step is None:
            self.dropped["time"] += 1
            return None
        return step[0], step[1], acc, gyr, mag

    def _screened_arrays(self, a, name: str, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(values, usable) of an (N, 3) reading array (None: no readings), counted as `_screened` counts:
        an all-NaN row is no reading, any other non-finite row is dropped under `name`."""
        if a is None:
            return np.full((n, 3), np.nan), np.zeros(n, dtype=bool)
        a = np.asarray(a, dtype=float).reshape(n, 3)
        usable = np.isfinite(a).all(axis=1)
        self.dropped[name] += int(np.count_nonzero(~usable & ~np.isnan(a).all(axis=1)))
        return a, usable

    def _batch_steps(self, t: np.ndarray) -> np.ndarray:
        """The SampleClock's dt for finite times `t`, carrying on from (and advancing) the live clock,
        with its backwards steps and gaps counted as `SampleClock.step` counts them."""
        clock = self.clock
        if not len(t):
            return np.zeros(0)
        dt = np.diff(t, prepend=t[0] if clock.t_s is None else clock.t_s)
        clock.backwards += int(np.count_nonzero(dt < 0.0))
        clock.gaps += int(np.count_nonzero(dt > clock.params.max_dt_s))
        clock.t_s = float(t[-1])
        return np.minimum(np.where(dt < 0.0, 0.0, dt), clock.params.max_dt_s)

    def _orientation(self, t_s: float, q: Quat, extras: dict[str, Any] | None = None,
                     angles: tuple[float, float, float, float] | None = None,
                     mag_status: MagStatus | None = None) -> Orientation:
        roll, pitch, yaw, compass = angles if angles is not None else frames.angles_from_quat(self.frame, q)
        ex = dict(extras) if extras else {}
        if self.frame == "Android":
            ex["android_get_orientation_deg"] = frames.android_get_orientation_deg(q)
        return Orientation(t_s, self.name, self.frame, q, roll, pitch, yaw, compass, ex, mag_status)

    def update_batch(self, t_s, accel_g=None, gyro_dps=None, mag_ut=None, pressure_pa=None,
                     temperature_c=None) -> BatchResult:
        """Runs `update` over arrays (NaN rows = no reading) and collects the per-row outputs."""
        t_s = np.asarray(t_s, dtype=float)
        n = len(t_s)
        quat = np.full((n, 4), np.nan)
        ang = np.full((n, 4), np.nan)
        off = np.full((n, 3), np.nan) if self.has_gyro_offset else None
        cols = {c: np.full(n, np.nan) for c in self.extra_columns}

        def vec(a, i):
            if a is None:
                return None
            row = a[i]
            if np.isnan(row).all():
                return None
            return (float(row[0]), float(row[1]), float(row[2]))

        def scal(a, i):
            if a is None or np.isnan(a[i]):
                return None
            return float(a[i])

        for i in range(n):
            o = self.update(Sample(t_s=float(t_s[i]), accel_g=vec(accel_g, i), gyro_dps=vec(gyro_dps, i),
                                   mag_ut=vec(mag_ut, i), pressure_pa=scal(pressure_pa, i),
                                   temperature_c=scal(temperature_c, i)))
            if o is None:
                continue
            quat[i] = o.quat_wxyz
            ang[i] = (o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg)
            if off is not None:
                off[i] = o.extras["gyro_offset_dps"]
            for c in cols:
                v = o.extras.get(c)
                cols[c][i] = np.nan if v is None else v
        return BatchResult(t_s, quat, ang, off, cols)
