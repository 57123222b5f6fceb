"""Quaternion arithmetic on (w, x, y, z) tuples and numpy arrays: the one place for rotation maths helpers."""

from __future__ import annotations

import math

import numpy as np

from studio.samples import Quat, Vec3

IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)


def multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product a ⊗ b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def conjugate(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def normalise(q: Quat) -> Quat:
    """Unit quaternion with w ≥ 0; identity when the norm is (near) zero or not finite."""
    n = math.sqrt(sum(c * c for c in q))
    if not math.isfinite(n) or n < 1e-12:
        return IDENTITY
    s = 1.0 / n if q[0] >= 0 else -1.0 / n
    return (q[0] * s, q[1] * s, q[2] * s, q[3] * s)


def from_rotation_vector(v_rad: Vec3) -> Quat:
    """The rotation by |v| radians about v/|v|."""
    angle = math.sqrt(v_rad[0] ** 2 + v_rad[1] ** 2 + v_rad[2] ** 2)
    if angle < 1e-12:
        return (1.0, 0.5 * v_rad[0], 0.5 * v_rad[1], 0.5 * v_rad[2])
    s = math.sin(0.5 * angle) / angle
    return (math.cos(0.5 * angle), v_rad[0] * s, v_rad[1] * s, v_rad[2] * s)


def from_axis_angle(axis: Vec3, angle_deg: float) -> Quat:
    n = math.sqrt(sum(c * c for c in axis))
    a = math.radians(angle_deg)
    return from_rotation_vector((axis[0] / n * a, axis[1] / n * a, axis[2] / n * a))


def to_matrix(q: Quat) -> np.ndarray:
    """The 3×3 rotation matrix R with R·v = q ⊗ v ⊗ q*."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotate(q: Quat, v: Vec3) -> Vec3:
    """q ⊗ v ⊗ q*: the vector v expressed after rotation by q."""
    r = to_matrix(q) @ np.asarray(v, dtype=float)
    return (float(r[0]), float(r[1]), float(r[2]))


def angle_between_deg(a: Quat, b: Quat) -> float:
    """The smallest rotation angle taking a to b, in degrees (0..180)."""
    dot = abs(sum(x * y for x, y in zip(normalise(a), normalise(b))))
    return math.degrees(2.0 * math.acos(min(1.0, dot)))


def from_matrix(r: np.ndarray) -> Quat:
    """The unit quaternion (w ≥ 0) of the rotation matrix `r` (Shepperd's method, stable near 180°)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        q = ((r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s)
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        q = ((r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s)
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        q = ((r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s)
    return normalise(tuple(float(c) for c in q))  # type: ignore[arg-type]
