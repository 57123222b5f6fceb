"""Quaternion and rotation-matrix arithmetic on plain floats (per-sample path) and numpy arrays (batch path).

Quaternions are (w, x, y, z), Hamilton convention. `quat_to_matrix(q)` is the matrix M that rotates
vectors the way q does (M·v = q ⊗ v ⊗ q*). NXP's orientation matrix R (global → sensor) is Mᵀ.
"""

from __future__ import annotations

from studio import quaternion

import math

import numpy as np

Quat = tuple[float, float, float, float]
IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)

_ONE_OVER_48 = 1.0 / 48.0
_ONE_OVER_3840 = 1.0 / 3840.0


quat_mul = quaternion.multiply
quat_conj = quaternion.conjugate


def quat_normalise(q: Quat) -> Quat:
    """Unit quaternion with w >= 0; a norm below 0.001 is treated as corrupt and gives identity (NXP)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n >= 1e-3:  # also catches NaN
        return IDENTITY
    if q[0] < 0.0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_from_rotvec(vx: float, vy: float, vz: float) -> Quat:
    """Quaternion of the rotation vector (radians), NXP-style MacLaurin series for small angles."""
    eta2 = vx * vx + vy * vy + vz * vz
    if eta2 <= 0.02:
        # sin(eta/2)/eta to third order: exact to float64 rounding far below the sensor noise
        k = 0.5 - _ONE_OVER_48 * eta2
    elif eta2 <= 0.06:
        k = 0.5 - _ONE_OVER_48 * eta2 + _ONE_OVER_3840 * eta2 * eta2
    else:
        eta = math.sqrt(eta2)
        k = math.sin(0.5 * eta) / eta
    x, y, z = vx * k, vy * k, vz * k
    s = x * x + y * y + z * z
    return (math.sqrt(1.0 - s) if s <= 1.0 else 0.0, x, y, z)


def rotvec_from_quat(q: Quat) -> tuple[float, float, float]:
    """Rotation vector (radians, angle in [-pi, pi]) of the unit quaternion q."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * math.atan2(s, w) / s
    return (x * k, y * k, z * k)


def quat_to_matrix(q: Quat) -> tuple[tuple[float, float, float], ...]:
    """Rotation matrix M (rows) of the unit quaternion q: M·v rotates v by q."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def rotate(q: Quat, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """q ⊗ v ⊗ q* for a 3-vector v."""
    m = quat_to_matrix(q)
    return (
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    )


def quat_from_nxp_matrix(r) -> Quat:
    """Quaternion of NXP's orientation matrix R (global → sensor), as V7 fQuaternionFromRotationMatrix.

    The result, read as a standard rotation, takes sensor vectors into the global frame (it is the
    quaternion of Rᵀ). Renormalised with w >= 0.
    """
    q0sq = 0.25 * (1.0 + r[0][0] + r[1][1] + r[2][2])
    q0 = math.sqrt(abs(q0sq))
    if q0 > 0.01:
        k = 0.25 / q0
        q = (q0, k * (r[1][2] - r[2][1]), k * (r[2][0] - r[0][2]), k * (r[0][1] - r[1][0]))
    else:
        # near 180 degrees: magnitudes from the diagonal, signs from the off-diagonal differences
        q1 = math.sqrt(abs(0.5 * (1.0 + r[0][0]) - q0sq))
        q2 = math.sqrt(abs(0.5 * (1.0 + r[1][1]) - q0sq))
        q3 = math.sqrt(abs(0.5 * (1.0 + r[2][2]) - q0sq))
        if r[1][2] - r[2][1] < 0.0:
            q1 = -q1
        if r[2][0] - r[0][2] < 0.0:
            q2 = -q2
        if r[0][1] - r[1][0] < 0.0:
            q3 = -q3
        q = (q0, q1, q2, q3)
    return quat_normalise(q)


def nxp_matrix_from_quat(q: Quat):
    """NXP's R (global → sensor) of the quaternion q (sensor → global): the transpose of quat_to_matrix."""
    m = quat_to_matrix(q)
    return tuple(tuple(m[j][i] for j in range(3)) for i in range(3))


# ---------------------------------------------------------------- numpy (batch) versions

def quat_mul_np(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton product of (..., 4) arrays."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_from_rotvec_np(v: np.ndarray) -> np.ndarray:
    """Row-wise quat_from_rotvec for an (N, 3) array of rotation vectors in radians (same series)."""
    eta2 = np.einsum("ij,ij->i", v, v)
    k = 0.5 - _ONE_OVER_48 * eta2
    mid = (eta2 > 0.02) & (eta2 <= 0.06)
    k = np.where(mid, k + _ONE_OVER_3840 * eta2 * eta2, k)
    big = eta2 > 0.06
    if np.any(big):
        eta = np.sqrt(eta2[big])
        k[big] = np.sin(0.5 * eta) / eta
    xyz = v * k[:, None]
    s = np.einsum("ij,ij->i", xyz, xyz)
    w = np.where(s <= 1.0, np.sqrt(np.clip(1.0 - s, 0.0, None)), 0.0)
    return np.column_stack((w, xyz))


def quat_normalise_np(q: np.ndarray) -> np.ndarray:
    """Row-wise unit quaternions with w >= 0 (rows with norm < 0.001 become identity)."""
    n = np.linalg.norm(q, axis=1)
    n = np.where(q[:, 0] < 0.0, -n, n)
    out = q / np.where(np.abs(n) >= 1e-3, n, 1.0)[:, None]
    bad = ~(np.abs(n) >= 1e-3)
    out[bad] = IDENTITY
    return out


def nxp_matrix_from_quat_np(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) NXP R (global → sensor) of (N, 4) quaternions (sensor → global)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    r = np.empty((len(q), 3, 3))
    # R = Mᵀ, so R[i][j] = M[j][i]
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 1, 0] = 2 * (x * y - w * z)
    r[:, 2, 0] = 2 * (x * z + w * y)
    r[:, 0, 1] = 2 * (x * y + w * z)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 2, 1] = 2 * (y * z - w * x)
    r[:, 0, 2] = 2 * (x * z - w * y)
    r[:, 1, 2] = 2 * (y * z + w * x)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r
