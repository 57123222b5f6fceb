"""Rotation maths, the one place for it: quaternion products, normalisation and conversions, on floats and arrays.

Quaternions are (w, x, y, z), Hamilton convention. `quat_to_matrix(q)` is the matrix M that rotates
vectors the way q does (M·v = q ⊗ v ⊗ q*); NXP's orientation matrix R (global → sensor) is Mᵀ.

Two flavours of the same maths:
- plain floats, one sample at a time (the live estimators' hot path: tuples and `math` beat numpy for
  3- and 4-vectors by an order of magnitude);
- numpy rows (`*_np`, (N, 4) or (N, 3) arrays) for the batch paths and exports, with the same formulas.

One of each helper, for the whole studio and its benchmarks: `shortest_arc` (the smallest rotation
between two directions), `slerp`, and `quat_angle_between_deg` (atan2, exact near 0°). The frame swaps
(NED ↔ board/ENU) are in `studio/fusion/frames.py`.

Normalisation has one threshold, `CORRUPT_NORM` = 1e-3 (NXP's CORRUPTQUAT): a quaternion whose norm is
below it, or not finite, gives the identity. Every caller handles near-unit quaternions (a product of
unit ones, a low-pass step, a random 4-vector, a matrix conversion), whose norm never comes near 1e-3,
so a norm that small only comes from a corrupt state or a cancelled sum. Scaling such a value up by
more than 1000 would turn rounding noise into an arbitrary pose; the identity is a pose that is
plainly "unknown" (what NXP's fusion resets to). The studio's earlier 1e-12 guard let that noise through.
"""

from __future__ import annotations

import math

import numpy as np

from studio.samples import Quat, Vec3

IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)
CORRUPT_NORM = 1e-3
"""A quaternion norm below this (or not finite) is corrupt and normalises to the identity (NXP CORRUPTQUAT)."""

_ONE_OVER_48 = 1.0 / 48.0
_ONE_OVER_3840 = 1.0 / 3840.0


# ---------------------------------------------------------------- 3-vectors (plain floats)

def cross3(a, b) -> Vec3:
    """a × b of two 3-vectors."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot3(a, b) -> float:
    """a · b of two 3-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def sq_dist3(a, b) -> float:
    """|a − b|² of two 3-vectors."""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return d0 * d0 + d1 * d1 + d2 * d2


def unit3(a) -> Vec3:
    """a / |a| of a non-zero 3-vector."""
    n = math.sqrt(dot3(a, a))
    return (a[0] / n, a[1] / n, a[2] / n)


# ---------------------------------------------------------------- quaternions (plain floats)

def quat_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product a ⊗ b (apply b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(q: Quat) -> Quat:
    """The conjugate, which is the inverse rotation of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalise(q: Quat) -> Quat:
    """Unit quaternion with w >= 0; identity when the norm is below `CORRUPT_NORM` or not finite."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not (n >= CORRUPT_NORM and n != math.inf):  # the first test also catches NaN
        return IDENTITY
    if q[0] < 0.0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_from_rotvec(vx_rad: float, vy_rad: float, vz_rad: float) -> Quat:
    """Quaternion of a rotation vector of at most 180° (radians): V7 fQuaternionFromRotationVectorDeg.

    The per-sample gyro step of the estimators and the simulator. Below 8° (η² ≤ 0.02) sin(η/2)/η to
    third order is within 2e-7 relative of the exact value (so is the angle); w is then
    taken from |q| = 1, so the result is unit to rounding. That w is never negative, so a vector longer
    than π gives a wrong rotation (as NXP's does): larger turns go through `quat_from_axis_angle`.
    """
    eta2 = vx_rad * vx_rad + vy_rad * vy_rad + vz_rad * vz_rad
    if eta2 <= 0.02:
        k = 0.5 - _ONE_OVER_48 * eta2
    elif eta2 <= 0.06:
        k = 0.5 - _ONE_OVER_48 * eta2 + _ONE_OVER_3840 * eta2 * eta2
    elif eta2 < math.inf:
        eta = math.sqrt(eta2)
        k = math.sin(0.5 * eta) / eta
    else:  # an overflowing (absurd but finite) rate times dt: no meaningful rotation, so none
        return IDENTITY
    x, y, z = vx_rad * k, vy_rad * k, vz_rad * k
    s = x * x + y * y + z * z
    return (math.sqrt(1.0 - s) if s <= 1.0 else 0.0, x, y, z)


def quat_from_axis_angle(axis: Vec3, angle_deg: float) -> Quat:
    """The rotation by angle_deg (right-handed) about `axis` (any length but zero)."""
    # exact trigonometry, any angle: unlike quat_from_rotvec, w goes negative past 180°
    half_rad = 0.5 * math.radians(angle_deg)
    s = math.sin(half_rad) / math.sqrt(dot3(axis, axis))
    return (math.cos(half_rad), axis[0] * s, axis[1] * s, axis[2] * s)


def rotvec_from_quat(q: Quat) -> Vec3:
    """Rotation vector (radians, angle in [-pi, pi]) of the unit quaternion q."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * math.atan2(s, w) / s
    return (x * k, y * k, z * k)


def quat_to_matrix(q: Quat) -> tuple[Vec3, Vec3, Vec3]:
    """Rotation matrix M (rows) of the unit quaternion q: M·v rotates v by q."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def mat_vec(m, v: Vec3) -> Vec3:
    """M·v for a 3×3 matrix given as rows (e.g. `quat_to_matrix`'s), in plain floats."""
    return (
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    )


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """q ⊗ v ⊗ q* for a 3-vector v: v turned by q (build `quat_to_matrix` once to turn several)."""
    return mat_vec(quat_to_matrix(q), v)


def quat_angle_between_deg(a: Quat, b: Quat) -> float:
    """The smallest rotation angle taking a to b, in degrees (0..180): the angle of a* ⊗ b.

    From atan2(|vector part|, |w|), not 2·acos|w|: acos is flat near 1, so it loses the angle near 0°
    (1.7e-6° of error at 1e-7°), while atan2 keeps full relative precision there and near 180°. |w|
    treats q and −q alike. A corrupt input (see `CORRUPT_NORM`) counts as the identity.
    """
    w, x, y, z = quat_mul(quat_conj(quat_normalise(a)), quat_normalise(b))
    return math.degrees(2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w)))


def slerp(q0: Quat, q1: Quat, fraction: float) -> Quat:
    """The rotation `fraction` (0–1) of the way from `q0` to `q1`, the short way round (unit quaternions)."""
    v = rotvec_from_quat(quat_mul(quat_conj(q0), q1))  # its angle is at most π: the shorter arc
    angle_rad = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if angle_rad < 1e-12:
        return quat_normalise(q1)
    part = quat_from_axis_angle(v, math.degrees(angle_rad * fraction))
    return quat_normalise(quat_mul(q0, part))


PARALLEL_SIN = 1e-15
"""|a × b| of two unit vectors below which `shortest_arc` takes them as parallel or opposite."""


def shortest_arc(a: Vec3, b: Vec3, opposite_axis: Vec3 | None = None) -> Quat:
    """The smallest rotation taking direction `a` to direction `b` (any finite, non-zero lengths).

    Opposite vectors (unit |a × b| < `PARALLEL_SIN`, a · b < 0) have no one shortest arc: a half turn
    about any axis perpendicular to `a` serves. The half turn is then about `opposite_axis` (its part
    perpendicular to `a`), or by default about a × x (a × y when `a` is within 26° of ±x, the
    x axis being too close to serve). Parallel ones (the same bound, a · b > 0) give the identity. ValueError for a zero or
    non-finite vector, or an `opposite_axis` along `a`.
    """
    na, nb = math.sqrt(dot3(a, a)), math.sqrt(dot3(b, b))
    if not (na > 0 and nb > 0 and math.isfinite(na) and math.isfinite(nb)):
        raise ValueError("shortest_arc needs two finite, non-zero vectors")
    ua = (a[0] / na, a[1] / na, a[2] / na)
    ub = (b[0] / nb, b[1] / nb, b[2] / nb)
    cos_angle = dot3(ua, ub)
    # The axis without its rounding-noise part along a: near a half turn |a × b| is small, and that
    # noise (~1e-16) would tip the axis out of the plane perpendicular to a, so a would miss b.
    axis = _perpendicular_part(cross3(ua, ub), ua)
    sin_angle = math.sqrt(dot3(axis, axis))
    if sin_angle < PARALLEL_SIN:
        if cos_angle > 0:
            return IDENTITY
        if opposite_axis is None:
            opposite_axis = cross3(ua, (1.0, 0.0, 0.0) if abs(ua[0]) < 0.9 else (0.0, 1.0, 0.0))
        k = _perpendicular_part(opposite_axis, ua)
        n = math.sqrt(dot3(k, k))
        if not n > 1e-9 * math.sqrt(dot3(opposite_axis, opposite_axis)):
            raise ValueError("shortest_arc's opposite_axis must not lie along a")
        return (0.0, k[0] / n, k[1] / n, k[2] / n)
    # the angle from atan2, not from 1 + cos: that sum loses the angle's last digits near a half turn
    half = 0.5 * math.atan2(sin_angle, cos_angle)
    s = math.sin(half) / sin_angle
    return (math.cos(half), axis[0] * s, axis[1] * s, axis[2] * s)


def _perpendicular_part(v: Vec3, unit: Vec3) -> Vec3:
    """v without its component along the unit vector `unit`."""
    d = dot3(v, unit)
    return (v[0] - d * unit[0], v[1] - d * unit[1], v[2] - d * unit[2])


def quat_from_matrix(m) -> Quat:
    """The unit quaternion (w >= 0) of the rotation matrix M (rows; M·v rotates v), by Shepperd's method.

    Shepperd picks the largest of w, x, y, z to divide by, so it stays accurate near 180° (where the
    NXP formula below loses digits): the conversion for matrices from fits and decompositions.
    """
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = (0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s)
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        q = ((m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s)
    elif m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        q = ((m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s)
    else:
        s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
        q = ((m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s)
    return quat_normalise(tuple(float(c) for c in q))  # type: ignore[arg-type]


def quat_from_nxp_matrix(r) -> Quat:
    """Quaternion of NXP's orientation matrix R (global → sensor), as V7 fQuaternionFromRotationMatrix.

    The result, read as a standard rotation, takes sensor vectors into the global frame (it is the
    quaternion of Rᵀ). Renormalised with w >= 0. Kept apart from `quat_from_matrix` so that the NXP
    estimators (eCompass, Kalman initialisation, low-pass) compute what V7 computes, digit for digit.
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


def nxp_matrix_from_quat(q: Quat) -> tuple[Vec3, Vec3, Vec3]:
    """NXP's R (global → sensor) of the quaternion q (sensor → global): the transpose of quat_to_matrix."""
    (a, b, c), (d, e, f), (g, h, i) = quat_to_matrix(q)
    # written out: a nested generator cost 6 % of the reader's time per sample (12 estimators' angles each)
    return (a, d, g), (b, e, h), (c, f, i)


# ---------------------------------------------------------------- numpy (batch) versions

def quat_mul_np(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton product of (..., 4) arrays (the same expression as quat_mul)."""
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


def quat_conj_np(q: np.ndarray) -> np.ndarray:
    """Row-wise quat_conj of (..., 4) arrays."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate_np(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise quat_rotate of (N, 3) vectors by (N, 4) quaternions (the same expression, so the same bits)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    v0, v1, v2 = v[:, 0], v[:, 1], v[:, 2]
    return np.column_stack((
        (1 - 2 * (y * y + z * z)) * v0 + 2 * (x * y - w * z) * v1 + 2 * (x * z + w * y) * v2,
        2 * (x * y + w * z) * v0 + (1 - 2 * (x * x + z * z)) * v1 + 2 * (y * z - w * x) * v2,
        2 * (x * z - w * y) * v0 + 2 * (y * z + w * x) * v1 + (1 - 2 * (x * x + y * y)) * v2,
    ))


def quat_from_rotvec_np(v_rad: np.ndarray) -> np.ndarray:
    """Row-wise quat_from_rotvec for an (N, 3) array of rotation vectors in radians (same series)."""
    eta2 = np.einsum("ij,ij->i", v_rad, v_rad)
    k = 0.5 - _ONE_OVER_48 * eta2
    mid = (eta2 > 0.02) & (eta2 <= 0.06)
    k = np.where(mid, k + _ONE_OVER_3840 * eta2 * eta2, k)
    big = eta2 > 0.06
    if np.any(big):
        eta = np.sqrt(eta2[big])
        k[big] = np.sin(0.5 * eta) / eta
    xyz = v_rad * k[:, None]
    s = np.einsum("ij,ij->i", xyz, xyz)
    w = np.where(s <= 1.0, np.sqrt(np.clip(1.0 - s, 0.0, None)), 0.0)
    return np.column_stack((w, xyz))


def quat_normalise_np(q: np.ndarray) -> np.ndarray:
    """Row-wise quat_normalise of (N, 4) rows: unit, w >= 0, identity where corrupt (same threshold)."""
    n = np.linalg.norm(q, axis=1)
    ok = (n >= CORRUPT_NORM) & (n != np.inf)
    n = np.where(q[:, 0] < 0.0, -n, n)
    out = q / np.where(ok, n, 1.0)[:, None]
    out[~ok] = IDENTITY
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
