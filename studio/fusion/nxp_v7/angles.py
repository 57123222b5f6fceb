"""Roll, pitch, yaw and compass heading of NXP-convention quaternions, by NXP's per-frame angle definitions.

NED: roll/pitch/yaw about x/y/z, compass = yaw. Android: roll = asin(R[0,2]), pitch = atan2(−R[1,2], R[2,2]),
compass = yaw. Win8: Microsoft's roll/pitch, compass = 360 − yaw. Computed in float64 with the exact
trigonometric functions (NXP uses its own approximations, good to about 1e-3°), general case only.
"""

from __future__ import annotations

import numpy as np


def matrices(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) NXP rotation matrices (columns: global axes in the sensor frame) of (n, 4) quaternions."""
    q0, q1, q2, q3 = (q[:, i] for i in range(4))
    r = np.empty((len(q), 3, 3))
    r[:, 0, 0] = 2 * (q0 * q0 + q1 * q1) - 1
    r[:, 0, 1] = 2 * (q1 * q2 + q0 * q3)
    r[:, 0, 2] = 2 * (q1 * q3 - q0 * q2)
    r[:, 1, 0] = 2 * (q1 * q2 - q0 * q3)
    r[:, 1, 1] = 2 * (q0 * q0 + q2 * q2) - 1
    r[:, 1, 2] = 2 * (q2 * q3 + q0 * q1)
    r[:, 2, 0] = 2 * (q1 * q3 + q0 * q2)
    r[:, 2, 1] = 2 * (q2 * q3 - q0 * q1)
    r[:, 2, 2] = 2 * (q0 * q0 + q3 * q3) - 1
    return r


def _wrap360(a: np.ndarray) -> np.ndarray:
    a = np.where(a < 0, a + 360.0, a)
    return np.where(a >= 360.0, 0.0, a)


def angles_deg(q: np.ndarray, frame: str) -> np.ndarray:
    """(n, 4) roll, pitch, yaw, compass in degrees for `frame` (NED, Android, Win8)."""
    r = matrices(np.asarray(q, dtype=np.float64))
    deg = np.degrees
    if frame == "NED":
        pitch = deg(np.arcsin(np.clip(-r[:, 0, 2], -1, 1)))
        roll = deg(np.arctan2(r[:, 1, 2], r[:, 2, 2]))
        roll = np.where(roll == 180.0, -180.0, roll)
        yaw = _wrap360(deg(np.arctan2(r[:, 0, 1], r[:, 0, 0])))
        compass = yaw
    elif frame == "Android":
        roll = deg(np.arcsin(np.clip(r[:, 0, 2], -1, 1)))
        pitch = deg(np.arctan2(-r[:, 1, 2], r[:, 2, 2]))
        pitch = np.where(pitch == 180.0, -180.0, pitch)
        yaw = _wrap360(deg(np.arctan2(-r[:, 0, 1], r[:, 0, 0])))
        compass = yaw
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            roll = np.where(r[:, 2, 2] == 0, np.where(r[:, 0, 2] >= 0, -90.0, 90.0),
                            deg(np.arctan(-r[:, 0, 2] / r[:, 2, 2])))
        pitch = deg(np.arcsin(np.clip(r[:, 1, 2], -1, 1)))
        pitch = np.where(r[:, 2, 2] < 0, 180.0 - pitch, pitch)
        pitch = np.where(pitch >= 180.0, pitch - 360.0, pitch)
        yaw = deg(np.arctan2(-r[:, 1, 0], r[:, 1, 1]))
        yaw = _wrap360(np.where(np.abs(pitch) >= 90.0, yaw + 180.0, yaw))
        compass = 360.0 - yaw
        compass = np.where(compass >= 360.0, 0.0, compass)
    return np.stack([roll, pitch, yaw, compass], axis=1)
