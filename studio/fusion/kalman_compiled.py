"""The Kalman filters' once-per-period step compiled with numba: `KalmanCore.close_block` over a run of fusion periods, for `update_batch`.

`update_batch` (and so `studio fuse`) spends most of its time in the sequential loop over fusion periods
(40 Hz): in Python each `close_block` costs 45–100 µs of tuple arithmetic and small numpy products. Here
the same steps, in the same order and with the same formulas, run over arrays in one compiled call:
gyro propagation, the rest detector, the accelerometer's low-pass and gate, `MagneticGate.judge`, the
error-state predict and Joseph-form update (`error_state`), the feedback. The quaternion and matrix
helpers are `studio.rotations`' own functions, compiled as they are. The Python `KalmanCore` stays
the reference and the live path (`update()`), and handles what only happens once: the start (`_init`)
and the locks to the eCompass; `pack`/`unpack` move its state in and out of the arrays.
tests/test_kalman_compiled.py checks that both give the same outputs and state on recordings.

Start-up: numba compiles `run_periods` on its first call after an install or a change (≈ 15 s of CPU)
and caches the machine code on disk (`cache=True`); a later process loads it in ≈ 0.7 s of CPU, most of
it numba's own start-up (docs/fusion.md). The cache lives in ~/.cache/sensor-fusion-studio/numba-<digest>,
the digest covering every file under studio/fusion and studio/rotations.py (`compiled`), because this
kernel carries the machine code of the helpers it imports: an edit to any of them compiles afresh, with
no `__pycache__` to delete by hand.
"""

from __future__ import annotations

import math

import numpy as np

from studio.fusion.compiled import HAS_NUMBA, jit
from studio.fusion.kalman_lag import LAG_STATES, lag_rotate, lag_step, time_constants
from studio.fusion.kalman_mag import GATE_FIGURES, heading_agrees, predicted_heading_var
from studio.fusion.kernel_linalg import finite_sum as _finite_sum, mm as _mm, spd_inverse as _spd_inverse
from studio.fusion.kalman_offset import motion_step, motion_variance, offset_share
from studio.fusion.lowpass import butterworth2_coeffs, butterworth2_steady, butterworth2_step
from studio.rotations import dot3, mat_vec, quat_conj, quat_from_rotvec, quat_mul, quat_normalise, quat_to_matrix

_RAD = math.pi / 180.0
_DEG = 180.0 / math.pi

_qmul = jit(quat_mul)
_qconj = jit(quat_conj)
_qnorm = jit(quat_normalise)
_qrotvec = jit(quat_from_rotvec)
_qmat = jit(quat_to_matrix)
_mv = jit(mat_vec)
_dot = jit(dot3)
_motion_step = jit(motion_step)
_offset_share = jit(offset_share)
_motion_variance = jit(motion_variance)
_heading_var = jit(predicted_heading_var)
_heading_agrees = jit(heading_agrees)
_lag_step = jit(lag_step)
_lag_rotate = jit(lag_rotate)
_bw_coeffs = jit(butterworth2_coeffs)
_bw_steady = jit(butterworth2_steady)
_bw_step = jit(butterworth2_step)

# ---------------------------------------------------------------- state layout (float64 vector S)
_Q, _B = 0, 4                      # orientation (4), gyro offset rad/s (3)
_ACC_REJ, _ACC_REJ_S, _T, _AT_REST, _REST_S = 7, 8, 9, 10, 11
_LPG_SET, _LPG, _LPA = 12, 13, 16  # rest detector's low-passes (set flag, gyro 3, accel 3)
_AG_SET, _AG, _Z1, _Z2 = 19, 20, 23, 26  # global-frame low-pass: output set flag, output, z1, z2
_LPC_SET, _LPC = 29, 30            # its coefficients (T, b0, b1, a1, a2)
_TILT, _HEAD, _ERR = 35, 36, 37    # innovations, last error (6)
_UPDATES, _SINGULAR = 43, 44
# the magnetic gate
_G_FIELD, _G_DIP, _G_REJ, _G_DIST_S, _G_SINCE_SET, _G_SINCE = 45, 46, 47, 48, 49, 50
_G_SEEN, _G_REJ_AT, _G_CAND_SET, _G_CAND, _G_CAND_S = 51, 53, 55, 56, 58
_HELD_XYZ = 59                     # the axes the offset bound held in the last period (3 flags)
_G_FITTED_S = 62                   # how long the field has fitted the reference since it was learnt
_MOTION = 63                       # the motion measure (`kalman_offset.motion_step`), g², NaN before a reading
_LAG_Z, _LAG_H = 64, 64 + LAG_STATES  # the tilt lag model's low-pass states and lag matrix (`kalman_lag`)
_N_STATE = _LAG_H + 9

# ---------------------------------------------------------------- parameter layout (float64 vector)
_PARAM_NAMES = ("accel_lpf_s", "accel_reject_g", "accel_gate_deg", "accel_recovery_s", "accel_noise_g",
                "accel_inflation", "mag_noise_deg", "mag_inflation", "mag_coast_inflation",
                "rest_offset_noise_dps", "rest_gyro_dps", "rest_accel_g", "gyro_offset_max_dps", "rest_time_s",
                "mag_norm_tol", "mag_dip_tol_deg", "mag_ref_tau_s", "mag_new_field_min_dps", "mag_new_field_s",
                "mag_max_coast_s", "mag_first_field_s", "offset_motion_g", "mag_innovation_sigmas",
                "offset_motion_min_share", "accel_motion_inflation_9d")
(_LPF, _REJ_G, _GATE_DEG, _RECOV, _ACC_NOISE, _ACC_INFL, _MAG_NOISE, _MAG_INFL, _COAST_INFL, _REST_NOISE,
 _REST_GYR, _REST_ACC, _OFF_MAX, _REST_TIME, _NORM_TOL, _DIP_TOL, _REF_TAU, _NEW_MIN_DPS, _NEW_S,
 _MAX_COAST, _FIRST_S, _OFF_MOTION, _INNOV_SIGMAS, _OFF_MIN_SHARE, _MOTION_INFL) = range(len(_PARAM_NAMES))
_LAG_S, _TILT_LPF = len(_PARAM_NAMES), len(_PARAM_NAMES) + 1  # `kalman_lag.time_constants`, per filter
# the per-close magnetic status figures (`MagneticGate.figures`' layout)
(_O_HELD, _O_SINCE, _O_NORM, _O_DIP, _O_FIELD, _O_REF_DIP, _O_CAND_S, _O_TURN) = range(len(GATE_FIGURES))


def params_vector(params, use_mag: bool) -> tuple[np.ndarray, np.ndarray]:
    """(the kernel's parameter vector, the process-noise rates diag(Q)/T) of a `KalmanParams`."""
    sq = (params.gyro_noise_dps_rthz * _RAD) ** 2
    sb = (params.gyro_offset_rw_dps_rts * _RAD) ** 2
    prm = np.array([float(getattr(params, n)) for n in _PARAM_NAMES] + list(time_constants(params, use_mag)))
    if use_mag:
        prm[_ACC_NOISE] = params.accel_noise_9d_g  # kalman9's own floor (`KalmanCore._accel_noise_g`)
    else:
        prm[_MOTION_INFL] = 0.0  # kalman9's alone (`KalmanCore._motion_inflation`)
    return prm, np.array([sq, sq, sq, sb, sb, sb])


def _opt3(v) -> tuple[float, float, float, float]:
    return (0.0, 0.0, 0.0, 0.0) if v is None else (1.0, *v)


def pack(core) -> tuple[np.ndarray, np.ndarray]:
    """(S, P): the state of a started `KalmanCore` (not pending a lock) as the kernel's arrays."""
    s = np.zeros(_N_STATE)
    s[_Q:_Q + 4] = core.q
    s[_B:_B + 3] = core.b
    s[_ACC_REJ], s[_ACC_REJ_S], s[_T] = core.accel_rejected, core.accel_rejected_s, core.t_s
    s[_AT_REST], s[_REST_S] = core.at_rest, core.rest_s
    s[_LPG_SET:_LPG + 3] = _opt3(core.lp_gyr)
    if core.lp_acc is not None:
        s[_LPA:_LPA + 3] = core.lp_acc
    s[_AG_SET:_AG + 3] = _opt3(core.acc_glob)
    s[_Z1:_Z1 + 3], s[_Z2:_Z2 + 3] = core.lp_z1, core.lp_z2
    if core.lp_coeffs is not None:
        s[_LPC_SET], s[_LPC:_LPC + 5] = 1.0, core.lp_coeffs
    s[_TILT], s[_HEAD], s[_ERR:_ERR + 6] = core.tilt_err_rad, core.heading_err_rad, core.last_error
    s[_UPDATES], s[_SINGULAR] = core.updates, core.kf.singular_updates
    g = core.mag
    s[_G_FIELD], s[_G_DIP], s[_G_REJ], s[_G_DIST_S] = g.field_ut, g.dip_rad, g.rejected, g.disturbed_s
    s[_G_SINCE_SET], s[_G_SINCE] = (0.0, 0.0) if g.since_s is None else (1.0, g.since_s)
    s[_G_SEEN:_G_SEEN + 2], s[_G_REJ_AT:_G_REJ_AT + 2] = g.seen, g.rejected_at
    if g.cand is not None:
        s[_G_CAND_SET], s[_G_CAND:_G_CAND + 2] = 1.0, g.cand
    s[_G_CAND_S], s[_G_FITTED_S] = g.cand_s, g.fitted_s
    s[_HELD_XYZ:_HELD_XYZ + 3] = [a in core.offset_held for a in "xyz"]
    s[_MOTION] = core.motion_g2
    s[_LAG_Z:_LAG_Z + LAG_STATES], s[_LAG_H:_LAG_H + 9] = core.lag_z, core.lag_h
    return s, np.array(core.kf.P, dtype=float)


def unpack(core, s: np.ndarray, P: np.ndarray) -> None:
    """Writes the kernel's state back into `core` (the inverse of `pack`)."""
    v = s.tolist()

    def vec(i, k=3):
        return tuple(v[i:i + k])

    def opt(flag, i, k=3):
        return vec(i, k) if v[flag] else None

    core.q, core.b = vec(_Q, 4), vec(_B)
    core.accel_rejected, core.accel_rejected_s, core.t_s = bool(v[_ACC_REJ]), v[_ACC_REJ_S], v[_T]
    core.at_rest, core.rest_s = bool(v[_AT_REST]), v[_REST_S]
    core.lp_gyr = opt(_LPG_SET, _LPG)
    core.lp_acc = vec(_LPA) if v[_LPG_SET] else None
    core.acc_glob = opt(_AG_SET, _AG)
    core.lp_z1, core.lp_z2 = vec(_Z1), vec(_Z2)
    core.lp_coeffs = opt(_LPC_SET, _LPC, 5)
    core.tilt_err_rad, core.heading_err_rad, core.last_error = v[_TILT], v[_HEAD], vec(_ERR, 6)
    core.updates, core.kf.singular_updates = int(v[_UPDATES]), int(v[_SINGULAR])
    core.kf.P = P.copy()
    g = core.mag
    g.field_ut, g.dip_rad, g.rejected, g.disturbed_s = v[_G_FIELD], v[_G_DIP], bool(v[_G_REJ]), v[_G_DIST_S]
    g.since_s = v[_G_SINCE] if v[_G_SINCE_SET] else None
    g.seen, g.rejected_at = vec(_G_SEEN, 2), vec(_G_REJ_AT, 2)
    g.cand = opt(_G_CAND_SET, _G_CAND, 2)
    g.cand_s, g.fitted_s = v[_G_CAND_S], v[_G_FITTED_S]
    core.offset_held = "".join(a for a, h in zip("xyz", v[_HELD_XYZ:_HELD_XYZ + 3]) if h)
    core.motion_g2 = v[_MOTION]
    core.lag_z, core.lag_h = v[_LAG_Z:_LAG_Z + LAG_STATES], v[_LAG_H:_LAG_H + 9]


# ---------------------------------------------------------------- the kernel's pieces
@jit
def _turn_rate(s):
    if s[_LPG_SET] == 0.0:
        return 0.0
    w0 = s[_LPG] - s[_B] * _DEG
    w1 = s[_LPG + 1] - s[_B + 1] * _DEG
    w2 = s[_LPG + 2] - s[_B + 2] * _DEG
    return math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)


@jit
def _rest(s, prm, has_g, g, has_acc, acc, T):
    if not has_g or not has_acc:
        s[_AT_REST] = 0.0
        s[_REST_S] = 0.0
        return
    if s[_LPG_SET] == 0.0:
        s[_LPG_SET] = 1.0
        for i in range(3):
            s[_LPG + i] = g[i]
            s[_LPA + i] = acc[i]
    a = min(1.0, T / 0.5)
    dg = 0.0
    da = 0.0
    for i in range(3):
        lg = s[_LPG + i] + a * (g[i] - s[_LPG + i])
        la = s[_LPA + i] + a * (acc[i] - s[_LPA + i])
        s[_LPG + i] = lg
        s[_LPA + i] = la
    # the sums in `_sq_dist`'s order
    d0, d1, d2 = g[0] - s[_LPG], g[1] - s[_LPG + 1], g[2] - s[_LPG + 2]
    dg = d0 * d0 + d1 * d1 + d2 * d2
    d0, d1, d2 = acc[0] - s[_LPA], acc[1] - s[_LPA + 1], acc[2] - s[_LPA + 2]
    da = d0 * d0 + d1 * d1 + d2 * d2
    still = (dg < prm[_REST_GYR] ** 2 and da < prm[_REST_ACC] ** 2
             and g[0] * g[0] + g[1] * g[1] + g[2] * g[2] < prm[_OFF_MAX] ** 2)
    s[_REST_S] = s[_REST_S] + T if still else 0.0
    s[_AT_REST] = 1.0 if s[_REST_S] >= prm[_REST_TIME] else 0.0


@jit
def _low_pass(s, prm, x, T):
    if T <= 0.0:
        if s[_AG_SET] == 0.0:
            return x
        return (s[_AG], s[_AG + 1], s[_AG + 2])
    fc_t = T * math.sqrt(2.0) / (2.0 * math.pi * prm[_TILT_LPF])
    if not fc_t < 0.45:
        s[_AG_SET] = 0.0
        return x
    if s[_LPC_SET] == 0.0 or s[_LPC] != T:
        c = _bw_coeffs(T, fc_t)
        s[_LPC_SET] = 1.0
        for i in range(5):
            s[_LPC + i] = c[i]
    c = (s[_LPC], s[_LPC + 1], s[_LPC + 2], s[_LPC + 3], s[_LPC + 4])
    if s[_AG_SET] == 0.0:
        z1, z2 = _bw_steady(x, c)
    else:
        z1, z2 = (s[_Z1], s[_Z1 + 1], s[_Z1 + 2]), (s[_Z2], s[_Z2 + 1], s[_Z2 + 2])
    y, z1, z2 = _bw_step(c, x, z1, z2)
    for i in range(3):
        s[_Z1 + i], s[_Z2 + i], s[_AG + i] = z1[i], z2[i], y[i]
    s[_AG_SET] = 1.0
    return y


@jit
def _judge(s, prm, norm, dip, T, t_s, agrees):
    """`MagneticGate.judge`: -1 disturbed (no heading update), 0 a correction, 1 a forced one."""
    s[_G_SEEN] = norm
    s[_G_SEEN + 1] = dip
    tol, dtol = prm[_NORM_TOL], prm[_DIP_TOL] * _RAD
    ok = abs(norm - s[_G_FIELD]) < tol * s[_G_FIELD] and abs(dip - s[_G_DIP]) < dtol and agrees
    forced = False
    if ok:
        s[_G_FITTED_S] += T
        s[_G_DIST_S] = 0.0
        s[_G_CAND_SET] = 0.0
        a = min(1.0, T / prm[_REF_TAU])
        s[_G_FIELD] += a * (norm - s[_G_FIELD])
        s[_G_DIP] += a * (dip - s[_G_DIP])
    else:
        s[_G_DIST_S] += T
        c0, c1 = s[_G_CAND], s[_G_CAND + 1]
        if s[_G_CAND_SET] != 0.0 and abs(norm - c0) < tol * c0 and abs(dip - c1) < dtol:
            if _turn_rate(s) >= prm[_NEW_MIN_DPS]:
                s[_G_CAND_S] += T
            a = min(1.0, T / 2.0)
            s[_G_CAND] = c0 + a * (norm - c0)
            s[_G_CAND + 1] = c1 + a * (dip - c1)
        else:
            s[_G_CAND_SET] = 1.0
            s[_G_CAND] = norm
            s[_G_CAND + 1] = dip
            s[_G_CAND_S] = 0.0
        # a reference learnt from one reading that has not fitted for mag_first_field_s yet is replaced sooner
        new_s = prm[_NEW_S] if s[_G_FITTED_S] >= prm[_FIRST_S] else prm[_FIRST_S]
        if s[_G_CAND_S] >= new_s:
            s[_G_FIELD] = s[_G_CAND]
            s[_G_DIP] = s[_G_CAND + 1]
            s[_G_CAND_SET] = 0.0
            s[_G_DIST_S] = 0.0
            ok = True
        elif s[_G_DIST_S] >= prm[_MAX_COAST]:
            forced = True
    rejected = not (ok or forced)
    s[_G_REJ] = 1.0 if rejected else 0.0
    if not rejected:
        s[_G_SINCE_SET] = 0.0
        return 1 if forced else 0
    if s[_G_SINCE_SET] == 0.0:
        s[_G_SINCE_SET] = 1.0
        s[_G_SINCE] = t_s - s[_G_DIST_S]
    s[_G_REJ_AT] = norm
    s[_G_REJ_AT + 1] = dip
    return -1


@jit
def _kalman_step(P, F, Qd, idx, z, rvar, k, x, s, w, map_row, M, c_row, C):
    """`ErrorStateFilter.step` from a zero error state: P in place, x the error (zero when refused);
    False for a refused period (counted in S). w: (11, 6, 6) work matrices; map_row ≥ 0: the gain
    columns map_row and map_row + 1 become M·K (`ErrorStateFilter.update`'s gain_map); c_row ≥ 0: rows
    c_row and c_row + 1 also read the offset states through C (2 × 3 as 6 flat: its coupling)."""
    P0, FP, P1, Sm, SI, K, IKH, T1, P2, KM = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9]
    PHT = w[10]
    P0[:, :] = P
    # predict: P = F·P·Fᵀ + Q
    _mm(F, P, FP, 6, 6, 6)
    _mm(FP, F.T, P1, 6, 6, 6)
    for i in range(6):
        P1[i, i] += Qd[i]
        x[i] = 0.0
    if k == 0:
        if _finite_sum(P1):
            P[:, :] = P1
            return True
        s[_SINGULAR] += 1.0
        return False
    zsum = 0.0
    for i in range(k):
        zsum += z[i]
    if math.isfinite(zsum):
        # P·Hᵀ: P's columns idx, plus the coupled rows' offset columns
        for i in range(6):
            for j in range(k):
                v = P1[i, idx[j]]
                if c_row >= 0 and (j == c_row or j == c_row + 1):
                    o = 3 * (j - c_row)
                    v += P1[i, 3] * C[o] + P1[i, 4] * C[o + 1] + P1[i, 5] * C[o + 2]
                PHT[i, j] = v
        for i in range(k):
            for j in range(k):
                v = PHT[idx[i], j]
                if c_row >= 0 and (i == c_row or i == c_row + 1):
                    o = 3 * (i - c_row)
                    v += C[o] * PHT[3, j] + C[o + 1] * PHT[4, j] + C[o + 2] * PHT[5, j]
                Sm[i, j] = v
            Sm[i, i] += rvar[i]
        if _spd_inverse(Sm, k, SI, T1, P2):
            # K = P·Hᵀ·S⁻¹
            for i in range(6):
                for j in range(k):
                    v = 0.0
                    for r in range(k):
                        v += PHT[i, r] * SI[r, j]
                    K[i, j] = v
            if map_row >= 0:
                for c in (map_row, map_row + 1):
                    for i in range(6):
                        v = 0.0
                        for r in range(6):
                            v += M[i, r] * K[r, c]
                        KM[i, 0] = v
                    for i in range(6):
                        K[i, c] = KM[i, 0]
            for i in range(6):
                v = 0.0
                for j in range(k):
                    v += K[i, j] * z[j]
                x[i] = v
            for i in range(6):
                for j in range(6):
                    IKH[i, j] = 1.0 if i == j else 0.0
                for j in range(k):
                    IKH[i, idx[j]] -= K[i, j]
                    if c_row >= 0 and (j == c_row or j == c_row + 1):
                        o = 3 * (j - c_row)
                        for c in range(3):
                            IKH[i, 3 + c] -= K[i, j] * C[o + c]
            _mm(IKH, P1, T1, 6, 6, 6)
            _mm(T1, IKH.T, P2, 6, 6, 6)
            for i in range(6):
                for j in range(6):
                    v = 0.0
                    for r in range(k):
                        v += K[i, r] * rvar[r] * K[j, r]
                    P2[i, j] += v
            if _finite_sum(P2):
                P[:, :] = P2
                return True
    s[_SINGULAR] += 1.0
    for i in range(6):
        x[i] = 0.0
    P[:, :] = P1 if _finite_sum(P1) else P0
    return False


@jit
def run_periods(j0, j1, t, tau, acc, mag, gyr, D, use_mag, prm, Qrate, s, P, out_q, out_b, out_gate):
    """`KalmanCore.close_block` for closed periods j0 … j1 − 1 of a started filter with no lock pending.

    Per period j: t[j] its close time, tau[j] its length, acc/mag/gyr[j] its mean readings (NaN: there
    were none), D[j] its gyro rotation (`kalman_batch.Periods.closed`). s, P: the state (`pack`), updated in place. Writes each close's
    orientation, gyro offset and the magnetic status figures (`MagneticGate.figures`) to out_*[j].
    """
    F = np.eye(6)
    Qd = np.empty(6)
    idx = np.empty(6, np.int64)
    z = np.empty(6)
    rvar = np.empty(6)
    x = np.zeros(6)
    work = np.zeros((11, 6, 6))
    M = np.eye(6)  # kalman6's tilt-gain map (`kalman_offset.tilt_gain_map`): heading row zero
    M[2, 2] = 0.0
    lim = prm[_OFF_MAX] * _RAD
    for j in range(j0, j1):
        T = tau[j]
        s[_T] = t[j]
        dq = (D[j, 0], D[j, 1], D[j, 2], D[j, 3])
        q = (s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3])
        b = (s[_B], s[_B + 1], s[_B + 2])
        corr = _qrotvec(-b[0] * T, -b[1] * T, -b[2] * T)
        q = _qnorm(_qmul(_qmul(q, dq), corr))
        back = _qmat(_qconj(dq))
        a_in = not math.isnan(acc[j, 0])
        av = _mv(back, (acc[j, 0], acc[j, 1], acc[j, 2])) if a_in else (0.0, 0.0, 0.0)
        m_in = use_mag and not math.isnan(mag[j, 0])
        mv = _mv(back, (mag[j, 0], mag[j, 1], mag[j, 2])) if m_in else (0.0, 0.0, 0.0)
        m = _qmat(q)
        k = 0
        g_in = not math.isnan(gyr[j, 0])
        g = (gyr[j, 0], gyr[j, 1], gyr[j, 2])
        _rest(s, prm, g_in, g, a_in, av, T)
        if s[_AT_REST] != 0.0 and g_in:
            v = (prm[_REST_NOISE] * _RAD) ** 2
            for i in range(3):
                idx[k] = 3 + i
                z[k] = g[i] * _RAD - b[i]
                rvar[k] = v
                k += 1
        map_row = -1
        c_row = -1
        if a_in:
            s[_MOTION] = _motion_step(s[_MOTION], _dot(av, av), T, prm[_LPF])
            ag = _mv(m, av)
            if prm[_TILT_LPF] > 0.0:
                first = s[_AG_SET] == 0.0
                ag = _low_pass(s, prm, ag, T)
                if prm[_LAG_S] > 0.0:
                    # `KalmanCore._lag`
                    if s[_AG_SET] == 0.0:
                        for i in range(9):
                            s[_LAG_H + i] = 0.0
                    elif T > 0.0:
                        _lag_step(s[_LAG_Z:_LAG_Z + LAG_STATES], m, T, s[_LPC + 1], s[_LPC + 3], s[_LPC + 4],
                                  first, s[_LAG_H:_LAG_H + 9])
            n = math.sqrt(_dot(ag, ag))
            if n >= 1e-6:
                u = (ag[0] / n, ag[1] / n, ag[2] / n)
                sh = math.hypot(u[0], u[1])
                ang = math.atan2(sh, u[2])
                s[_TILT] = ang
                dev = abs(n - 1.0)
                reject = dev > prm[_REJ_G] or ang > prm[_GATE_DEG] * _RAD
                if reject and s[_ACC_REJ_S] + T <= prm[_RECOV]:
                    s[_ACC_REJ] = 1.0
                    s[_ACC_REJ_S] += T
                else:
                    s[_ACC_REJ] = 0.0
                    s[_ACC_REJ_S] = 0.0
                    kk = ang / sh if sh > 1e-12 else 1.0
                    v = prm[_ACC_NOISE] ** 2 + prm[_ACC_INFL] * dev * dev + _motion_variance(s[_MOTION], prm[_MOTION_INFL])
                    idx[k], z[k], rvar[k] = 0, u[1] * kk, v
                    idx[k + 1], z[k + 1], rvar[k + 1] = 1, -u[0] * kk, v
                    if not use_mag:
                        share = _offset_share(s[_MOTION], prm[_OFF_MOTION], prm[_OFF_MIN_SHARE])
                        # the tilt rows correct neither the heading nor the offset about the vertical,
                        # and the rest of the offset in the share the motion leaves
                        map_row = k
                        for r in range(3):
                            for c in range(3):
                                M[3 + r, 3 + c] = share * ((1.0 if r == c else 0.0) - m[2][r] * m[2][c])
                    if prm[_LAG_S] > 0.0:
                        c_row = k
                    k += 2
        if m_in:
            norm = math.sqrt(_dot(mv, mv))
            if norm >= 1e-6:
                h = _mv(m, mv)
                hh = math.hypot(h[0], h[1])
                zh = math.atan2(h[0], h[1])
                agrees = (prm[_INNOV_SIGMAS] <= 0.0 or s[_G_REJ] == 0.0 or hh < 0.05 * norm or _heading_agrees(
                    zh, _heading_var(P, m[2], T, Qrate[2]), prm[_MAG_NOISE], prm[_INNOV_SIGMAS]))
                forced = _judge(s, prm, norm, -math.asin(max(-1.0, min(1.0, h[2] / norm))), T, t[j], agrees)
                if forced >= 0 and hh >= 0.05 * norm:
                    s[_HEAD] = zh
                    rel = (norm - s[_G_FIELD]) / s[_G_FIELD]
                    v = (prm[_MAG_NOISE] * _RAD) ** 2 + prm[_MAG_INFL] * rel * rel
                    if forced == 1:
                        v *= prm[_COAST_INFL] ** 2
                    idx[k], z[k], rvar[k] = 2, zh, v
                    k += 1
        nt = -T
        for r in range(3):
            for c in range(3):
                F[r, 3 + c] = nt * m[r][c]
        for i in range(6):
            Qd[i] = Qrate[i] * T
        lag = s[_LAG_H:_LAG_H + 6]  # the tilt rows' coupling: rows x and y of the lag matrix
        if _kalman_step(P, F, Qd, idx, z, rvar, k, x, s, work, map_row, M, c_row, lag) and k > 0:
            s[_UPDATES] += 1.0
        # feedback
        e = (x[0], x[1], x[2])
        dq = _qrotvec(e[0], e[1], e[2])
        q = _qnorm(_qmul(dq, q))
        if s[_AG_SET] != 0.0:
            r3 = _qmat(dq)
            for base in (_AG, _Z1, _Z2):
                w = _mv(r3, (s[base], s[base + 1], s[base + 2]))
                s[base], s[base + 1], s[base + 2] = w[0], w[1], w[2]
            if prm[_LAG_S] > 0.0:
                _lag_rotate(s[_LAG_Z:_LAG_Z + LAG_STATES], r3)
        for i in range(4):
            s[_Q + i] = q[i]
        for i in range(3):
            raw = b[i] + x[3 + i]
            s[_B + i] = max(-lim, min(lim, raw))
            s[_HELD_XYZ + i] = 0.0 if -lim <= raw <= lim else 1.0
        for i in range(6):
            s[_ERR + i] = x[i]
        for i in range(4):
            out_q[j, i] = q[i]
        for i in range(3):
            out_b[j, i] = s[_B + i]
        held = s[_G_REJ] != 0.0
        out_gate[j, _O_HELD] = 1.0 if held else 0.0
        out_gate[j, _O_SINCE] = s[_G_SINCE] if held else math.nan
        out_gate[j, _O_NORM] = s[_G_REJ_AT]
        out_gate[j, _O_DIP] = s[_G_REJ_AT + 1]
        out_gate[j, _O_FIELD] = s[_G_FIELD]
        out_gate[j, _O_REF_DIP] = s[_G_DIP]
        out_gate[j, _O_CAND_S] = s[_G_CAND_S] if s[_G_CAND_SET] != 0.0 else math.nan
        out_gate[j, _O_TURN] = _turn_rate(s)
    return j1


__all__ = ["HAS_NUMBA", "pack", "params_vector", "run_periods", "unpack"]
