"""Reference algorithms VQF (Laidig & Seel) and x-io Fusion (Madgwick): the libraries' own code as studio estimators.

These are not the studio's filters: they are well-kept open implementations people compare against,
run unchanged through their Python packages (`vqf`, `imufusion`; both MIT). This module only feeds
them the studio's samples in their units and hands back their quaternion in the studio's frames:

| name       | library                  | sensors            | output                      |
|------------|--------------------------|--------------------|-----------------------------|
| `vqf`      | vqf.VQF                  | accel + gyro + mag | getQuat9D (board → ENU)     |
| `vqf6d`    | vqf.VQF                  | accel + gyro       | getQuat6D (board → ENU)     |
| `fusion`   | imufusion.Ahrs (+ Bias)  | accel + gyro + mag | get_quaternion, ENU convention |
| `fusion6d` | imufusion.Ahrs (+ Bias)  | accel + gyro       | update_no_magnetometer      |

Frames: both libraries are run in ENU (VQF's earth frame is ENU, z up; Fusion with CONVENTION_ENU),
on the board axes, so their quaternion is the studio's board → ENU quaternion and the frame's output
is `frames.frame_quat_from_enu` of it: exact (a permutation and sign changes), no re-estimation.

Units: VQF gets gyro in rad/s and specific force in m/s² (× 9.80665), Fusion gets °/s and g as the
studio has them; both take the magnetometer in µT (any unit does).

Sample rate (`ReferenceParams.sample_rate_hz`): VQF needs one fixed sample period Ts when it is made,
and every sample advances it by Ts: timestamp jitter is ignored, a gap counts as a single Ts step and
a backwards time as well. Fusion gets each sample's own dt (the studio's clock rules: backwards time
gives 0, a gap is clamped to `ClockParams.max_dt_s`; the first sample gets Ts); its rejection timeout
and bias detector count samples at the rate. Unless the rate is given, the live path buffers the first
`rate_samples` samples and takes Ts as the median of their spacings (no output until then), a batch
takes the median dt of all its times (both rounded to the nanosecond: `median_period_s`); no positive
spacing at all gives `ClockParams.nominal_dt_s`.

Missing or non-finite readings (counted in `dropped` like every estimator's): a sample without a
magnetometer reading is a 6-D update (VQF and Fusion skip an all-zero magnetometer vector), without an
accelerometer reading a gyro-only step (also an all-zero vector to both), without a gyro reading the
last rate is held (zero before the first). A sample with a non-finite time is dropped whole. Output
starts with the first accelerometer reading. The libraries are imported when the first sample arrives,
so making the estimators (the live pipeline makes every one) costs no start-up time.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from studio.estimator_state import Flags, MagStatus, ReferenceState
from studio.fusion import frames
from studio.fusion.estimator import BatchResult, ClockParams, Estimator, MagStatusColumns
from studio.rotations import quat_rotate
from studio.samples import Orientation, Quat, Sample, Vec3

log = logging.getLogger(__name__)

G_MPS2 = 9.80665
"""Standard gravity: the studio's g → VQF's m/s²."""
_RAD = math.pi / 180.0
_DEG = 180.0 / math.pi
_ZERO: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ReferenceParams:
    """How the reference algorithms are run (units in the names; defaults are the libraries' or BROAD's).

    sample_rate_hz: the sample rate, Hz; None (default) estimates it from the data (module docstring):
      VQF's fixed Ts = 1/rate, Fusion's rejection timeout and bias detector period.
    rate_samples: samples the live path buffers to estimate the rate when it is not given, default 20
      (0.2 s at 100 Hz; the median of their 19 spacings, so a few late samples do not set Ts); at least 2.
    vqf: VQFParams overrides passed to vqf.VQF as keywords (e.g. {"tauAcc": 3.0, "magDistRejectionEnabled":
      False}); empty (default) keeps VQF's published defaults.
    fusion_gain: Fusion's complementary gain, default 0.5 (the library's).
    fusion_gyro_range_dps: gyro range; a reading beyond 98 % of it restarts Fusion's gain ramp, 2000.
    fusion_accel_rejection_deg, fusion_mag_rejection_deg: error beyond which Fusion ignores the
      accelerometer / magnetometer, default 10° each.
    fusion_recovery_s: rejection time after which Fusion uses the sensor again, default 5 s.
    fusion_bias: run Fusion's gyro bias (offset) algorithm before the AHRS, as x-io's examples do, True.
    fusion_bias_threshold_dps, fusion_bias_period_s: its stationary threshold and period, defaults
      3 °/s and 3 s (the library's).
    """

    sample_rate_hz: float | None = None
    rate_samples: int = 20
    vqf: Mapping[str, Any] = field(default_factory=dict)
    fusion_gain: float = 0.5
    fusion_gyro_range_dps: float = 2000.0
    fusion_accel_rejection_deg: float = 10.0
    fusion_mag_rejection_deg: float = 10.0
    fusion_recovery_s: float = 5.0
    fusion_bias: bool = True
    fusion_bias_threshold_dps: float = 3.0
    fusion_bias_period_s: float = 3.0

    def __post_init__(self) -> None:
        if self.sample_rate_hz is not None and not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0):
            raise ValueError(f"sample_rate_hz must be a positive number or None, not {self.sample_rate_hz!r}")
        if self.rate_samples < 2:
            raise ValueError(f"rate_samples must be at least 2, not {self.rate_samples!r}")


def median_period_s(t_s: np.ndarray, nominal_dt_s: float) -> float:
    """The median positive spacing of `t_s` (finite times in order) rounded to the nanosecond; nominal_dt_s
    if there is none. The rounding makes a clean clock give the same period live (a few spacings) and in a
    batch (all of them): times that are sums of floats differ in the last bits, and VQF's timers (rest,
    new field) count whole Ts, so a last-bit difference could move an event by one sample."""
    dt = np.diff(np.asarray(t_s, dtype=float))
    dt = dt[np.isfinite(dt) & (dt > 0.0)]
    if not len(dt):
        return nominal_dt_s
    period = round(float(np.median(dt)), 9)
    return period if period > 0.0 else float(np.median(dt))


class ReferenceEstimator(Estimator):
    """The shared driver: screening, the rate, the held gyro rate, the frame; subclasses run the library."""

    use_mag = True
    has_gyro_offset = True

    def __init__(self, frame: str = "NED", params: ReferenceParams | None = None,
                 clock: ClockParams | None = None) -> None:
        self.params = params or ReferenceParams()
        self.unavailable: str | None = None
        """Why the library could not be loaded (live: the estimator then gives no orientation), else None."""
        super().__init__(frame, clock)
        self._reset_state()

    def reset(self) -> None:
        super().reset()
        self._reset_state()

    def _reset_state(self) -> None:
        self.sample_period_s: float | None = None
        """The sample period Ts the library was made with, s (None until then)."""
        self.sample_rate_hz: float | None = None
        """1 / sample_period_s, Hz (None until the library is made)."""
        self._started = False
        self._pending: list[tuple[float, float, Vec3 | None, Vec3 | None, Vec3 | None]] = []
        self._gyr: Vec3 = _ZERO  # held gyro reading, board axes, °/s
        self._acc_seen = False
        self._first_step = True
        self._mag_since_s: float | None = None  # sample time the library's current disturbance began
        self._drop_library()

    # -------------------------------------------------------------- library hooks
    def _drop_library(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _make_library(self, period_s: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _feed(self, dt: float, acc: Vec3 | None, gyr: Vec3, mag: Vec3 | None) -> None:  # pragma: no cover
        raise NotImplementedError

    def _quat_enu(self) -> Quat:  # pragma: no cover - abstract
        raise NotImplementedError

    def _library_state(self) -> dict[str, Any]:  # pragma: no cover - abstract
        """The Orientation's typed fields the library gives now: flags, reference, gyro_offset_dps and
        (9-D) mag_status without its since_s (the driver times the disturbance)."""
        raise NotImplementedError

    def _timed(self, t_s: float, ms: MagStatus | None) -> MagStatus | None:
        """`ms` with since_s and disturbed_s: a disturbance began at the first sample the library flagged."""
        if ms is None or not ms.disturbed:
            self._mag_since_s = None
            return ms
        if self._mag_since_s is None:
            self._mag_since_s = t_s
        return replace(ms, since_s=self._mag_since_s, disturbed_s=t_s - self._mag_since_s)

    # -------------------------------------------------------------- live path
    def _start(self, period_s: float) -> None:
        self._make_library(period_s)
        self.sample_period_s = period_s
        self.sample_rate_hz = 1.0 / period_s
        self._started = True

    def _given_period_s(self) -> float | None:
        rate = self.params.sample_rate_hz
        return None if rate is None else 1.0 / rate

    def _dt(self, dt: float) -> float:
        """The step Fusion integrates: the clock's dt, and Ts for the very first sample (the clock gives 0)."""
        if self._first_step:
            self._first_step = False
            return self.sample_period_s
        return dt

    def _step(self, dt: float, acc: Vec3 | None, gyr: Vec3 | None, mag: Vec3 | None) -> None:
        if gyr is not None:
            self._gyr = gyr
        if acc is not None:
            self._acc_seen = True
        self._feed(self._dt(dt), acc, self._gyr, mag)

    def update(self, sample: Sample) -> Orientation | None:
        screened = self._screened(sample, self.use_mag)
        if screened is None:
            return None
        t, dt, acc, gyr, mag = screened
        if self.unavailable is not None:
            return None
        if not self._started:
            if self.params.sample_rate_hz is not None:
                period = self._given_period_s()
            else:
                self._pending.append((t, dt, acc, gyr, mag))
                if len(self._pending) < self.params.rate_samples:
                    return None
                period = median_period_s(np.array([p[0] for p in self._pending]), self.clock.params.nominal_dt_s)
            try:
                self._start(period)
            except ImportError as exc:  # a broken install must not stop the live pipeline's other estimators
                self.unavailable = f"{self.name} needs its library: {exc}"
                log.warning("%s", self.unavailable)
                self._pending = []
                return None
            if self._pending:
                pending, self._pending = self._pending[:-1], []
                for _t, p_dt, p_acc, p_gyr, p_mag in pending:
                    self._step(p_dt, p_acc, p_gyr, p_mag)
        self._step(dt, acc, gyr, mag)
        if not self._acc_seen:
            return None
        state = self._library_state()
        state["mag_status"] = self._timed(t, state.get("mag_status"))
        return self._orientation(t, frames.frame_quat_from_enu(self.frame, self._quat_enu()), **state)

    # -------------------------------------------------------------- batch path
    def update_batch(self, t_s, accel_g=None, gyro_dps=None, mag_ut=None, pressure_pa=None,
                     temperature_c=None, relock_rows=None) -> BatchResult:
        """The live path over arrays (NaN rows = no reading), in one pass through the library.

        Without a given rate the library is made with the median dt of `t_s` (if it does not exist yet).
        relock_rows is accepted and ignored: the authors' filters are not re-locked when the magnetic
        calibration changes (`magnetic_calibration_changed` does nothing for them either).
        """
        t_s = np.asarray(t_s, dtype=float)
        n = len(t_s)
        acc, acc_ok = self._screened_arrays(accel_g, "accel", n)
        gyr, gyr_ok = self._screened_arrays(gyro_dps, "gyro", n)
        mag, mag_ok = self._screened_arrays(mag_ut if self.use_mag else None, "mag", n)
        # the library is given zeros where a row has no usable reading (it is told which rows have none)
        acc, gyr, mag = (np.where(ok[:, None], a, 0.0) for a, ok in ((acc, acc_ok), (gyr, gyr_ok), (mag, mag_ok)))
        keep = np.isfinite(t_s)
        self.dropped["time"] += int(n - np.count_nonzero(keep))
        rows = np.flatnonzero(keep)
        t = t_s[rows]
        if not self._started:
            if self.params.sample_rate_hz is not None:
                period = self._given_period_s()
            else:
                times = np.concatenate([[p[0] for p in self._pending], t])
                period = median_period_s(times, self.clock.params.nominal_dt_s)
            self._start(period)
            pending, self._pending = self._pending, []
            for _t, p_dt, p_acc, p_gyr, p_mag in pending:
                self._step(p_dt, p_acc, p_gyr, p_mag)
        dt = self._batch_steps(t)
        acc, acc_ok, gyr, gyr_ok = acc[rows], acc_ok[rows], gyr[rows], gyr_ok[rows]
        mag, mag_ok = mag[rows], mag_ok[rows]
        # the held gyro rate: each row's reading, or the last one before it (the held one before the batch)
        last = np.where(gyr_ok, np.arange(len(rows)), -1)
        np.maximum.accumulate(last, out=last)
        held = np.where((last >= 0)[:, None], gyr[np.maximum(last, 0)], np.array(self._gyr))
        if len(rows) and self._first_step:
            dt[0] = self.sample_period_s
            self._first_step = False
        seen = np.logical_or.accumulate(acc_ok) | self._acc_seen if len(rows) else np.zeros(0, dtype=bool)
        q_enu, offset, flagged = self._feed_batch(dt, acc, acc_ok, held, mag, mag_ok)
        if len(rows):
            self._gyr = tuple(float(c) for c in held[-1])
            self._acc_seen = bool(seen[-1])
        quat = np.full((n, 4), np.nan)
        q = frames.frame_quat_from_enu_np(self.frame, q_enu[seen])
        quat[rows[seen]] = q
        ang = np.full((n, 4), np.nan)
        ang[rows[seen]] = frames.angles_from_quat_np(self.frame, q)
        off = None
        if self.has_gyro_offset:
            off = np.full((n, 3), np.nan)
            off[rows[seen]] = frames.device_vec_np(self.frame, offset[seen])
        if flagged is None:
            return BatchResult(t_s, quat, ang, off)
        status = self._status_columns(t_s, rows[seen], t[seen], *(a[seen] for a in flagged))
        return BatchResult(t_s, quat, ang, off, {"mag_disturbed": status.disturbed}, status)

    def _status_columns(self, t_s, out_rows, t, disturbed, reason) -> MagStatusColumns:
        """The (N,) MagStatus columns of a batch from the rows with an output, timed on from the live state."""
        n = len(t_s)
        status = MagStatusColumns(np.full(n, np.nan), np.full(n, np.nan), np.full(n, "", dtype=object))
        if not len(out_rows):
            return status
        d = disturbed.astype(float)
        timed = MagStatusColumns.from_flags(t, d, reason)
        since = timed.since_s
        if self._mag_since_s is not None and d[0] == 1.0:  # a disturbance the live path had begun goes on
            run_end = len(d) if d.all() else int(np.argmin(d))
            since[:run_end] = self._mag_since_s
        self._mag_since_s = float(since[-1]) if d[-1] == 1.0 else None
        status.disturbed[out_rows], status.since_s[out_rows], status.reason[out_rows] = d, since, reason
        return status

    def _feed_batch(self, dt, acc, acc_ok, gyr, mag, mag_ok):  # pragma: no cover - abstract
        """(K, 4) board → ENU quaternions, (K, 3) gyro offsets (board axes, °/s) after each row, and for the
        9-D forms (disturbed (K,) bool, reason (K,) object) of each row, else None."""
        raise NotImplementedError

    def _offset_board_dps(self) -> Vec3:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def gyro_offset_dps(self) -> Vec3 | None:
        """The library's gyro offset estimate in the frame's device axes, °/s (None before it runs)."""
        if not self._started or not self.has_gyro_offset:
            return None
        return frames.device_vec(self.frame, self._offset_board_dps())


# ----------------------------------------------------------------------------------------------- VQF

class _VqfEstimator(ReferenceEstimator):
    """VQF through the `vqf` package (its C++ core): rest and motion bias estimation, magnetic disturbance rejection.

    D. Laidig and T. Seel, "VQF: Highly Accurate IMU Orientation Estimation with Bias Estimation and
    Magnetic Disturbance Rejection", Information Fusion 91:187-204, 2023, doi:10.1016/j.inffus.2022.10.014.
    """

    def _drop_library(self) -> None:
        self._v = None

    def _make_library(self, period_s: float) -> None:
        from vqf import VQF  # imported with the first sample, not when the studio starts

        self._v = VQF(period_s, **dict(self.params.vqf))

    def _feed(self, dt: float, acc, gyr, mag) -> None:
        g = np.array((gyr[0] * _RAD, gyr[1] * _RAD, gyr[2] * _RAD))
        # an all-zero accelerometer vector is VQF's "no reading": a gyro-only step
        a = np.array(_ZERO if acc is None else (acc[0] * G_MPS2, acc[1] * G_MPS2, acc[2] * G_MPS2))
        if self.use_mag and mag is not None:
            self._v.update(g, a, np.array(mag, dtype=float))
        else:
            self._v.update(g, a)

    def _quat_enu(self) -> Quat:
        q = self._v.getQuat9D() if self.use_mag else self._v.getQuat6D()
        return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))

    def _offset_board_dps(self) -> Vec3:
        b = self._v.getBiasEstimate()[0]
        return (float(b[0]) * _DEG, float(b[1]) * _DEG, float(b[2]) * _DEG)

    def _library_state(self) -> dict[str, Any]:
        v = self._v
        bias, sigma = v.getBiasEstimate()
        offset = frames.device_vec(self.frame, (float(bias[0]) * _DEG, float(bias[1]) * _DEG, float(bias[2]) * _DEG))
        state: dict[str, Any] = {"flags": Flags(at_rest=bool(v.getRestDetected())), "gyro_offset_dps": offset}
        if not self.use_mag:
            state["reference"] = ReferenceState(self.sample_rate_hz, gyro_offset_sigma_dps=float(sigma) * _DEG)
            return state
        state["reference"] = ReferenceState(self.sample_rate_hz, gyro_offset_sigma_dps=float(sigma) * _DEG,
                                            heading_offset_deg=float(v.getDelta()) * _DEG)
        norm, dip = v.state["magNormDip"]
        ref = float(v.getMagRefNorm())
        disturbed = bool(v.getMagDistDetected())
        state["mag_status"] = MagStatus(disturbed, field_ut=float(norm), dip_deg=float(dip) * _DEG,
                                        reference_field_ut=ref, reference_dip_deg=float(v.getMagRefDip()) * _DEG,
                                        reason=self._reason(ref) if disturbed else "")
        return state

    def _reason(self, reference_field_ut: float) -> str:
        """VQF's disturbance in words: no reference field yet, or a field off the reference."""
        if reference_field_ut == 0.0:
            vp = self._v.params
            return (f"VQF has no magnetic reference yet: it takes a field that stays steady while the board "
                    f"turns (over {vp['magNewMinGyr']:g} °/s) for {vp['magNewFirstTime']:g} s; the heading "
                    "coasts on the gyro until then")
        return ("VQF detected a magnetic disturbance: the field's strength or dip is off its reference, the heading "
                "coasts on the gyro")

    def _feed_batch(self, dt, acc, acc_ok, gyr, mag, mag_ok):
        # VQF has one batch call (its C++ loop): zero rows are its "no reading", like the live path
        g = np.ascontiguousarray(gyr * _RAD)
        a = np.ascontiguousarray(np.where(acc_ok[:, None], acc * G_MPS2, 0.0))
        if not self.use_mag:
            out = self._v.updateBatch(g, a)
            return out["quat6D"], np.degrees(out["bias"]), None
        m = np.ascontiguousarray(np.where(mag_ok[:, None], mag, 0.0))
        had_reference = self._v.getMagRefNorm() != 0.0
        out = self._v.updateBatch(g, a, m)
        disturbed = out["magDistDetected"].astype(bool)
        k = len(disturbed)
        # VQF's reference stays 0 until it takes its first field, and it flags every sample until then: the
        # leading run of flagged rows of a library without a reference is "no reference yet" (the live
        # path asks getMagRefNorm; tests/test_estimator_state.py checks both give the same reasons)
        no_ref_rows = 0 if had_reference else (k if disturbed.all() else int(np.argmin(disturbed)))
        which = disturbed.astype(np.intp)
        which[:no_ref_rows] = 2
        reason = np.array(["", self._reason(1.0), self._reason(0.0)], dtype=object)[which]
        return out["quat9D"], np.degrees(out["bias"]), (disturbed, reason)


class Vqf9(_VqfEstimator):
    """VQF 9-D (accel + gyro + mag): getQuat9D."""

    name = "vqf"
    use_mag = True


class Vqf6(_VqfEstimator):
    """VQF 6-D (accel + gyro): getQuat6D; heading relative, from the first sample."""

    name = "vqf6d"
    use_mag = False


# ----------------------------------------------------------------------------------------------- x-io Fusion

class _FusionEstimator(ReferenceEstimator):
    """x-io Technologies' Fusion AHRS (`imufusion`): a revised Madgwick complementary filter with
    acceleration and magnetic rejection, optionally behind its gyro bias (offset) algorithm.

    S. Madgwick, "An efficient orientation filter for inertial and inertial/magnetic sensor arrays", 2010;
    github.com/xioTechnologies/Fusion (MIT).
    """

    def __init__(self, frame: str = "NED", params: ReferenceParams | None = None,
                 clock: ClockParams | None = None) -> None:
        super().__init__(frame, params, clock)
        self.has_gyro_offset = self.params.fusion_bias

    def _drop_library(self) -> None:
        self._ahrs = None
        self._bias = None
        self._mag: Vec3 | None = None

    def _make_library(self, period_s: float) -> None:
        import imufusion  # imported with the first sample, not when the studio starts

        rate_hz = 1.0 / period_s
        p = self.params
        s = imufusion.AhrsSettings()
        s.convention = imufusion.CONVENTION_ENU
        s.gain = p.fusion_gain
        s.gyroscope_range = p.fusion_gyro_range_dps
        s.acceleration_rejection = p.fusion_accel_rejection_deg
        s.magnetic_rejection = p.fusion_mag_rejection_deg
        s.rejection_timeout = p.fusion_recovery_s
        s.sample_rate = rate_hz
        self._ahrs = imufusion.Ahrs()
        self._ahrs.set_settings(s)
        if p.fusion_bias:
            bs = imufusion.BiasSettings()
            bs.sample_rate = rate_hz
            bs.stationary_threshold = p.fusion_bias_threshold_dps
            bs.stationary_period = p.fusion_bias_period_s
            self._bias = imufusion.Bias()
            self._bias.set_settings(bs)
        self._zero = np.zeros(3)

    def _feed(self, dt: float, acc, gyr, mag) -> None:
        g = np.array(gyr, dtype=float)
        if self._bias is not None:
            g = self._bias.update(g)
        # an all-zero vector is Fusion's "no reading" (accelerometer: a gyro-only step; magnetometer: 6-D)
        a = self._zero if acc is None else np.array(acc, dtype=float)
        self._ahrs.set_sample_period(dt)
        if self.use_mag:
            self._ahrs.update(g, a, self._zero if mag is None else np.array(mag, dtype=float))
        else:
            self._ahrs.update_no_magnetometer(g, a)
        self._had_acc = acc is not None
        self._had_mag = mag is not None
        self._mag = mag

    def _feed_batch(self, dt, acc, acc_ok, gyr, mag, mag_ok):
        # the live `_feed` row by row, on the arrays' rows (the same float64 values, the same calls)
        ahrs, bias, use_mag = self._ahrs, self._bias, self.use_mag
        k = len(dt)
        q = np.empty((k, 4))
        off = np.full((k, 3), np.nan)
        ignored: list[bool] = []
        error: list[float] = []
        acc = np.ascontiguousarray(np.where(acc_ok[:, None], acc, 0.0))
        mag = np.ascontiguousarray(np.where(mag_ok[:, None], mag, 0.0))
        gyr = np.ascontiguousarray(gyr, dtype=float)
        steps = dt.tolist()
        for i in range(k):
            g = gyr[i]
            if bias is not None:
                g = bias.update(g)
                off[i] = bias.get_offset()
            ahrs.set_sample_period(steps[i])
            if use_mag:
                ahrs.update(g, acc[i], mag[i])
                st = ahrs.get_internal_states()
                ignored.append(st.magnetometer_ignored)
                error.append(st.magnetic_error)
            else:
                ahrs.update_no_magnetometer(g, acc[i])
            q[i] = ahrs.get_quaternion()
        if k:
            self._had_acc, self._had_mag = bool(acc_ok[-1]), bool(mag_ok[-1])
            self._mag = tuple(mag[-1]) if mag_ok[-1] else None
        if not use_mag:
            return q, off, None
        disturbed = np.array(ignored, dtype=bool) & mag_ok
        error = np.array(error)
        reason = np.full(k, "", dtype=object)
        # the reason names the error in whole degrees: worded once per value, not once per row
        shown, row_of = np.unique(np.rint(error[disturbed]), return_inverse=True)
        reason[disturbed] = np.array([self._reason(float(e)) for e in shown] + [""], dtype=object)[row_of]
        return q, off, (disturbed, reason)

    def _reason(self, error_deg: float) -> str:
        p = self.params
        return (f"Fusion ignores the magnetometer: its heading disagrees by {error_deg:.0f}° "
                f"(over {p.fusion_mag_rejection_deg:g}°) until it recovers after {p.fusion_recovery_s:g} s")

    def _quat_enu(self) -> Quat:
        q = self._ahrs.get_quaternion()
        return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))

    def _offset_board_dps(self) -> Vec3:
        if self._bias is None:
            return (math.nan, math.nan, math.nan)
        b = self._bias.get_offset()
        return (float(b[0]), float(b[1]), float(b[2]))

    def _library_state(self) -> dict[str, Any]:
        st = self._ahrs.get_internal_states()
        fl = self._ahrs.get_flags()
        flags = Flags(accel_rejected=bool(self._had_acc and st.accelerometer_ignored), startup=bool(fl.startup),
                      accel_recovery=bool(fl.acceleration_recovery), gyro_overrange=bool(fl.overrange_recovery),
                      mag_recovery=bool(self.use_mag and fl.magnetic_recovery))
        state: dict[str, Any] = {"flags": flags}
        if self._bias is not None:
            state["gyro_offset_dps"] = frames.device_vec(self.frame, self._offset_board_dps())
        if not self.use_mag:
            state["reference"] = ReferenceState(self.sample_rate_hz, accel_error_deg=float(st.acceleration_error))
            return state
        state["reference"] = ReferenceState(self.sample_rate_hz, accel_error_deg=float(st.acceleration_error),
                                            mag_error_deg=float(st.magnetic_error))
        disturbed = bool(self._had_mag and st.magnetometer_ignored)
        field_ut, dip_deg = _field_and_dip(self._quat_enu(), self._mag)
        state["mag_status"] = MagStatus(disturbed, field_ut=field_ut, dip_deg=dip_deg,
                                        reason=self._reason(float(st.magnetic_error)) if disturbed else "")
        return state


def _field_and_dip(q_enu: Quat, mag: Vec3 | None) -> tuple[float, float]:
    """|B| (µT) of a reading and its dip below the horizon (°, positive down) in the attitude q (board → ENU);
    NaN for no reading. Fusion keeps no figures of the field, so the page gets the reading's."""
    if mag is None:
        return math.nan, math.nan
    norm = math.sqrt(mag[0] * mag[0] + mag[1] * mag[1] + mag[2] * mag[2])
    if norm == 0.0:
        return 0.0, math.nan
    up = quat_rotate(q_enu, mag)[2]
    return norm, -math.degrees(math.asin(max(-1.0, min(1.0, up / norm))))


class Fusion9(_FusionEstimator):
    """x-io Fusion AHRS with the magnetometer (Ahrs.update)."""

    name = "fusion"
    use_mag = True


class Fusion6(_FusionEstimator):
    """x-io Fusion AHRS without the magnetometer (Ahrs.update_no_magnetometer: heading 0 at start-up)."""

    name = "fusion6d"
    use_mag = False
