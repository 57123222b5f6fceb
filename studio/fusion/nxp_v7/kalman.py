"""NXP V7's two indirect Kalman filters, 6DOF_GY_KALMAN and 9DOF_GBY_KALMAN, one fusion step each, in float32.

State vectors (float32 arrays, see `K6_*` / `K9_*` offsets) carry the a-posteriori quaternion, the gyro
offset (°/s) and the previous step's a-posteriori error vectors, which set the next step's process
covariance (NXP keeps no covariance matrix between steps). Per step: the step's gyro samples are
integrated one by one (count/16 − offset, over fdeltat/N each) from the last a-posteriori quaternion;
the accelerometer (and calibrated magnetometer) means are compared with the a-priori gravity (and
geomagnetic) directions through the rotation between them; the gain comes from NXP's sparse
covariance algebra. There is no linear-acceleration rejection: the accelerometer's weight depends only
on how far |a| is from 1 g.
"""

from __future__ import annotations

import numpy as np

from studio.fusion.nxp_v7.f32 import ONE, ONE_OVER_12, THREE, TWO, ZERO, F, jit
from studio.fusion.nxp_v7.frames_v7 import ANDROID, NED, ecompass, tilt
from studio.fusion.nxp_v7.geometry import (invert_in_place, matrix_from_quat, quat_between, quat_from_matrix,
                                           quat_from_rotvec_deg, quat_mul, quat_normalise, rotate)

GYRO_NOISE_VAR = 2e2          # (°/s)², a double constant in NXP's header
ACCEL_VAR_FLOOR = 1.2e-3      # g², double in NXP's header
MAG_VAR_FLOOR = 5.0           # µT², double in NXP's header
OFFSET_WALK_VAR = F(2e-2)     # (°/s)², float in NXP's header
OFFSET_LIMIT_DPS = F(7.0)
DPS_PER_COUNT = F(1.0 / 16.0)

# state offsets: quaternion, gyro offset, previous a-posteriori errors (gravity tilt, offset, geomagnetic tilt)
Q, B, QG_ERR, B_ERR, QM_ERR, SIN_D, COS_D, LOCKED = 0, 4, 7, 10, 13, 16, 17, 18
STATE_SIZE = 19

# per-run constants (float32 array): fdeltat, α/2, α²/4, α²(Qvy+Qwb)/12, Qwb/3, max offset change per step
P_DT, P_A2, P_A2SQ, P_A2SQ_QV, P_QWB3, P_MAXDB = range(6)


def filter_constants(fdeltat: np.float32, fusion_hz: np.float32) -> np.ndarray:
    """NXP's precomputed products for a fusion step of `fdeltat` s at `fusion_hz`."""
    dt = F(fdeltat)
    a2 = F(F(0.01745329251994) * dt / F(2.0))
    a2sq = F(a2 * a2)
    a2sq_qv = F(float(a2sq) * (GYRO_NOISE_VAR + float(OFFSET_WALK_VAR)) / 3.0)
    qwb3 = F(OFFSET_WALK_VAR / F(3.0))
    maxdb = F(np.sqrt(OFFSET_WALK_VAR) / F(fusion_hz))
    return np.array([dt, a2, a2sq, a2sq_qv, qwb3, maxdb], dtype=np.float32)


@jit
def _set_quat(st, q):
    st[Q] = q[0]
    st[Q + 1] = q[1]
    st[Q + 2] = q[2]
    st[Q + 3] = q[3]


@jit
def _initial_offsets(st, gyro_mean):
    for i in range(3):
        w = gyro_mean[i]
        st[B + i] = w if (w >= -OFFSET_LIMIT_DPS and w <= OFFSET_LIMIT_DPS) else ZERO
        st[QG_ERR + i] = ZERO
        st[B_ERR + i] = ZERO
        st[QM_ERR + i] = ZERO


@jit
def _integrate_gyro(st, fifo, dt):
    """The a-priori quaternion: the last a-posteriori one turned by each FIFO sample in turn."""
    q = (st[Q], st[Q + 1], st[Q + 2], st[Q + 3])
    n = fifo.shape[0]
    h = dt / F(n)
    for j in range(n):
        w0 = F(fifo[j, 0]) * DPS_PER_COUNT - st[B]
        w1 = F(fifo[j, 1]) * DPS_PER_COUNT - st[B + 1]
        w2 = F(fifo[j, 2]) * DPS_PER_COUNT - st[B + 2]
        q = quat_mul(q, quat_from_rotvec_deg(w0, w1, w2, h))
    return q


@jit
def _update_offsets(st, maxdb, clamp):
    for i in range(3):
        e = st[B_ERR + i]
        if e > maxdb:
            st[B + i] -= maxdb
        elif e < -maxdb:
            st[B + i] += maxdb
        else:
            st[B + i] -= e
        if clamp:
            if st[B + i] > OFFSET_LIMIT_DPS:
                st[B + i] = OFFSET_LIMIT_DPS
            if st[B + i] < -OFFSET_LIMIT_DPS:
                st[B + i] = -OFFSET_LIMIT_DPS


@jit
def _gain(qw, rows, m, qv_g, qv_b, a2, qwct, s, gain):
    """NXP's Kalman gain K = Qw·Cᵀ·(C·Qw·Cᵀ + Qv)⁻¹ for C = [I, −α/2·I] per measured 3-vector.

    The state has `rows` entries, the last three the gyro offset; the measurement has `m` (3 or 6). C's
    sparsity is NXP's: each measurement row j sees state j and gyro offset j mod 3. Qv is `qv_g` on the
    gravity rows and `qv_b` on the geomagnetic ones. A singular innovation covariance gives K = 0.
    """
    b = rows - 3
    for i in range(rows):
        for j in range(m):
            qwct[i, j] = qw[i, j] + qw[i, b + j % 3] * (-a2)
    for i in range(m):
        for j in range(i, m):
            d = ZERO
            if i == j:
                d = qv_g if i < 3 else qv_b
            s[i, j] = d + qwct[i, j] + (-a2) * qwct[b + i % 3, j]
    for i in range(1, m):
        for j in range(i):
            s[i, j] = s[j, i]
    idx = np.zeros((3, m), dtype=np.int64)
    ok = invert_in_place(s, m, idx[0], idx[1], idx[2])
    for i in range(rows):
        for j in range(m):
            acc = ZERO
            if ok:
                for k in range(m):
                    acc += qwct[i, k] * s[k, j]
            gain[i, j] = acc


@jit
def k6_init(st, g, gyro_mean, frame, r):
    """6DOF_GY_KALMAN's reset step: tilt orientation, offset from the step's mean gyro."""
    _initial_offsets(st, gyro_mean)
    tilt(r, g, frame)
    _set_quat(st, quat_from_matrix(r))


@jit
def k6_step(st, g, fifo, p, frame, work):
    """One 6DOF_GY_KALMAN fusion step (accelerometer mean `g`, gyro counts `fifo`)."""
    a2 = p[P_A2]
    qmi = _integrate_gyro(st, fifo, p[P_DT])
    mod_g = np.sqrt(abs(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]))
    if mod_g != ZERO:
        k = ONE / mod_g
        u = (g[0] * k, g[1] * k, g[2] * k)
    else:
        u = (ZERO, ZERO, ONE)
    if frame == ANDROID:
        u = (-u[0], -u[1], -u[2])
    v = (TWO * (qmi[1] * qmi[3] - qmi[0] * qmi[2]),
         TWO * (qmi[2] * qmi[3] + qmi[0] * qmi[1]),
         TWO * (qmi[0] * qmi[0] + qmi[3] * qmi[3]) - ONE)
    if frame != NED:
        v = (-v[0], -v[1], -v[2])
    zq = quat_between(u, v)
    z = (zq[1], zq[2], zq[3])
    qw = work[0:6, 0:6]
    for i in range(6):
        for j in range(6):
            qw[i, j] = ZERO
    for i in range(3):  # NXP sums the tilt variance in another order here than in the 9-DOF filter: kept
        qw[3 + i, 3 + i] = st[B_ERR + i] * st[B_ERR + i]
        qw[i, i] = st[QG_ERR + i] * st[QG_ERR + i] + p[P_A2SQ_QV] + p[P_A2SQ] * qw[3 + i, 3 + i]
        qw[3 + i, 3 + i] += p[P_QWB3]
        qw[i, 3 + i] = st[QG_ERR + i] * st[B_ERR + i] - a2 * qw[3 + i, 3 + i]
        qw[3 + i, i] = qw[i, 3 + i]
    var_g = THREE * (mod_g - ONE) * (mod_g - ONE)
    if var_g < ACCEL_VAR_FLOOR:
        var_g = F(ACCEL_VAR_FLOOR)
    qv = ONE_OVER_12 * var_g + p[P_A2SQ_QV]
    gain = work[18:24, 0:3]
    _gain(qw, 6, 3, qv, qv, a2, work[6:12, 0:3], work[12:15, 0:3], gain)
    for i in range(3):
        st[QG_ERR + i] = gain[i, 0] * z[0] + gain[i, 1] * z[1] + gain[i, 2] * z[2]
        st[B_ERR + i] = gain[i + 3, 0] * z[0] + gain[i + 3, 1] * z[1] + gain[i + 3, 2] * z[2]
    c1, c2, c3 = -st[QG_ERR], -st[QG_ERR + 1], -st[QG_ERR + 2]
    t = c1 * c1 + c2 * c2 + c3 * c3
    if t <= ONE:
        c0 = np.sqrt(abs(ONE - t))
    else:
        t = ONE / np.sqrt(t)
        c0, c1, c2, c3 = ZERO, c1 * t, c2 * t, c3 * t
    _set_quat(st, quat_normalise(quat_mul(qmi, (c0, c1, c2, c3))))
    _update_offsets(st, p[P_MAXDB], False)


@jit
def k9_init(st, b, g, gyro_mean, frame, r):
    """9DOF_GBY_KALMAN's reset step: eCompass orientation with NXP's aliased |G| (start-up inclination quirk)."""
    _initial_offsets(st, gyro_mean)
    sin_d, cos_d, _, _ = ecompass(r, b, g, frame, True)
    st[SIN_D] = sin_d
    st[COS_D] = cos_d
    st[LOCKED] = ZERO
    _set_quat(st, quat_from_matrix(r))


@jit
def _mag_direction(r, sin_d, cos_d, frame):
    if frame == NED:
        return (r[0, 0] * cos_d + r[0, 2] * sin_d, r[1, 0] * cos_d + r[1, 2] * sin_d,
                r[2, 0] * cos_d + r[2, 2] * sin_d)
    return (r[0, 1] * cos_d - r[0, 2] * sin_d, r[1, 1] * cos_d - r[1, 2] * sin_d,
            r[2, 1] * cos_d - r[2, 2] * sin_d)


@jit
def _tilt_fix(err0, err1, err2, r, u):
    """Rotate the a-priori direction `u` by the conjugate of the a-posteriori tilt error (err0..2)."""
    c1, c2, c3 = -err0, -err1, -err2
    c0 = np.sqrt(abs(ONE - c1 * c1 - c2 * c2 - c3 * c3))
    matrix_from_quat((c0, c1, c2, c3), r)
    return rotate(r, u, False)


@jit
def k9_step(st, b, g, fifo, p, frame, valid_cal, field_ut, field_sq, work):
    """One 9DOF_GBY_KALMAN fusion step (calibrated field mean `b`, accelerometer mean `g`, gyro counts `fifo`)."""
    a2 = p[P_A2]
    qmi = _integrate_gyro(st, fifo, p[P_DT])
    r_mi = work[0:3, 0:3]
    r_6 = work[3:6, 0:3]
    matrix_from_quat(qmi, r_mi)
    sin6, cos6, mod_b, mod_g = ecompass(r_6, b, g, frame, False)
    q6 = quat_from_matrix(r_6)
    var_g = THREE * (mod_g - ONE) * (mod_g - ONE)
    if var_g < ACCEL_VAR_FLOOR:
        var_g = F(ACCEL_VAR_FLOOR)
    var_b = THREE * (mod_b - field_ut) * (mod_b - field_ut)
    if var_b < MAG_VAR_FLOOR:
        var_b = F(MAG_VAR_FLOOR)
    if valid_cal and st[LOCKED] == ZERO:  # NXP's once-only lock to the eCompass at the first valid calibration
        qmi = q6
        _set_quat(st, q6)
        for i in range(3):
            for j in range(3):
                r_mi[i, j] = r_6[i, j]
        st[SIN_D] = sin6
        st[COS_D] = cos6
        st[LOCKED] = ONE
    sg = ONE if frame == NED else -ONE
    g6 = (sg * r_6[0, 2], sg * r_6[1, 2], sg * r_6[2, 2])
    g_mi = (sg * r_mi[0, 2], sg * r_mi[1, 2], sg * r_mi[2, 2])
    m6 = _mag_direction(r_6, sin6, cos6, frame)
    m_mi = _mag_direction(r_mi, st[SIN_D], st[COS_D], frame)
    zg = quat_between(g6, g_mi)
    zm = quat_between(m6, m_mi)
    z = work[6, 0:6]
    z[0], z[1], z[2], z[3], z[4], z[5] = zg[1], zg[2], zg[3], zm[1], zm[2], zm[3]
    qw = work[7:16, 0:9]
    for i in range(9):
        for j in range(9):
            qw[i, j] = ZERO
    for i in range(3):
        qw[6 + i, 6 + i] = st[B_ERR + i] * st[B_ERR + i]
        t = p[P_A2SQ] * qw[6 + i, 6 + i] + p[P_A2SQ_QV]
        qw[i, i] = st[QG_ERR + i] * st[QG_ERR + i] + t
        qw[3 + i, 3 + i] = st[QM_ERR + i] * st[QM_ERR + i] + t
        qw[6 + i, 6 + i] += p[P_QWB3]
        t2 = a2 * qw[6 + i, 6 + i]
        qw[i, 6 + i] = st[QG_ERR + i] * st[B_ERR + i] - t2
        qw[3 + i, 6 + i] = st[QM_ERR + i] * st[B_ERR + i] - t2
        qw[6 + i, i] = qw[i, 6 + i]
        qw[6 + i, 3 + i] = qw[3 + i, 6 + i]
    qv_g = ONE_OVER_12 * var_g + p[P_A2SQ_QV]
    qv_b = ONE_OVER_12 * var_b / field_sq + p[P_A2SQ_QV]
    gain = work[31:40, 0:6]
    _gain(qw, 9, 6, qv_g, qv_b, a2, work[16:25, 0:6], work[25:31, 0:6], gain)
    for i in range(3):
        eg = ZERO
        em = ZERO
        eb = ZERO
        for j in range(6):
            eg += gain[i, j] * z[j]
            em += gain[i + 3, j] * z[j]
            eb += gain[i + 6, j] * z[j]
        st[QG_ERR + i] = eg
        st[QM_ERR + i] = em
        st[B_ERR + i] = eb
    r_tmp = work[40:43, 0:3]
    g_pl = _tilt_fix(st[QG_ERR], st[QG_ERR + 1], st[QG_ERR + 2], r_tmp, g_mi)
    m_pl = _tilt_fix(st[QM_ERR], st[QM_ERR + 1], st[QM_ERR + 2], r_tmp, m_mi)
    if frame == ANDROID:
        g_pl = (-g_pl[0], -g_pl[1], -g_pl[2])
    r_pl = work[43:46, 0:3]
    sin_pl, cos_pl, _, _ = ecompass(r_pl, m_pl, g_pl, frame, False)
    st[SIN_D] = sin_pl
    st[COS_D] = cos_pl
    _set_quat(st, quat_from_matrix(r_pl))
    _update_offsets(st, p[P_MAXDB], True)


WORK_ROWS = 46
WORK_COLS = 10
