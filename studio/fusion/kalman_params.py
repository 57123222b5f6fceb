"""The Kalman filters' tuning: one frozen set of parameters for every board and trial (units in the names)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class KalmanParams:
    """Tuning of the indirect Kalman filters; one set for every board and trial (units in the names).

    fusion_hz: rate of the Kalman update, default 40 Hz (NXP FUSION_HZ). The gyro is integrated at
      every sample regardless. Raising it costs CPU for little accuracy; below the sample rate each
      sample is its own fusion period.
    gyro_noise_dps_rthz: orientation process noise σ_θ (°/s/√Hz, gyro noise plus model error), 0.12.
      Raising it trusts the accelerometer and magnetometer more (faster, noisier).
    gyro_offset_rw_dps_rts: gyro offset random walk σ_b (°/s/√s), 0.001. Raising it tracks a drifting
      offset faster but lets motion leak into the offset.
    accel_lpf_s: time constant τ of the low-pass applied to the specific force rotated into the global
      frame (VQF's idea and VQF's filter: linear acceleration averages out there, gravity does not;
      second-order Butterworth, cut-off √2/(2π·τ)), default 1.5 s; 0 uses each period's reading
      directly. Raising it rejects long accelerations better but lets gyro drift build up for longer
      before the tilt sees it.
    accel_noise_g: kalman6's accelerometer (tilt) noise floor in g (≈ rad), 0.015 (formerly 0.0075). Raising it
      slows the tilt correction (less sensitive to linear acceleration, more gyro drift). Chosen with
      offset_motion_min_share in the folds of benchmarks/phone_cv.py (12 of 13 pick 0.015 with the floor
      0.0075): the tilt follows a walk's or a hand's pushes less (BROAD's translation trials 1.17° → 1.13°)
      and the larger floor still learns the offset in motion (docs/fusion.md).
    accel_noise_9d_g: the same floor for kalman9, default 0.0075 (accel_noise_g's until kalman6 took 0.015).
      A field of its own because the two filters want different ones on a walking phone; chosen in the folds of
      benchmarks/phone_cv.py among 0.0075, 0.03, 0.06 together with kalman9_lag_lpf_s and
      mag_innovation_sigmas. Without the tilt lag model the folds picked 0.03 (a slower tilt correction
      taught the gyro offset less from a walk's accelerations); with the lag model every fold picks
      0.0075: tyrex clean 4.76°, disturbed 9.62°, BROAD 2.20° held out (VQF 9D 4.18°, 9.59°, 2.86°;
      docs/fusion.md).
    accel_inflation: V7's linear-acceleration inflation, variance += k·(|a| − 1 g)² of the low-passed
      vector, default 3 (V7's). The low-pass averages shaking out; only the inflation sees a long push
      in one direction: 0.6 g for 1.5 s leans the estimate 3.3° with it, 9.9° without it, and 6.1° for
      VQF on the same samples (tests/test_fusion_algorithms.py). On BROAD it costs 0.01° total RMSE.
    accel_motion_inflation_9d: kalman9's tilt variance for motion, variance += k·a² (g² ≈ rad²), a² the
      motion measure of offset_motion_g (the low-passed mean square of |a| − 1 g of each period's reading),
      default 0 (off). On a walking phone it keeps the tilt rows from taking the walk's accelerations for a
      tilt error and a gyro offset (tyrex clean 4.76° → 3.90° at k = 1, VQF 9D 4.18°), but BROAD's
      hand-moved trials lose the tilt correction in motion (2.20° → 4.76°), so the folds of
      benchmarks/phone_cv.py (k = 0.3, 1, 3 with mag_noise_deg 24, 28° and mag_ref_tau_s 9, 20 s) pick 0 in
      all 13 (docs/fusion.md).
    accel_reject_g: reject the accelerometer when ||a| − 1 g| exceeds this, default 0.15 g.
    accel_gate_deg: reject when the tilt innovation exceeds this, default 10°.
    accel_recovery_s: continuous rejection after which the accelerometer is used again, default 2 s.
    mag_noise_deg: heading noise floor (°), 24 (formerly 12). Raising it slows the heading correction:
      a phone's field swings with its calibration residual and the disturbed fields that pass the gate
      move the heading less. Chosen with the field gate below.
    mag_inflation: V7-style inflation, variance (rad²) += k·((|B| − B_ref)/B_ref)², default 20.
    mag_norm_tol: relative deviation of |B| from the reference beyond which the field is disturbed,
      0.1 (VQF's; formerly 0.05). A calibration residual shows as a |B| that varies with the attitude:
      on a phone (tyrex's Nexus 5 with Android's hard-iron estimate) |B| swings by 5–10 % in a clean
      area, and 0.05 held the heading on the gyro for half of a walk or more while the offset drifted.
      (mag_noise_deg, mag_norm_tol, mag_dip_tol_deg) = (24°, 0.1, 10°) was picked in all 13 folds of
      benchmarks/phone_cv.py against the former (12°, 0.05, 8°): tyrex clean 6.04° → 5.79°, disturbed
      14.98° → 10.95°, BROAD 1.90° → 2.19° (VQF 9D 4.18°, 9.59°, 2.86°; docs/fusion.md).
    mag_dip_tol_deg: deviation of the dip angle beyond which the field is disturbed, default 10° (VQF's;
      chosen with mag_norm_tol, formerly 8°).
    mag_ref_tau_s: time constant of the reference (field, inclination) tracking, default 20 s.
    mag_new_field_s: steady time after which a new field becomes the reference, default 20 s.
    mag_new_field_min_dps: that time counts only while the board turns at least this fast
      (`turn_rate_dps`), default 20 °/s (VQF's magNewMinGyr): a field that keeps its |B| and dip
      through rotation is homogeneous, one seen only at rest may be a magnet beside the board.
    mag_first_field_s: until the field has fitted the reference for this long since it was learnt (from
      one reading, at the start or a lock), a steady new field replaces it after this long of turning
      instead of mag_new_field_s, default 5 s (VQF's magNewFirstTime): the first reading may itself be
      disturbed (tyrex's Guillaume_Nexus5_Dist_Phoning starts so: the heading coasted for 88 s).
    mag_innovation_sigmas: a field that keeps the learned |B| and dip but whose heading innovation
      exceeds this many σ of it, σ² = mag_noise_deg² + the heading's own variance, counts as disturbed;
      checked only while the heading is held (a field coming back), default 3. A disturbed field
      sweeping between two others passes the |B| and dip gate for a period or two: on tyrex's
      Guillaume_Nexus5_Dist_Phoning at 25 s it did, 18 s into a coast (heading σ 4.6°), with
      innovations of −150°, and turned the heading 15° the wrong way for the next 20 s. A
      field that holds while the board turns still becomes the reference after mag_new_field_s (or
      mag_first_field_s) and the forced corrections after mag_max_coast_s still come, so a heading that
      is really wrong is corrected that way.
    mag_max_coast_s: longest heading coast before correcting with inflated noise, default 60 s.
    mag_coast_inflation: noise factor (on σ) for those forced corrections, default 3.
    fast_rotation_dps: turn rate (0.5 s low-passed, offset removed) from which the state reports fast
      rotation (`fast_rotation`, and in the magnetometer's rejection reason), default 180 °/s. On
      BROAD's fast turns (300–600 °/s) |B| reads about 5 % above the field learned at rest, so the heading
      coasts through much of them; the reason then says the board is turning fast, which is why.
    rest_gyro_dps, rest_accel_g: motion thresholds of the rest detector (deviation of each fusion
      period's mean from its 0.5 s low-pass), defaults 2 °/s and 0.04 g.
    rest_time_s: stillness needed before the gyro offset is measured directly, default 1.5 s.
    rest_offset_noise_dps: noise of that offset measurement, default 0.05 °/s.
    gyro_offset_max_dps: bound on the offset estimate, per board axis, default 7 °/s (NXP's clamp; the
      zero-rate offset a MEMS gyro is specified for is of that order, e.g. ±5 °/s for InvenSense's
      MPU-6500 family). While it holds the estimate, `KalmanState.offset_limit_reason` says so.
    init_tilt_deg, init_heading_deg, init_offset_dps: initial error σ, defaults 5°, 10°, 0.5 °/s. The
      offset's is the prior of how far a board's offset may be from 0 before the filter has seen it at
      rest (where it is measured directly). A narrow prior (0.05 °/s) would hold a walking phone's offset
      too, but a board with an uncompensated 1 °/s offset that never rests then needs far longer than
      12 s to learn it (tests/test_broad_cv.py's end-to-end trial needs ≥ 0.2 °/s), so 0.5 stays and
      offset_motion_g does that job (docs/fusion.md).
    offset_motion_g: kalman6's motion share, default 0.005 g. The tilt rows correct the gyro offset only
      in the share 1 / (1 + a²/offset_motion_g²), a² the mean square of |a| − 1 g of each period's mean
      reading (a lower bound of the linear acceleration), low-passed over accel_lpf_s. Linear acceleration
      reads as a tilt error for seconds (a swinging arm's centripetal pull, a gait's lean) and taught a
      walking phone's offset 1–3 °/s against a true ≈ 0; at rest or turning without pushes (a ≈ the
      accelerometer's noise, ≈ 1 mg) the share stays near 1. 0 turns it off. Chosen in the folds of
      benchmarks/phone_cv.py among 0, 0.005, 0.01 g. kalman9 keeps the full share: there the tilt rows
      also hold the offset against a disturbed field's heading corrections (scaling them cost tyrex's
      disturbed walks 4.6° at 0.01 g: 15.0° → 19.6°).
    offset_motion_min_share: the least share offset_motion_g leaves (kalman6; dimensionless, 0–1), default
      0.0075 (formerly 0.005, chosen with accel_noise_g 0.015 in 12 of 13 folds). A walk's 0.1–0.3 g left
      1/400–1/3600 of the correction, so a walking phone's offset was learnt
      at rest only, and how little in motion went with the square of how hard its carrier walked: tyrex's
      Guillaume wanted offset_motion_g 0.01, Jakob 0.005, and the folds split. With the floor the offset
      keeps learning in motion, 1/min_share times more slowly than with the full correction (VQF 6D too keeps
      learning it in motion with a bounded uncertainty, biasSigmaMotion): both subjects gain on every area.
      0 turns it off (the former filter). Chosen in the folds of benchmarks/phone_cv.py among 0, 0.003,
      0.005 and, with a slower tilt (accel_noise_g 0.015–0.06), 0.0075–0.03; 0.01 at accel_noise_g 0.0075
      is better on the walks but lets tests/test_phone_offset.py's carried bounce teach a true-zero offset
      0.17 °/s (0.086 °/s at 0.0075 with 0.015: what the offset learns from the tilt rows goes with their
      gain, and the slower tilt halves it; docs/fusion.md).
    kalman6_lag_lpf_s, kalman9_lag_lpf_s: each filter's tilt lag model (s); kalman6 0 (off), kalman9
      2 s. 0: the tilt rows read the accel_lpf_s low-pass as if it measured the current tilt, H = [I₂ 0]. τ > 0: that
      filter's global-frame low-pass has time constant τ instead, and its tilt rows model the low-pass's
      lag: an offset error δb shows in the low-passed vector as (A − LP[A])·δb, ≈ τ·R·δb for a board
      that does not turn, which H's offset block then reads (`kalman_lag`). The measurement noise is
      accel_noise_g² + accel_inflation·(|a_lp| − 1 g)² per period as before, from the low-passed vector
      |a_lp|: the lag, not the noise, is what the low-pass changes in the model (its error is correlated
      over τ, which the per-period noise floor does not model either way). Chosen in the folds of
      benchmarks/phone_cv.py among 0, 1.5, 2, 3 s: kalman9 2 s in all 13 folds (with accel_noise_9d_g and
      mag_innovation_sigmas in the grid: tyrex clean 5.79° → 4.76°, disturbed 10.95° → 9.62° held out,
      BROAD 2.19° → 2.20°); kalman6 stays 0 (its folds' picks held out 4.85° / 5.73° / 2.88° against
      4.78° / 5.73° / 2.90° without the lag; docs/fusion.md).
    tilt_stage_6d_s, tilt_stage_9d_s: the time constant τ (s) of each filter's output tilt stage
      (`tilt_stage`): the reported pose keeps the filter's heading and takes the inclination of a separate
      pose that integrates the gyro minus the filter's offset and relaxes toward the accelerometer with τ;
      the filter's own state is untouched. kalman6 2 s, kalman9 1.5 s; 0: off, the filter's pose as it is.
      Raising τ slows the tilt's answer to a real tilt change and lets less of a walker's acceleration in.
    tilt_stage_lpf_s: the stage's first-order low-pass of the accelerometer in its strapdown frame (s), 1.5.
      Both chosen in phone_cv's folds behind the shipped filters (benchmarks/k6out_proto.py: among τ 1.5 / 2 /
      3 / 4 s × low-pass 1.5 / 3 s and off, all 13 folds pick these); in phone_cv's own grids (phone_cv.STAGE)
      kalman9's 13 folds and 11 of kalman6's keep them: held out kalman6 tyrex clean 4.44°, disturbed 5.56°,
      BROAD 2.882°, kalman9 4.69°, 9.56°, 2.20° (docs/fusion.md, "An output tilt stage").
    tilt_stage_push_g: while the stage's low-passed specific force, seen through its inclination, is more than
      this (g) from 1 g straight up (a push its low-pass cannot average out), the stage takes the filter's
      inclination, whose accel_inflation holds such a push off; default 0.15 g, 0: never. Set by
      tests/test_fusion_algorithms.py's shove (0.6 g for 1.5 s: kalman9 leans 3.65° at 0.05–0.15 g, the
      filter's own lean, 8.86° without), not tuned on the walks: above a walk's low-passed residual, it costs
      them ≤ 0.01° (kalman6 4.09° / 5.30° against 4.08° / 5.29° without, all data).
    """

    fusion_hz: float = 40.0
    gyro_noise_dps_rthz: float = 0.12
    gyro_offset_rw_dps_rts: float = 0.001
    accel_lpf_s: float = 1.5
    accel_noise_g: float = 0.015
    accel_noise_9d_g: float = 0.0075
    accel_inflation: float = 3.0
    accel_motion_inflation_9d: float = 0.0
    accel_reject_g: float = 0.15
    accel_gate_deg: float = 10.0
    accel_recovery_s: float = 2.0
    mag_noise_deg: float = 24.0
    mag_inflation: float = 20.0
    mag_norm_tol: float = 0.1
    mag_dip_tol_deg: float = 10.0
    mag_ref_tau_s: float = 20.0
    mag_new_field_s: float = 20.0
    mag_first_field_s: float = 5.0
    mag_new_field_min_dps: float = 20.0
    mag_innovation_sigmas: float = 3.0
    mag_max_coast_s: float = 60.0
    mag_coast_inflation: float = 3.0
    fast_rotation_dps: float = 180.0
    rest_gyro_dps: float = 2.0
    rest_accel_g: float = 0.04
    rest_time_s: float = 1.5
    rest_offset_noise_dps: float = 0.05
    gyro_offset_max_dps: float = 7.0
    init_tilt_deg: float = 5.0
    init_heading_deg: float = 10.0
    init_offset_dps: float = 0.5
    offset_motion_g: float = 0.005
    offset_motion_min_share: float = 0.0075
    kalman6_lag_lpf_s: float = 0.0
    kalman9_lag_lpf_s: float = 2.0
    tilt_stage_6d_s: float = 2.0
    tilt_stage_9d_s: float = 1.5
    tilt_stage_lpf_s: float = 1.5
    tilt_stage_push_g: float = 0.15

    def __post_init__(self) -> None:
        v = self.offset_motion_min_share
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise ValueError(f"offset_motion_min_share must be a share between 0 and 1 (0: off), not {v!r}")
        for name in ("kalman6_lag_lpf_s", "kalman9_lag_lpf_s", "tilt_stage_6d_s", "tilt_stage_9d_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a time constant in seconds, ≥ 0 (0: off), not {v!r}")
        v = self.tilt_stage_lpf_s
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"tilt_stage_lpf_s must be a time constant in seconds, > 0, not {v!r}")
        v = self.tilt_stage_push_g
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"tilt_stage_push_g must be in g, ≥ 0 (0: off), not {v!r}")
