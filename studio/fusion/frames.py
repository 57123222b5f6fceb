"""The NED, Android and Win8 frames: device axes from board axes, accelerometer sign, Euler angles, compass.

Board axes are the `Sample`'s own right-handed axes, with specific force (+1 g up at rest). Each frame
has device axes and a global frame (NXP reference §3.8):

| frame   | device axes from board axes            | accelerometer Gc (flat) | global |
|---------|----------------------------------------|-------------------------|--------|
| NED     | x = board y, y = board x, z = −board z | gravity-positive, +1 g z | NED    |
| Android | x, y, z = board x, y, z                | acceleration-positive, +1 g z | ENU |
| Win8    | x, y, z = board x, y, z                | gravity-positive, −1 g z | ENU    |

The NED device mapping is the 180° rotation about (board x + board y)/√2, so a board→ENU quaternion
(w, x, y, z) is the NED device→NED quaternion (w, y, x, −z) and vice versa (the Toolbox's swap of
q1/q2 and negation of q3).

Angles follow V7 orientation.c: NED roll about x (−180…180), pitch about y (−90…90); Android and Win8
pitch about x (−180…180), roll about y (−90…90) (Android: positive when x moves toward z, the legacy
orientation sensor); yaw 0…360; compass = yaw except Win8 (360° − yaw). Gimbal lock (|pitch| or
|roll| = 90°, cos below 1e-9) uses NXP's alternative yaw formulas.
"""

from __future__ import annotations

import math

import numpy as np

from studio.rotations import Quat, nxp_matrix_from_quat, nxp_matrix_from_quat_np

FRAMES = ("NED", "Android", "Win8")

_LOCK_COS = 1e-9  # |cos| of the locked angle below which NXP's gimbal-lock branch is taken
_DEG = 180.0 / math.pi

Vec3 = tuple[float, float, float]


def check_frame(frame: str) -> str:
    """The canonical spelling of `frame` (case-insensitive); ValueError if unknown."""
    for f in FRAMES:
        if f.lower() == str(frame).lower():
            return f
    raise ValueError(f"unknown frame {frame!r}; choose one of {', '.join(FRAMES)}")


def device_vec(frame: str, v: Vec3) -> Vec3:
    """A board-axis vector (gyro, mag) in the frame's device axes."""
    if frame == "NED":
        return (v[1], v[0], -v[2])
    return v


def device_accel(frame: str, a_g: Vec3) -> Vec3:
    """A board specific-force reading as the frame's accelerometer reading Gc (its axes and sign)."""
    if frame == "NED":
        return (-a_g[1], -a_g[0], a_g[2])
    if frame == "Win8":
        return (-a_g[0], -a_g[1], -a_g[2])
    return a_g


def frame_quat_from_enu(frame: str, q: Quat) -> Quat:
    """The frame's output quaternion (device → global) from a board → ENU quaternion."""
    if frame == "NED":
        return (q[0], q[2], q[1], -q[3])
    return q


def enu_quat_from_frame(frame: str, q: Quat) -> Quat:
    """The board → ENU quaternion from a frame's output quaternion (inverse of frame_quat_from_enu)."""
    return frame_quat_from_enu(frame, q)  # the NED mapping is its own inverse


_NED_QUAT_ORDER, _NED_QUAT_SIGN = [0, 2, 1, 3], np.array([1.0, 1.0, 1.0, -1.0])
_NED_VEC_ORDER, _NED_VEC_SIGN = [1, 0, 2], np.array([1.0, 1.0, -1.0])


def frame_quat_from_enu_np(frame: str, q: np.ndarray) -> np.ndarray:
    """Row-wise frame_quat_from_enu of (N, 4) quaternions (its own inverse too); NaN rows stay NaN."""
    if frame == "NED":
        return q[:, _NED_QUAT_ORDER] * _NED_QUAT_SIGN
    return q


def enu_quat_from_frame_np(frame: str, q: np.ndarray) -> np.ndarray:
    """Row-wise enu_quat_from_frame of (N, 4) frame quaternions; NaN rows stay NaN."""
    return frame_quat_from_enu_np(frame, q)


def device_vec_np(frame: str, v: np.ndarray) -> np.ndarray:
    """Row-wise device_vec of (N, 3) board-axis vectors; NaN rows stay NaN."""
    if frame == "NED":
        return v[:, _NED_VEC_ORDER] * _NED_VEC_SIGN
    return v


def _wrap360(psi: float) -> float:
    if psi < 0.0:
        psi += 360.0
    if psi >= 360.0:
        psi = 0.0
    return psi


def _asin_deg(x: float) -> float:
    return math.degrees(math.asin(max(-1.0, min(1.0, x))))


def angles_from_nxp_matrix(frame: str, r) -> tuple[float, float, float, float]:
    """(roll, pitch, yaw, compass) in degrees from the frame's NXP matrix R (global → device)."""
    if frame == "NED":
        the = _asin_deg(-r[0][2])
        phi = math.degrees(math.atan2(r[1][2], r[2][2]))
        if phi >= 180.0:
            phi = -180.0
        if math.hypot(r[0][0], r[0][1]) < _LOCK_COS:
            the = 90.0 if -r[0][2] > 0 else -90.0
            if the > 0:
                psi = math.degrees(math.atan2(r[2][1], r[1][1])) + phi
            else:
                psi = math.degrees(math.atan2(-r[2][1], r[1][1])) - phi
        else:
            psi = math.degrees(math.atan2(r[0][1], r[0][0]))
        psi = _wrap360(psi % 360.0)
        return phi, the, psi, psi
    if frame == "Android":
        phi = _asin_deg(r[0][2])
        the = math.degrees(math.atan2(-r[1][2], r[2][2]))
        if the >= 180.0:
            the = -180.0
        if math.hypot(r[0][0], r[0][1]) < _LOCK_COS:
            phi = 90.0 if r[0][2] > 0 else -90.0
            if phi > 0:
                psi = math.degrees(math.atan2(r[1][0], r[1][1])) - the
            else:
                psi = math.degrees(math.atan2(r[1][0], r[1][1])) + the
        else:
            psi = math.degrees(math.atan2(-r[0][1], r[0][0]))
        psi = _wrap360(psi % 360.0)
        return phi, the, psi, psi
    # Win8
    if r[2][2] == 0.0:
        phi = -90.0 if r[0][2] >= 0.0 else 90.0
    else:
        phi = math.degrees(math.atan(-r[0][2] / r[2][2]))
    the = _asin_deg(r[1][2])
    if r[2][2] < 0.0:
        the = 180.0 - the
    if the >= 180.0:
        the -= 360.0
    if math.hypot(r[1][0], r[1][1]) < _LOCK_COS:
        the = 90.0 if r[1][2] > 0 else -90.0
        if the > 0:
            psi = math.degrees(math.atan2(r[0][1], r[0][0])) - phi
        else:
            psi = math.degrees(math.atan2(r[0][1], r[0][0])) + phi
    else:
        psi = math.degrees(math.atan2(-r[1][0], r[1][1]))
        if abs(the) >= 90.0:
            psi += 180.0
    psi = _wrap360(psi % 360.0)
    rho = 360.0 - psi
    if rho >= 360.0:
        rho = 0.0
    return phi, the, psi, rho


def angles_from_quat(frame: str, q: Quat) -> tuple[float, float, float, float]:
    """(roll, pitch, yaw, compass) in degrees of the frame's output quaternion q (device → global)."""
    return angles_from_nxp_matrix(frame, nxp_matrix_from_quat(q))


def android_get_orientation_deg(q: Quat) -> dict[str, float]:
    """SensorManager.getOrientation's angles (degrees) for an Android-frame quaternion (device → ENU).

    azimuth = atan2(M01, M11) in (−180, 180], pitch = asin(−M21) in [−90, 90],
    roll = atan2(−M20, M22) in (−180, 180], M the device → world matrix (getRotationMatrix's R).
    """
    w, x, y, z = q
    m01 = 2 * (x * y - w * z)
    m11 = 1 - 2 * (x * x + z * z)
    m21 = 2 * (y * z + w * x)
    m20 = 2 * (x * z - w * y)
    m22 = 1 - 2 * (x * x + y * y)
    return {
        "azimuth": math.degrees(math.atan2(m01, m11)),
        "pitch": _asin_deg(-m21),
        "roll": math.degrees(math.atan2(-m20, m22)),
    }


def angles_from_quat_np(frame: str, q: np.ndarray) -> np.ndarray:
    """(N, 4) roll, pitch, yaw, compass in degrees for (N, 4) frame quaternions; NaN rows stay NaN."""
    r = nxp_matrix_from_quat_np(q)
    with np.errstate(invalid="ignore", divide="ignore"):
        if frame == "NED":
            the = np.degrees(np.arcsin(np.clip(-r[:, 0, 2], -1, 1)))
            phi = np.degrees(np.arctan2(r[:, 1, 2], r[:, 2, 2]))
            phi = np.where(phi >= 180.0, -180.0, phi)
            lock = np.hypot(r[:, 0, 0], r[:, 0, 1]) < _LOCK_COS
            up = -r[:, 0, 2] > 0
            psi = np.degrees(np.arctan2(r[:, 0, 1], r[:, 0, 0]))
            psi_up = np.degrees(np.arctan2(r[:, 2, 1], r[:, 1, 1])) + phi
            psi_dn = np.degrees(np.arctan2(-r[:, 2, 1], r[:, 1, 1])) - phi
            psi = np.where(lock, np.where(up, psi_up, psi_dn), psi)
            the = np.where(lock, np.where(up, 90.0, -90.0), the)
            psi = _wrap360_np(psi)
            return np.column_stack((phi, the, psi, psi))
        if frame == "Android":
            phi = np.degrees(np.arcsin(np.clip(r[:, 0, 2], -1, 1)))
            the = np.degrees(np.arctan2(-r[:, 1, 2], r[:, 2, 2]))
            the = np.where(the >= 180.0, -180.0, the)
            lock = np.hypot(r[:, 0, 0], r[:, 0, 1]) < _LOCK_COS
            up = r[:, 0, 2] > 0
            base = np.degrees(np.arctan2(r[:, 1, 0], r[:, 1, 1]))
            psi = np.degrees(np.arctan2(-r[:, 0, 1], r[:, 0, 0]))
            psi = np.where(lock, np.where(up, base - the, base + the), psi)
            phi = np.where(lock, np.where(up, 90.0, -90.0), phi)
            psi = _wrap360_np(psi)
            return np.column_stack((phi, the, psi, psi))
        rzz = r[:, 2, 2]
        phi = np.where(
            rzz == 0.0,
            np.where(r[:, 0, 2] >= 0.0, -90.0, 90.0),
            np.degrees(np.arctan(-r[:, 0, 2] / np.where(rzz == 0.0, 1.0, rzz))),
        )
        the = np.degrees(np.arcsin(np.clip(r[:, 1, 2], -1, 1)))
        the = np.where(rzz < 0.0, 180.0 - the, the)
        the = np.where(the >= 180.0, the - 360.0, the)
        lock = np.hypot(r[:, 1, 0], r[:, 1, 1]) < _LOCK_COS
        up = r[:, 1, 2] > 0
        base = np.degrees(np.arctan2(r[:, 0, 1], r[:, 0, 0]))
        psi = np.degrees(np.arctan2(-r[:, 1, 0], r[:, 1, 1]))
        psi = np.where(np.abs(the) >= 90.0, psi + 180.0, psi)
        psi = np.where(lock, np.where(up, base - phi, base + phi), psi)
        the = np.where(lock, np.where(up, 90.0, -90.0), the)
        psi = _wrap360_np(psi)
        rho = 360.0 - psi
        rho = np.where(rho >= 360.0, 0.0, rho)
        return np.column_stack((phi, the, psi, rho))


def _wrap360_np(psi: np.ndarray) -> np.ndarray:
    psi = np.mod(psi, 360.0)
    return np.where(psi >= 360.0, 0.0, psi)
