"""What every estimator shares: input screening (non-finite readings dropped and counted), the sample clock,
presentation as an `Orientation`, and the batch result with its per-sample fallback.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from studio.estimator_state import MagStatus
from studio.fusion import frames
from studio.rotations import Quat
from studio.samples import Orientation, Sample, Vec3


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
    """Extra per-row columns (altitude_m, temperature_c; mag_disturbed, the same array as `mag_status.disturbed`)."""
    mag_status: MagStatusColumns | None = None
    """Every row's magnetometer status (the estimators that judge the field), else None."""


@dataclass(frozen=True)
class MagStatusColumns:
    """The `MagStatus` of every row of a batch, as columns: what `--mag-status` and the rrd export write.

    disturbed: 1 while the heading coasts on the gyro, 0 while the magnetometer corrects it, NaN before
    the estimator has an orientation; since_s: the sample time the current disturbance began (NaN when
    not disturbed); reason: the plain-words reason (an object array of str, "" when not disturbed).
    """

    disturbed: np.ndarray
    since_s: np.ndarray
    reason: np.ndarray

    @classmethod
    def from_flags(cls, t_s: np.ndarray, disturbed: np.ndarray, reason: np.ndarray) -> MagStatusColumns:
        """The columns of a per-sample flag (1/0/NaN): each disturbance began at the time of its first row."""
        on = disturbed == 1.0
        start = on & ~np.r_[False, on[:-1]]
        first = np.maximum.accumulate(np.where(start, np.arange(len(on)), -1))
        since = np.where(on, np.asarray(t_s, dtype=float)[np.maximum(first, 0)], np.nan)
        return cls(disturbed, since, reason)

    @classmethod
    def of(cls, statuses: Sequence[MagStatus | None]) -> MagStatusColumns:
        """The columns of live `Orientation.mag_status` values (None: no status on that row)."""
        n = len(statuses)
        out = cls(np.full(n, np.nan), np.full(n, np.nan), np.full(n, "", dtype=object))
        for i, ms in enumerate(statuses):
            if ms is not None:
                out.disturbed[i] = ms.disturbed
                out.since_s[i] = math.nan if ms.since_s is None else ms.since_s
                out.reason[i] = ms.reason
        return out

    def onsets(self, before: MagStatus | None = None) -> np.ndarray:
        """Rows where a disturbance begins or its reason's wording changes (figures aside), `before` being
        the status just before the first row: where the rrd export writes the reason as text, rather than on
        every row of a disturbance."""
        words = np.array([_figures_out(r) for r in self.reason.tolist()], dtype=object)
        on = self.disturbed == 1.0
        was_on = before is not None and before.disturbed
        prev_words = np.r_[np.array([_figures_out(before.reason) if was_on else ""], dtype=object), words[:-1]]
        changed = (words != prev_words) | ~np.r_[was_on, on[:-1]]
        return np.flatnonzero(on & changed)


_FIGURES = re.compile(r"\d+(?:\.\d+)?")


def _figures_out(text: str) -> str:
    """The text with its digits masked: a reason whose figures alone changed says the same thing."""
    return _FIGURES.sub("#", text)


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

    def update_live(self, sample: Sample, raw: Sample, magnetic: Any = None) -> Orientation | None:
        """The live pipeline's call: `sample` calibrated, `raw` as the board sent it, `magnetic` the magnetic
        calibration in use (None: none). The studio's and the reference estimators read the calibrated
        sample; NXP's (studio.fusion.nxp_v7.stream) read the raw field and take the calibration as NXP's stored one."""
        return self.update(sample)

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

    def _orientation(self, t_s: float, q: Quat, angles: tuple[float, float, float, float] | None = None,
                     **state: Any) -> Orientation:
        """The `Orientation` of quaternion `q` in this frame; `state`: its typed fields (flags, mag_status...)."""
        roll, pitch, yaw, compass = angles if angles is not None else frames.angles_from_quat(self.frame, q)
        android = frames.android_get_orientation_deg(q) if self.frame == "Android" else None
        return Orientation(t_s, self.name, self.frame, q, roll, pitch, yaw, compass,
                           android_get_orientation_deg=android, dropped=self.skipped, **state)

    def update_batch(self, t_s, accel_g=None, gyro_dps=None, mag_ut=None, pressure_pa=None,
                     temperature_c=None, relock_rows=None) -> BatchResult:
        """Runs `update` over arrays (NaN rows = no reading) and collects the per-row outputs; relock_rows:
        rows before which the magnetic calibration changed (`magnetic_calibration_changed` is called)."""
        t_s = np.asarray(t_s, dtype=float)
        n = len(t_s)
        relock = np.zeros(n + 1, bool)
        if relock_rows is not None:
            relock[np.asarray(relock_rows, int)] = True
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
            if relock[i]:
                self.magnetic_calibration_changed()
            o = self.update(Sample(t_s=float(t_s[i]), accel_g=vec(accel_g, i), gyro_dps=vec(gyro_dps, i),
                                   mag_ut=vec(mag_ut, i), pressure_pa=scal(pressure_pa, i),
                                   temperature_c=scal(temperature_c, i)))
            if o is None:
                continue
            quat[i] = o.quat_wxyz
            ang[i] = (o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg)
            if off is not None:
                off[i] = o.gyro_offset_dps
            for c in cols:
                v = getattr(o, c)
                cols[c][i] = np.nan if v is None else v
        if relock[n]:
            self.magnetic_calibration_changed()
        return BatchResult(t_s, quat, ang, off, cols)
