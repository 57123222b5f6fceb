"""6-DOF (Q6AG) and 9-DOF (Q9) indirect Kalman filters: gyro-propagated orientation, error-state Kalman update.

Structure (NXP V7, §3.6 of the reference): the gyro integrates the a-priori orientation sample by sample;
at the fusion rate (default 40 Hz, like FUSION_HZ) the accelerometer and magnetometer readings
averaged over the fusion period measure the *error* of that orientation, the error-state filter
(`error_state.ErrorStateFilter`: filterpy's equations) estimates it, and the estimate is fed back
(orientation and gyro offset), so the error state is zero again before the next period.

One core for both drivers: `KalmanCore.close_block` runs every fusion period, whether `update()` built
it sample by sample or `update_batch()` (and so `studio fuse`) built all periods at once with numpy
(`kalman_batch`); only the per-sample sums and products are vectorised there. Long batches run the
periods between the start and the locks in `kalman_compiled`, numba's copy of `close_block`'s steps,
checked against it to 1e-9.

Internally the filter works in board axes and ENU (the Android/Win8 device axes and global frame);
the output is converted to the requested frame at the end, since the physics does not depend on it.

Error state x (6): δθ (3, rad, the orientation error in the global frame: q_true = exp(δθ) ⊗ q) and
δb (3, rad/s, the gyro offset error in board axes). F = [[I, −R·T], [0, I]], Q = diag(σ_θ²T, σ_b²T).
The offset estimate is held within ±gyro_offset_max_dps per axis; while the bound acts, the state says
so (`KalmanState.offset_limit_reason`).
Measurements (each used only when accepted):
  * tilt (2 rows, H = [I₂ 0]): the rotation taking the measured up direction R·a/|a| to +z. In the
    6-DOF filter these rows correct neither the heading nor the offset about the vertical, which tilt
    cannot observe (`kalman_offset.tilt_gain_map`). With a filter's lag model on (kalman6_lag_lpf_s,
    kalman9_lag_lpf_s > 0) the rows also read the offset, H = [I₂ L], L = (A − LP[A]) the low-pass's lag
    on the attitude integrated over the periods (≈ τ·R): the low-passed vector shows an offset error
    late, and without L that late error is taken for a tilt error (`kalman_lag`);
  * heading (1 row, 9-DOF only, H = [0 0 1 0]): the angle of the horizontal part of R·m from north.
    The magnetometer corrects heading only, so a magnetic disturbance never tilts the estimate;
  * gyro offset at rest (3 rows, H = [0 I]): the mean gyro reading when the board is still.

Disturbances (beyond V7, whose only defence is noise inflation):
  * linear acceleration: the specific force is low-passed in the global frame, where linear
    acceleration averages out (VQF), and V7's variance inflation with (|a| − 1 g)² is kept; a
    low-passed vector with ||a| − 1 g| above `accel_reject_g` or a tilt innovation above
    `accel_gate_deg` is rejected and the filter coasts on the gyro; after `accel_recovery_s` of
    continuous rejection it accepts again;
  * magnetic disturbance: `kalman_mag.MagneticGate` compares the field's magnitude and dip with a
    tracked reference and skips the heading update while they are off (coast on the gyro).

Every output `Orientation` carries the state after the last period as typed values: `Flags`,
`KalmanState`, the gyro offset and (9-DOF) the `MagStatus` (studio/estimator_state.py). The tuning is
`KalmanParams` (kalman_params.py).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from studio.estimator_state import Flags, KalmanState, MagStatus
from studio.fusion import frames, kalman_batch, kalman_periods
from studio.fusion.constructions import tilt_matrix
from studio.fusion.error_state import ErrorStateFilter
from studio.fusion.estimator import BatchResult, ClockParams, Estimator
from studio.fusion.kalman_lag import LAG_STATES, lag_rotate, lag_step, time_constants
from studio.fusion.kalman_mag import MagneticGate, heading_agrees, predicted_heading_var
from studio.fusion.kalman_offset import (bounded, limit_reason, motion_step, motion_variance, new_tilt_gain_map,
                                         offset_share, tilt_gain_map)
from studio.fusion.kalman_periods import COMPILED_MIN_PERIODS, Block  # noqa: F401 (importable from here)
from studio.fusion.kalman_params import KalmanParams
from studio.fusion.lowpass import butterworth2_coeffs, butterworth2_steady, butterworth2_step
from studio.fusion.tilt_stage import TiltStage
from studio.rotations import (IDENTITY, Quat, cross3, dot3, mat_vec, quat_conj, quat_from_nxp_matrix,
                               quat_from_rotvec, quat_mul, quat_normalise, quat_to_matrix, sq_dist3, unit3)
from studio.samples import Orientation, Sample

_RAD = math.pi / 180.0
_DEG = 180.0 / math.pi


class KalmanCore:
    """The filter state and the once-per-fusion-period predict/update/feedback (frame-free: board, ENU)."""

    def __init__(self, use_mag: bool, params: KalmanParams) -> None:
        self.use_mag = use_mag
        self.p = params
        self.kf = ErrorStateFilter(6)
        self.mag = MagneticGate(params)
        # F is kept between periods (np.eye and block assignment cost as much as the 6×6 products);
        # the filter keeps no reference to it, so rewriting it in place is safe
        self._F = np.eye(6)  # only the upper right block (−M·T) changes, rewritten every period
        sq = (params.gyro_noise_dps_rthz * _RAD) ** 2
        sb = (params.gyro_offset_rw_dps_rts * _RAD) ** 2
        self._q_rate = np.diag([sq, sq, sq, sb, sb, sb])  # Q = q_rate·T: the zeros stay exact zeros
        self._tilt_map = new_tilt_gain_map()
        self._accel_noise_g = params.accel_noise_9d_g if use_mag else params.accel_noise_g
        self._motion_inflation = params.accel_motion_inflation_9d if use_mag else 0.0  # kalman9's alone
        # the tilt lag model (`kalman_lag`): this filter's τ, the low-pass's τ, the tilt rows' offset block
        self.lag_s, self.lpf_s = time_constants(params, use_mag)
        self._lag_block = np.zeros((2, 6))
        self.reset()

    def reset(self) -> None:
        self.initialised = False
        self.q: Quat = IDENTITY
        self.b = (0.0, 0.0, 0.0)  # gyro offset, rad/s, board axes
        self.kf.reset(np.eye(6))
        self.accel_rejected = False
        self.accel_rejected_s = 0.0
        self.mag.reset()
        self.t_s = math.nan  # time of the last period's close
        self.at_rest = False
        self.rest_s = 0.0
        self.lp_gyr: tuple[float, float, float] | None = None
        self.lp_acc: tuple[float, float, float] | None = None
        self.acc_glob: tuple[float, float, float] | None = None  # the low-pass output, None before its first input
        self.motion_g2 = math.nan  # the motion measure (`kalman_offset.motion_step`), NaN before a reading
        self.lp_z1 = self.lp_z2 = (0.0, 0.0, 0.0)
        self.lp_coeffs: tuple[float, ...] | None = None
        self.lag_z = [0.0] * LAG_STATES
        self.lag_h = [0.0] * 9  # the low-passed tilt's lag matrix (global axis × board axis, s)
        self.tilt_err_rad = 0.0
        self.heading_err_rad = math.nan if not self.use_mag else 0.0
        self.last_error: tuple[float, ...] = (0.0,) * 6
        self.offset_held = ""  # board axes whose offset estimate the bound held in the last period
        self.updates = 0
        self.lock_pending = False
        self.locks = 0

    # -------------------------------------------------------------- initialisation
    def _init(self, acc, mag) -> bool:
        p = self.p
        if mag is None:
            r = tilt_matrix("Android", acc)  # board axes = Android device axes; yaw 0 (NXP Q6AG start)
            self.q = quat_from_nxp_matrix(r)
        else:
            up = unit3(acc)
            east = cross3(mag, up)
            ne = math.sqrt(dot3(east, east))
            if ne < 1e-9:
                return False
            east = (east[0] / ne, east[1] / ne, east[2] / ne)
            north = cross3(up, east)
            # rows of the board → ENU matrix are the global axes in board coordinates (NXP R, ENU)
            self.q = quat_from_nxp_matrix(tuple(zip(east, north, up)))
            h = mat_vec(quat_to_matrix(self.q), mag)
            field_ut = math.sqrt(dot3(mag, mag))
            self.mag.learn(field_ut, -math.asin(max(-1.0, min(1.0, h[2] / field_ut))))
        s_t, s_h, s_b = p.init_tilt_deg * _RAD, p.init_heading_deg * _RAD, p.init_offset_dps * _RAD
        self.kf.P = np.diag([s_t * s_t, s_t * s_t, s_h * s_h, s_b * s_b, s_b * s_b, s_b * s_b])
        self.initialised = True
        return True

    def lock_to_ecompass(self) -> None:
        """Sets the orientation and the field reference from the next period's eCompass solution.

        NXP's Q9 does this once, when the first valid magnetic calibration exists: the a-priori and the
        posterior orientation are forced to the 6-DOF eCompass. Without it, the field reference tracked
        on uncalibrated readings makes the new, calibrated field look like a disturbance, and the
        heading would coast on the gyro until the new field had been steady for `mag_new_field_s`.
        The gyro offset estimate and its covariance are kept.
        """
        if self.use_mag and self.initialised:
            self.lock_pending = True

    def _lock(self, acc, mag) -> None:
        # a calibration changes the heading only: the eCompass takes the filter's own up, not the period's reading
        # (degrees off on a walking phone: 13.8° after the lock on tyrex's Jakob_Nexus5_NoDist_BackPocket, 7.0°
        # on Android's input); the tilt's covariance, the offset and the low-pass (turned) are kept
        q0, b, P0 = self.q, self.b, self.kf.P.copy()
        if not self._init(quat_to_matrix(q0)[2], mag):
            return
        P0[2, :], P0[:, 2], P0[2, 2] = 0.0, 0.0, self.kf.P[2, 2]
        self.kf.P = P0
        self.b = b
        self._turn_low_pass(quat_to_matrix(quat_mul(self.q, quat_conj(q0))))
        self.accel_rejected, self.accel_rejected_s = False, 0.0
        self.lock_pending = False
        self.locks += 1

    # -------------------------------------------------------------- one fusion period
    def propagated(self, gyro_delta: Quat, tau_s: float) -> Quat:
        """The orientation after a gyro rotation gyro_delta over tau_s, with the offset estimate taken off."""
        b = self.b
        corr = quat_from_rotvec(-b[0] * tau_s, -b[1] * tau_s, -b[2] * tau_s)
        return quat_normalise(quat_mul(quat_mul(self.q, gyro_delta), corr))

    def close_block(self, blk: Block) -> None:
        """One fusion period: gyro propagation, Kalman predict over the period, measurement updates, feedback."""
        self.t_s = blk.t_s
        if self.initialised:
            self.q = self.propagated(blk.gyro_delta, blk.tau_s)
        # the means are in the period's start frame; the filter compares them with the attitude at the close.
        # Comparing the plain mean instead lags it by half a period: 3.8° of heading at 300 °/s and 40 Hz,
        # which cost 0.5° total RMSE on BROAD's fast trials
        back = quat_to_matrix(quat_conj(blk.gyro_delta))
        acc = None if blk.accel_g is None else mat_vec(back, blk.accel_g)
        mag = None if blk.mag_ut is None or not self.use_mag else mat_vec(back, blk.mag_ut)
        if not self.initialised:
            if blk.gyro_seen and acc is not None and (mag is not None or not self.use_mag):
                self._init(acc, mag)
            return
        if self.lock_pending and acc is not None and mag is not None:
            self._lock(acc, mag)
            return
        p = self.p
        T = blk.tau_s
        m = quat_to_matrix(self.q)
        # the accepted measurements, stacked: each selects state components (H rows are unit rows)
        idx: list[int] = []
        z: list[float] = []
        rvar: list[float] = []
        self._rest(blk, acc, T)
        g = blk.gyro_dps
        if self.at_rest and g is not None:
            b = self.b
            v = (p.rest_offset_noise_dps * _RAD) ** 2
            idx += (3, 4, 5)
            z += (g[0] * _RAD - b[0], g[1] * _RAD - b[1], g[2] * _RAD - b[2])
            rvar += (v, v, v)
        if acc is not None:
            self.motion_g2 = motion_step(self.motion_g2, dot3(acc, acc), T, p.accel_lpf_s)
        tilt_rows = self._accel_rows(acc, m, T) if acc is not None else None
        gain_map = coupling = None
        if tilt_rows is not None and not self.use_mag:
            # kalman6: tilt leaves what it cannot see alone, and the offset learns from it only in the
            # share linear acceleration leaves (`kalman_offset.offset_share`)
            share = offset_share(self.motion_g2, p.offset_motion_g, p.offset_motion_min_share)
            gain_map = ((len(idx), len(idx) + 1), tilt_gain_map(self._tilt_map, m[2], share))
        if tilt_rows is not None and self.lag_s > 0.0:
            h = self.lag_h
            self._lag_block[:, 3:] = (h[0:3], h[3:6])
            coupling = ((len(idx), len(idx) + 1), self._lag_block)
        for r in (tilt_rows, self._mag_rows(mag, m, T) if mag is not None else None):
            if r is not None:
                idx += r[0]
                z += r[1]
                rvar += r[2]
        # predict: the gyro offset error rotates into an orientation error, F = [[I, −M·T], [0, I]]
        F = self._F
        nt = -T
        m0, m1, m2 = m
        F[0:3, 3:6] = ((nt * m0[0], nt * m0[1], nt * m0[2]), (nt * m1[0], nt * m1[1], nt * m1[2]),
                       (nt * m2[0], nt * m2[1], nt * m2[2]))
        # a refused (singular) period is counted by the filter, which keeps its last finite state
        if self.kf.step(F, self._q_rate * T, tuple(idx), z, rvar, gain_map, coupling) and idx:
            self.updates += 1
        self._feedback()

    def _accel_rows(self, acc, m, T):
        p = self.p
        ag = mat_vec(m, acc)
        if self.lpf_s > 0.0:
            first = self.acc_glob is None
            ag = self._low_pass(ag, T)
            if self.lag_s > 0.0:
                self._lag(m, T, first)
        n = math.sqrt(dot3(ag, ag))
        if n < 1e-6:
            return None
        u = (ag[0] / n, ag[1] / n, ag[2] / n)
        s = math.hypot(u[0], u[1])
        ang = math.atan2(s, u[2])
        self.tilt_err_rad = ang
        dev = abs(n - 1.0)
        # the low-passed vector, not the raw reading, is gated: gating the raw norm as well cost
        # 0.3° total RMSE on BROAD (fast motion rejects almost every reading)
        reject = dev > p.accel_reject_g or ang > p.accel_gate_deg * _RAD
        if reject and self.accel_rejected_s + T <= p.accel_recovery_s:
            self.accel_rejected = True
            self.accel_rejected_s += T
            return None
        self.accel_rejected = False
        self.accel_rejected_s = 0.0
        k = ang / s if s > 1e-12 else 1.0
        v = (self._accel_noise_g ** 2 + p.accel_inflation * dev * dev
             + motion_variance(self.motion_g2, self._motion_inflation))
        return ((0, 1), (u[1] * k, -u[0] * k), (v, v))

    def _low_pass(self, x, T):
        """One step of VQF's low-pass of the global-frame specific force: second-order Butterworth, cut-off
        √2/(2π·τ), τ = accel_lpf_s or the filter's lag model τ (`lpf_s`), direct form II transposed; it
        starts in the steady state of its first input.

        Second order, not first: a first-order low-pass lets shaking through at 1/(2π·f·τ), a second-order
        one at its square, and shaking that gets through is a tilt error (BROAD's fast translation:
        inclination RMSE 1.27° with a first-order 2 s low-pass, 0.59° with this one).
        """
        if T <= 0.0:
            # a period without time (the clock went backwards): nothing to filter over, the output stays
            return x if self.acc_glob is None else self.acc_glob
        fc_t = T * math.sqrt(2.0) / (2.0 * math.pi * self.lpf_s)  # cut-off × period
        if not fc_t < 0.45:
            # the cut-off is at or past the period's Nyquist rate (a tiny τ or a long period): the filter
            # would be unstable there, and it could not remove anything anyway. Pass the reading through;
            # the next period starts the filter afresh, in the steady state of its input
            self.acc_glob = None
            return x
        c = self.lp_coeffs
        if c is None or c[0] != T:
            c = self.lp_coeffs = butterworth2_coeffs(T, fc_t)
        if self.acc_glob is None:
            self.lp_z1, self.lp_z2 = butterworth2_steady(x, c)
        y, self.lp_z1, self.lp_z2 = butterworth2_step(c, x, self.lp_z1, self.lp_z2)
        self.acc_glob = y
        return y

    def _lag(self, m, T, first) -> None:
        """The tilt rows' lag after this period's low-pass step (`kalman_lag.lag_step`): none while the
        low-pass passes the reading through; unchanged when it did not step (a period without time)."""
        if self.acc_glob is None:
            self.lag_h = [0.0] * 9
        elif T > 0.0:
            _, b0, _, a1, a2 = self.lp_coeffs
            lag_step(self.lag_z, m, T, b0, a1, a2, first, self.lag_h)

    def _mag_rows(self, mag, m, T):
        p = self.p
        norm = math.sqrt(dot3(mag, mag))
        if norm < 1e-6:
            return None
        h = mat_vec(m, mag)
        gate = self.mag
        hh = math.hypot(h[0], h[1])
        z = math.atan2(h[0], h[1])
        # a field back after a disturbance whose heading is far from what the filter expects is not the learned one
        agrees = (p.mag_innovation_sigmas <= 0.0 or not gate.rejected or hh < 0.05 * norm or heading_agrees(
            z, predicted_heading_var(self.kf.P, m[2], T, self._q_rate[2, 2]), p.mag_noise_deg, p.mag_innovation_sigmas))
        forced = gate.judge(norm, -math.asin(max(-1.0, min(1.0, h[2] / norm))), T, self.t_s, self.turn_rate_dps,
                            agrees)
        if forced is None:
            return None
        if hh < 0.05 * norm:
            return None
        self.heading_err_rad = z
        rel = (norm - gate.field_ut) / gate.field_ut
        v = (p.mag_noise_deg * _RAD) ** 2 + p.mag_inflation * rel * rel
        if forced:
            v *= p.mag_coast_inflation ** 2
        return ((2,), (z,), (v,))

    def turn_rate_dps(self) -> float:
        """The board's turn rate (°/s): the 0.5 s low-passed gyro rate of the rest detector, offset removed."""
        lg = self.lp_gyr
        if lg is None:
            return 0.0
        b = self.b
        # products, not ** 2: an absurd but finite reading then gives inf instead of raising
        w = (lg[0] - b[0] * _DEG, lg[1] - b[1] * _DEG, lg[2] - b[2] * _DEG)
        return math.sqrt(dot3(w, w))

    def _rest(self, blk: Block, acc, T) -> None:
        p = self.p
        g = blk.gyro_dps
        if g is None or acc is None:
            self.at_rest = False
            self.rest_s = 0.0
            return
        if self.lp_gyr is None:
            self.lp_gyr, self.lp_acc = g, acc
        a = min(1.0, T / 0.5)
        lg, la = self.lp_gyr, self.lp_acc
        # written out per axis: generator expressions over range(3) cost more than the arithmetic
        self.lp_gyr = lg = (lg[0] + a * (g[0] - lg[0]), lg[1] + a * (g[1] - lg[1]), lg[2] + a * (g[2] - lg[2]))
        self.lp_acc = la = (la[0] + a * (acc[0] - la[0]), la[1] + a * (acc[1] - la[1]),
                             la[2] + a * (acc[2] - la[2]))
        # products, not ** 2: a finite but absurd reading (1e200) then gives inf, where float ** raises
        dg = sq_dist3(g, lg)
        da = sq_dist3(acc, la)
        still = (dg < p.rest_gyro_dps ** 2 and da < p.rest_accel_g ** 2
                 and dot3(g, g) < p.gyro_offset_max_dps ** 2)
        self.rest_s = self.rest_s + T if still else 0.0
        self.at_rest = self.rest_s >= p.rest_time_s

    def _feedback(self) -> None:
        e = self.kf.take_error()  # and the error state is zero again
        dq = quat_from_rotvec(e[0], e[1], e[2])
        self.q = quat_normalise(quat_mul(dq, self.q))
        self._turn_low_pass(quat_to_matrix(dq))
        lim = self.p.gyro_offset_max_dps * _RAD
        b = self.b
        self.b, self.offset_held = bounded((b[0] + e[3], b[1] + e[4], b[2] + e[5]), lim)
        self.last_error = tuple(e)

    def _turn_low_pass(self, r) -> None:
        """Moves the low-passed global vector and the filter's states (sums of past inputs and outputs, all in
        the old estimate's frame) with the correction r (3×3)."""
        if self.acc_glob is not None:
            self.acc_glob = mat_vec(r, self.acc_glob)
            self.lp_z1, self.lp_z2 = mat_vec(r, self.lp_z1), mat_vec(r, self.lp_z2)
            if self.lag_s > 0.0:
                lag_rotate(self.lag_z, r)

    def mag_status(self) -> MagStatus | None:
        """The magnetometer's use for the heading after the last period (None for the 6-DOF filter)."""
        return self.mag.status(self.turn_rate_dps()) if self.use_mag else None

    def flags(self, turn_rate_dps: float) -> Flags:
        """What the filter is doing after the last period (at rest, accelerometer rejected, turning fast)."""
        return Flags(at_rest=self.at_rest, accel_rejected=self.accel_rejected,
                     fast_rotation=turn_rate_dps >= self.p.fast_rotation_dps)

    def kalman_state(self, turn_rate_dps: float) -> KalmanState:
        """The filter's internals after the last period, board axes and ENU (docs/fusion.md)."""
        P = self.kf.P
        e = self.last_error
        return KalmanState(
            error_deg=(e[0] * _DEG, e[1] * _DEG, e[2] * _DEG),
            offset_error_dps=(e[3] * _DEG, e[4] * _DEG, e[5] * _DEG),
            sigma_deg=tuple(math.sqrt(max(0.0, P[i, i])) * _DEG for i in range(3)),
            refused_steps=self.kf.singular_updates, tilt_innovation_deg=self.tilt_err_rad * _DEG,
            heading_innovation_deg=self.heading_err_rad * _DEG, accel_rejected_s=self.accel_rejected_s,
            turn_rate_dps=turn_rate_dps, orientation_locks=self.locks,
            offset_limit_reason=limit_reason(self.offset_held, self.p.gyro_offset_max_dps))


class KalmanEstimator(Estimator):
    """Drives KalmanCore: `update` builds the fusion periods sample by sample, `update_batch` all at once."""

    has_gyro_offset = True
    use_mag = True

    def __init__(self, frame: str = "NED", params: KalmanParams | None = None,
                 clock: ClockParams | None = None, compiled: bool | None = None) -> None:
        self.params = params or KalmanParams()
        self.compiled = compiled
        """Whether `update_batch` runs the fusion periods in the compiled kernel: True always (when numba is
        installed), False never (`close_block` for each), None from `COMPILED_MIN_PERIODS` periods on."""
        self.core = KalmanCore(self.use_mag, self.params)
        super().__init__(frame, clock)
        self._reset_live()

    def reset(self) -> None:
        super().reset()
        self.core.reset()
        self._reset_live()

    def _reset_live(self) -> None:
        self._t0: float | None = None
        self._k_prev = 0
        self._rate = None  # held gyro rate, rad/s
        self._gyro_seen = False
        self._new_block()
        self._state: dict[str, Any] = {}  # the Orientation's typed fields after the last close
        self._stage = TiltStage.of_filter(self.params, self.use_mag)

    def _new_block(self) -> None:
        self._D: Quat = IDENTITY
        self._tau = 0.0
        self._acc = [0.0, 0.0, 0.0]
        self._acc_n = 0
        self._mag = [0.0, 0.0, 0.0]
        self._mag_n = 0
        self._gyr = [0.0, 0.0, 0.0]
        self._gyr_n = 0

    @property
    def gyro_offset_dps(self) -> tuple[float, float, float]:
        b = self.core.b
        return frames.device_vec(self.frame, (b[0] * _DEG, b[1] * _DEG, b[2] * _DEG))

    def _refresh_state(self) -> None:
        """After a close: the Orientation's typed state, vectors in the frame's axes (device axes for rates,
        its global axes for errors), worded once for every sample up to the next close."""
        core = self.core
        rate = core.turn_rate_dps()
        ks = core.kalman_state(rate)
        if self.frame == "NED":
            ned = frames.device_vec
            ks = replace(ks, error_deg=ned("NED", ks.error_deg), offset_error_dps=ned("NED", ks.offset_error_dps),
                         sigma_deg=ned("NED", ks.sigma_deg))
        self._state = {"flags": core.flags(rate), "kalman": ks, "mag_status": core.mag_status(),
                       "gyro_offset_dps": self.gyro_offset_dps}

    def magnetic_calibration_changed(self) -> None:
        """The next fusion period re-locks the orientation to the eCompass (`KalmanCore.lock_to_ecompass`)."""
        # this period's readings so far had the old calibration: the lock must see only the new one
        self._mag = [0.0, 0.0, 0.0]
        self._mag_n = 0
        self.core.lock_to_ecompass()

    def update(self, sample: Sample) -> Orientation | None:
        screened = self._screened(sample, self.use_mag)
        if screened is None:
            return None
        t, dt, acc, gyr, mag = screened
        if self._t0 is None:
            self._t0 = t
        if gyr is not None:
            self._rate = (gyr[0] * _RAD, gyr[1] * _RAD, gyr[2] * _RAD)
            self._gyro_seen = True
            self._gyr[0] += gyr[0]; self._gyr[1] += gyr[1]; self._gyr[2] += gyr[2]
            self._gyr_n += 1
        if self._rate is not None and dt > 0.0:
            w = self._rate
            self._D = quat_mul(self._D, quat_from_rotvec(w[0] * dt, w[1] * dt, w[2] * dt))
        self._tau += dt
        # each reading is summed in the period's start frame (turned by the gyro rotation up to it), so that
        # the period's mean is what one attitude saw; close_block turns it into the frame at the close
        d = quat_to_matrix(self._D) if acc is not None or mag is not None else None
        if acc is not None:
            a = mat_vec(d, acc)
            self._acc[0] += a[0]; self._acc[1] += a[1]; self._acc[2] += a[2]
            self._acc_n += 1
        if mag is not None:
            h = mat_vec(d, mag)
            self._mag[0] += h[0]; self._mag[1] += h[1]; self._mag[2] += h[2]
            self._mag_n += 1
        k = math.floor((t - self._t0) * self.params.fusion_hz)
        core = self.core
        if k != self._k_prev:
            self._k_prev = k
            core.close_block(Block(t, self._tau, _mean(self._acc, self._acc_n), _mean(self._mag, self._mag_n),
                                   _mean(self._gyr, self._gyr_n), self._gyro_seen, self._D))
            self._new_block()
            if core.initialised:
                self._refresh_state()
            q = core.q
        elif core.initialised:
            q = core.propagated(self._D, self._tau)
        else:
            return None
        if not core.initialised:
            return None
        q = self._stage.follow(dt, acc, self._rate, core.b, q)
        return self._orientation(t, frames.frame_quat_from_enu(self.frame, q), **self._state)

    def update_batch(self, t_s, accel_g=None, gyro_dps=None, mag_ut=None, pressure_pa=None,
                     temperature_c=None, relock_rows=None) -> BatchResult:
        """`update` over arrays (NaN rows = no reading), the per-sample work vectorised (`kalman_batch`), the
        periods run by `kalman_periods.close_periods`. The live state is left where the batch ended, so
        `update()` continues from there; continuing a live run takes the per-sample path itself.
        relock_rows: rows before which the magnetic calibration changed (`magnetic_calibration_changed`).
        """
        t_all = np.asarray(t_s, dtype=float)
        n_all = len(t_all)
        quat_out = np.full((n_all, 4), np.nan)
        ang_out = np.full((n_all, 4), np.nan)
        off_out = np.full((n_all, 3), np.nan)
        if n_all == 0:
            return BatchResult(t_all, quat_out, ang_out, off_out)
        mag_ut = mag_ut if self.use_mag else None
        if self.clock.t_s is not None or self.core.initialised:
            return super().update_batch(t_all, accel_g, gyro_dps, mag_ut, relock_rows=relock_rows)
        valid = np.isfinite(t_all)
        self.dropped["time"] += int(n_all - valid.sum())
        rows = np.nonzero(valid)[0]
        t = t_all[rows]
        if len(t) == 0:
            return BatchResult(t_all, quat_out, ang_out, off_out)
        readings = {}
        for key, a in (("accel", accel_g), ("mag", mag_ut), ("gyro", gyro_dps)):
            values, ok = self._screened_arrays(a, key, n_all)
            readings[key] = (values[rows], ok[rows])
        relock, late = kalman_batch.timed_rows(rows, relock_rows)
        dt = self._batch_steps(t)
        per = kalman_batch.fusion_periods(t, dt, readings, self.params.fusion_hz, relock)
        q_close, b_close, gate_out = kalman_periods.close_periods(self.core, per, self.compiled)
        stage = self._stage.over(dt, readings["accel"], readings["gyro"], self.compiled)
        q, ang, off = kalman_batch.row_outputs(per, q_close, b_close, self.frame, stage)
        quat_out[rows], ang_out[rows], off_out[rows] = q, ang, off
        status = kalman_periods.status_columns(per, gate_out, self.params, rows, n_all) if self.use_mag else None
        columns = {"mag_disturbed": status.disturbed} if status is not None else {}
        self._resume_after_batch(float(t[0]), per)
        if late:
            self.magnetic_calibration_changed()
        return BatchResult(t_all, quat_out, ang_out, off_out, columns, status)

    def _resume_after_batch(self, t0_s: float, per: kalman_batch.Periods) -> None:
        """The live per-sample state as if `update()` had seen the batch: `update()` continues from it."""
        self._t0 = t0_s
        self._k_prev = per.grid_index
        self._rate = per.rate_rad_s
        self._gyro_seen = per.rate_rad_s is not None
        self._new_block()
        if per.open_rows:
            self._D = tuple(per.gyro_delta[-1].tolist())
            self._tau = float(per.tau_s[-1])
            self._acc, self._acc_n = per.open_sums["accel"]
            self._mag, self._mag_n = per.open_sums["mag"]
            self._gyr, self._gyr_n = per.open_sums["gyro"]
        if self.core.initialised:
            self._refresh_state()


class Kalman6(KalmanEstimator):
    """Accelerometer + gyro (NXP Q6AG): tilt is absolute, heading drifts with the gyro."""

    name = "kalman6"
    use_mag = False


class Kalman9(KalmanEstimator):
    """Accelerometer + magnetometer + gyro (NXP Q9)."""

    name = "kalman9"
    use_mag = True


def _mean(s, n):
    return (s[0] / n, s[1] / n, s[2] / n) if n else None


__all__ = ["Block", "Kalman6", "Kalman9", "KalmanCore", "KalmanEstimator", "KalmanParams", "MagneticGate"]
