"""NXP V7's rotation arithmetic in float32: quaternion products, matrix ↔ quaternion, rotation vectors, the orientation low-pass.

Quaternions are (q0, q1, q2, q3) tuples, scalar first; matrices are (3, 3) float32 arrays whose columns
are the global axes seen in the sensor frame (NXP's R: a sensor vector u maps to the global frame as
Rᵀ·u). The operation order of each expression follows NXP's so that float32 rounding matches; the
quirks that come with it (the identity returned for a corrupt quaternion, the near-180° branch of
`quat_from_matrix`) are NXP's and kept on purpose.
"""

from __future__ import annotations

import numpy as np

from studio.fusion.nxp_v7.f32 import (CORRUPT_QUAT, HALF, ONE, ONE_OVER_3840, ONE_OVER_48, ONE_OVER_SQRT2,
                                      PI_OVER_180, QUARTER, SMALL_ANGLE_SQ_3RD, SMALL_ANGLE_SQ_5TH, SMALL_Q0,
                                      TWO, ZERO, F, jit)

IDENTITY_Q = (F(1.0), F(0.0), F(0.0), F(0.0))


@jit
def quat_mul(a, b):
    """a ⊗ b."""
    return (a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])


@jit
def quat_conj_mul(a, b):
    """conj(a) ⊗ b."""
    return (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3],
            a[0] * b[1] - a[1] * b[0] - a[2] * b[3] + a[3] * b[2],
            a[0] * b[2] + a[1] * b[3] - a[2] * b[0] - a[3] * b[1],
            a[0] * b[3] - a[1] * b[2] + a[2] * b[1] - a[3] * b[0])


@jit
def quat_normalise(q):
    """Unit quaternion with q0 ≥ 0; the identity when the norm is at most `CORRUPT_QUAT`."""
    norm = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if norm > CORRUPT_QUAT:
        r = ONE / norm
        q0, q1, q2, q3 = q[0] * r, q[1] * r, q[2] * r, q[3] * r
    else:
        q0, q1, q2, q3 = ONE, ZERO, ZERO, ZERO
    if q0 < ZERO:
        return (-q0, -q1, -q2, -q3)
    return (q0, q1, q2, q3)


@jit
def quat_from_rotvec_deg(w0, w1, w2, scale):
    """Rotation by the vector (w0, w1, w2)·`scale` degrees, with NXP's series for sin(η/2) at small η."""
    eta_deg = scale * np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    eta = eta_deg * PI_OVER_180
    eta2 = eta * eta
    if eta2 <= SMALL_ANGLE_SQ_3RD:
        s = eta * (HALF - ONE_OVER_48 * eta2)
    elif eta2 <= SMALL_ANGLE_SQ_5TH:
        eta4 = eta2 * eta2
        s = eta * (HALF - ONE_OVER_48 * eta2 + ONE_OVER_3840 * eta4)
    else:
        s = np.sin(HALF * eta)
    if eta_deg != ZERO:
        k = scale * s / eta_deg
        q1, q2, q3 = w0 * k, w1 * k, w2 * k
    else:
        q1, q2, q3 = ZERO, ZERO, ZERO
    vec = q1 * q1 + q2 * q2 + q3 * q3
    q0 = np.sqrt(ONE - vec) if vec <= ONE else ZERO
    return (q0, q1, q2, q3)


@jit
def quat_from_matrix(r):
    """NXP's quaternion of a rotation matrix (near 180° the vector part comes from the diagonal)."""
    q0sq = QUARTER * (ONE + r[0, 0] + r[1, 1] + r[2, 2])
    q0 = np.sqrt(abs(q0sq))
    if q0 > SMALL_Q0:
        k = QUARTER / q0
        q1 = k * (r[1, 2] - r[2, 1])
        q2 = k * (r[2, 0] - r[0, 2])
        q3 = k * (r[0, 1] - r[1, 0])
    else:
        q1 = np.sqrt(abs(HALF + HALF * r[0, 0] - q0sq))
        q2 = np.sqrt(abs(HALF + HALF * r[1, 1] - q0sq))
        q3 = np.sqrt(abs(HALF + HALF * r[2, 2] - q0sq))
        if r[1, 2] - r[2, 1] < ZERO:
            q1 = -q1
        if r[2, 0] - r[0, 2] < ZERO:
            q2 = -q2
        if r[0, 1] - r[1, 0] < ZERO:
            q3 = -q3
    return quat_normalise((q0, q1, q2, q3))


@jit
def matrix_from_quat(q, out):
    """Fill `out` with the rotation matrix of the unit quaternion `q` (NXP's R convention)."""
    t = TWO * q[0]
    q00, q01, q02, q03 = t * q[0], t * q[1], t * q[2], t * q[3]
    t = TWO * q[1]
    q11, q12, q13 = t * q[1], t * q[2], t * q[3]
    t = TWO * q[2]
    q22, q23 = t * q[2], t * q[3]
    q33 = TWO * q[3] * q[3]
    out[0, 0] = q00 + q11 - ONE
    out[0, 1] = q12 + q03
    out[0, 2] = q13 - q02
    out[1, 0] = q12 - q03
    out[1, 1] = q00 + q22 - ONE
    out[1, 2] = q23 + q01
    out[2, 0] = q13 + q02
    out[2, 1] = q23 - q01
    out[2, 2] = q00 + q33 - ONE


@jit
def quat_between(u, v):
    """The quaternion q with v = q*·u·q for unit vectors u, v (3-tuples), NXP's construction."""
    root = np.sqrt(abs(ONE + u[0] * v[0] + u[1] * v[1] + u[2] * v[2]))
    q0 = ONE_OVER_SQRT2 * root
    c0 = u[1] * v[2] - u[2] * v[1]
    c1 = u[2] * v[0] - u[0] * v[2]
    c2 = u[0] * v[1] - u[1] * v[0]
    if root != ZERO:
        k = ONE_OVER_SQRT2 / root
        return (q0, -c0 * k, -c1 * k, -c2 * k)
    q1, q2, q3 = u[1] - u[2], u[2] - u[0], u[0] - u[1]
    n = np.sqrt(abs(q1 * q1 + q2 * q2 + q3 * q3))
    if n != ZERO:
        k = ONE / n
        return (q0, q1 * k, q2 * k, q3 * k)
    return (q0, ONE_OVER_SQRT2, -ONE_OVER_SQRT2, ZERO)


@jit
def lowpass(q, lp, flpf):
    """NXP's orientation low-pass: lp moved towards q, by `flpf` for small turns and nearly all of a large one."""
    d = quat_conj_mul(lp, q)
    if d[0] < ZERO:
        d = (-d[0], -d[1], -d[2], -d[3])
    k = flpf + (ONE - flpf) * np.sqrt(abs(ONE - d[0] * d[0]))
    d1, d2, d3 = d[1] * k, d[2] * k, d[3] * k
    d0 = np.sqrt(abs(ONE - d1 * d1 - d2 * d2 - d3 * d3))
    return quat_normalise(quat_mul(lp, (d0, d1, d2, d3)))


@jit
def rotate(r, u, transpose):
    """R·u (or Rᵀ·u) for a 3-tuple u."""
    if not transpose:
        return (r[0, 0] * u[0] + r[0, 1] * u[1] + r[0, 2] * u[2],
                r[1, 0] * u[0] + r[1, 1] * u[1] + r[1, 2] * u[2],
                r[2, 0] * u[0] + r[2, 1] * u[1] + r[2, 2] * u[2])
    return (r[0, 0] * u[0] + r[1, 0] * u[1] + r[2, 0] * u[2],
            r[0, 1] * u[0] + r[1, 1] * u[1] + r[2, 1] * u[2],
            r[0, 2] * u[0] + r[1, 2] * u[1] + r[2, 2] * u[2])


@jit
def invert_in_place(a, n, col_ind, row_ind, pivot):
    """Gauss–Jordan inverse of a[:n, :n] with full pivoting, in place; False (and a = I) if singular.

    The pivot search order, the ≥ tie rule and the final column swaps are NXP's, so the float32 result
    is the same bit for bit.
    """
    prow = 0
    pcol = 0
    for j in range(n):
        pivot[j] = 0
    for i in range(n):
        largest = ZERO
        for j in range(n):
            if pivot[j] != 1:
                for k in range(n):
                    if pivot[k] == 0:
                        if abs(a[j, k]) >= largest:
                            prow = j
                            pcol = k
                            largest = abs(a[prow, pcol])
                    elif pivot[k] > 1:
                        _identity(a, n)
                        return False
        pivot[pcol] += 1
        if prow != pcol:
            for m in range(n):
                t = a[prow, m]
                a[prow, m] = a[pcol, m]
                a[pcol, m] = t
        row_ind[i] = prow
        col_ind[i] = pcol
        if a[pcol, pcol] == ZERO:
            _identity(a, n)
            return False
        recip = ONE / a[pcol, pcol]
        a[pcol, pcol] = ONE
        for m in range(n):
            if a[pcol, m] != ZERO:
                a[pcol, m] *= recip
        for m in range(n):
            if m != pcol:
                s = a[m, pcol]
                a[m, pcol] = ZERO
                for c in range(n):
                    if a[pcol, c] != ZERO and s != ZERO:
                        a[m, c] -= a[pcol, c] * s
    for m in range(n - 1, -1, -1):
        i = row_ind[m]
        j = col_ind[m]
        if i != j:
            for k in range(n):
                t = a[k, i]
                a[k, i] = a[k, j]
                a[k, j] = t
    return True


@jit
def _identity(a, n):
    for i in range(n):
        for j in range(n):
            a[i, j] = ZERO
        a[i, i] = ONE
