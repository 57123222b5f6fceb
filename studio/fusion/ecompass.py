"""Accelerometer + magnetometer eCompass (NXP Q6MA), NED frame: orientation from gravity and the field.

Minimal first version for the walking skeleton; the full NXP construction in all frames with the
orientation low-pass comes with the fusion issue.
"""

from __future__ import annotations

import math

import numpy as np

from studio.samples import Orientation, Sample, is_finite_vec


def _quat_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z, w >= 0) of the rotation matrix `r` (rotates device vectors to global)."""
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
    n = math.sqrt(sum(c * c for c in q))
    q = tuple(c / n for c in q)
    return q if q[0] >= 0 else tuple(-c for c in q)  # type: ignore[return-value]


class ECompass:
    """Tilt-compensated compass from one accelerometer and one magnetometer reading."""

    name = "ecompass"

    def __init__(self, frame: str = "NED") -> None:
        self.frame = frame
        self.skipped = 0

    def reset(self) -> None:
        self.skipped = 0

    def update(self, sample: Sample) -> Orientation | None:
        if not (is_finite_vec(sample.accel_g) and is_finite_vec(sample.mag_ut)):
            if sample.accel_g is not None or sample.mag_ut is not None:
                self.skipped += 1
            return None
        # NED device axes from board axes: x = board y, y = board x, z = -board z; gravity-positive.
        ax, ay, az = sample.accel_g
        mx, my, mz = sample.mag_ut
        g = np.array([ay, ax, -az]) * -1.0  # specific force up → gravity down (+z when flat)
        b = np.array([my, mx, -mz])
        z = g / (np.linalg.norm(g) or 1.0)
        y = np.cross(z, b)
        ny = np.linalg.norm(y)
        if ny < 1e-9:
            self.skipped += 1
            return None
        y /= ny
        x = np.cross(y, z)
        r_global_to_device = np.column_stack((x, y, z))  # NXP R: columns are global axes in device coords
        r_device_to_global = r_global_to_device.T
        q = _quat_from_matrix(r_device_to_global)
        r = r_global_to_device
        pitch = math.degrees(math.asin(max(-1.0, min(1.0, -r[0, 2]))))
        roll = math.degrees(math.atan2(r[1, 2], r[2, 2]))
        yaw = math.degrees(math.atan2(r[0, 1], r[0, 0])) % 360.0
        return Orientation(sample.t_s, self.name, self.frame, q, roll, pitch, yaw, yaw)
