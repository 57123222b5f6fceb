"""Rotation truth for the tests from scipy's Rotation, never from the studio's own quaternion code.

scipy stores quaternions scalar-last (x, y, z, w); the studio's are scalar-first (w, x, y, z). Every
conversion between the two goes through `wxyz` and `rotation` here, so that a test's truth and its
check cannot share a bug with `studio.rotations`.

`frame_angles_deg` derives each frame's (roll, pitch, yaw, compass) from a rotation matrix with scipy's
`as_euler`, from the frame definitions of docs/fusion.md and the NXP reference §3.8:
- NXP's R (global → device) is Mᵀ, M the device → global matrix of the frame's output quaternion.
- NED: device axes x = board y, y = board x, z = −board z, global NED (the same swap of ENU):
  M_NED = P·M_ENU·P with P that swap. R = Rx(φ)Ry(θ)Rz(ψ) in *clockwise* (frame-rotation) matrices,
  i.e. M = Rz(ψ)Ry(θ)Rx(φ) in active ones: scipy's intrinsic "ZYX" gives (ψ, θ, φ), θ in ±90°.
- Android: device = board, global ENU. R = Rx(θ)Ry(φ)Rz(ψ) in *anticlockwise* (active) matrices, so
  M = Rᵀ = Rz(−ψ)Ry(−φ)Rx(−θ): "ZYX" gives (−ψ, −φ, −θ), φ in ±90°.
- Win8: device = board, global ENU. R = Ry(φ)Rx(θ)Rz(ψ) clockwise, M = Rz(ψ)Rx(θ)Ry(φ): "ZXY" gives
  (ψ, θ, φ) with θ in ±90°. Win8 wants φ in ±90° and θ in ±180° instead, so when |φ| > 90° the other
  solution of the same matrix is taken: (ψ + 180°, 180° − θ, φ ∓ 180°).
- Yaw wraps to [0, 360); compass is yaw, except Win8's 360° − yaw. Away from gimbal lock only.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

NED_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Board → NED device axes, and equally ENU → NED global axes (its own inverse)."""


def wxyz(r: Rotation) -> np.ndarray:
    """scipy (x, y, z, w) → studio (w, x, y, z): (4,) for one rotation, (N, 4) for many."""
    return np.roll(r.as_quat(), 1, axis=-1)


def rotation(q_wxyz) -> Rotation:
    """studio (w, x, y, z), one (4,) or (N, 4), → scipy Rotation."""
    return Rotation.from_quat(np.roll(np.asarray(q_wxyz, dtype=float), -1, axis=-1))


def about(axis: str | tuple, deg: float) -> Rotation:
    """The active right-handed rotation by `deg` about a named ("x", "y", "z") or given axis."""
    v = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}[axis] if isinstance(axis, str) else axis
    v = np.asarray(v, dtype=float)
    return Rotation.from_rotvec(np.radians(deg) * v / np.linalg.norm(v))


def angle_deg(q_a, q_b) -> np.ndarray:
    """The angle (degrees) of the rotation between studio quaternions a and b, per row (one row broadcasts);
    NaN rows stay NaN."""
    a, b = np.broadcast_arrays(np.atleast_2d(np.asarray(q_a, float)), np.atleast_2d(np.asarray(q_b, float)))
    out = np.full(len(a), np.nan)
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    if ok.any():
        out[ok] = np.degrees((rotation(a[ok]).inv() * rotation(b[ok])).magnitude())
    return out if np.ndim(q_a) > 1 or np.ndim(q_b) > 1 else out[0]


def global_to_device(q_wxyz) -> np.ndarray:
    """(3, 3) or (N, 3, 3) NXP R of quaternions q (device → global): global vectors into device axes.

    For a board pose (board → ENU) that is the matrix taking ENU vectors into board axes."""
    return np.swapaxes(rotation(q_wxyz).as_matrix(), -1, -2)


def frame_angles_deg(frame: str, board_to_enu: Rotation) -> tuple[float, float, float, float]:
    """(roll, pitch, yaw, compass) of a board pose (board → ENU) in the frame, by the module docstring."""
    m = board_to_enu.as_matrix()
    if frame == "NED":
        psi, theta, phi = Rotation.from_matrix(NED_SWAP @ m @ NED_SWAP).as_euler("ZYX", degrees=True)
        compass = psi % 360.0
        return float(phi), float(theta), float(psi % 360.0), float(compass)
    if frame == "Android":
        a, b, c = Rotation.from_matrix(m).as_euler("ZYX", degrees=True)
        return float(-b), float(-c), float(-a % 360.0), float(-a % 360.0)
    if frame == "Win8":
        psi, theta, phi = Rotation.from_matrix(m).as_euler("ZXY", degrees=True)
        if abs(phi) > 90.0:
            psi, theta, phi = psi + 180.0, 180.0 - theta, phi - 180.0 * np.sign(phi)
        theta = (theta + 180.0) % 360.0 - 180.0
        return float(phi), float(theta), float(psi % 360.0), float((360.0 - psi % 360.0) % 360.0)
    raise ValueError(frame)


def angle_diff_deg(a, b):
    """a − b wrapped to (−180, 180]: for comparing angles near the 0/360 seam."""
    return (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0
