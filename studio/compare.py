"""Comparing two boards on one rigid mount: the fixed mounting rotation between them, and their angle differences.

Two rigidly mounted boards A and B see the same motion: for every instant, ω_A = R·ω_B + c_ω and
f_A = R·f_B + c_f, where R rotates B-axis vectors into A axes and the constant terms absorb each
board's gyro bias and accelerometer offset. `estimate_mounting` pairs samples by host time and
solves for R by Kabsch's method (SVD) on the centred gyro and accelerometer vectors, each set
normalised by its own spread, so neither bias nor offset nor the lever arm's small centripetal
term distorts the rotation. Then B's orientation, aligned to A, is q_B ⊗ q_R⁻¹ (q_R the quaternion of R).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.rotations import IDENTITY, quat_angle_between_deg, quat_conj, quat_from_matrix, quat_mul, quat_normalise
from studio.samples import Quat


@dataclass(frozen=True, slots=True)
class MountingParams:
    """How samples are paired and chosen."""

    max_pair_gap_s: float = 0.004
    """Largest host-time difference between two paired samples, s (default 4 ms: half a 125 Hz period)."""
    min_rate_dps: float = 10.0
    """Gyro pairs are used only when |ω| exceeds this, °/s: slow rates carry mostly bias and noise."""
    min_pairs: int = 50


@dataclass(frozen=True, slots=True)
class MountingEstimate:
    """R (as a quaternion) with B-axis vectors into A axes; `residual_deg` is the rms angle left between pairs."""

    quat_wxyz: Quat
    angle_deg: float
    """Total angle of the mounting rotation."""
    residual_deg: float
    pairs_used: int
    reasons: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.pairs_used > 0 and not self.reasons


def pair_by_time(t_a: np.ndarray, t_b: np.ndarray, max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of nearest-in-time pairs no further apart than `max_gap_s`."""
    t_a, t_b = np.asarray(t_a, float), np.asarray(t_b, float)
    order = np.argsort(t_b)
    tb = t_b[order]
    pos = np.clip(np.searchsorted(tb, t_a), 1, max(len(tb) - 1, 1))
    left, right = tb[pos - 1], tb[np.minimum(pos, len(tb) - 1)]
    nearest = np.where(np.abs(t_a - left) <= np.abs(right - t_a), pos - 1, np.minimum(pos, len(tb) - 1))
    gap = np.abs(tb[nearest] - t_a)
    keep = gap <= max_gap_s
    return np.nonzero(keep)[0], order[nearest[keep]]


def _kabsch_h(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Σ b̃ ãᵀ of the centred sets, normalised by their spread (so sets of other units weigh alike)."""
    a_c, b_c = a - a.mean(axis=0), b - b.mean(axis=0)
    scale = float(np.sum(a_c * a_c) + np.sum(b_c * b_c)) or 1.0
    return (b_c.T @ a_c) / scale


def estimate_mounting(t_a, gyro_a_dps, accel_a_g, t_b, gyro_b_dps, accel_b_g,
                      params: MountingParams = MountingParams()) -> MountingEstimate:
    """The rotation taking board B's axes to board A's, from simultaneous gyro and accelerometer readings."""
    ia, ib = pair_by_time(t_a, t_b, params.max_pair_gap_s)
    ga, gb = np.asarray(gyro_a_dps, float)[ia], np.asarray(gyro_b_dps, float)[ib]
    aa, ab = np.asarray(accel_a_g, float)[ia], np.asarray(accel_b_g, float)[ib]
    finite_g = np.all(np.isfinite(ga), axis=1) & np.all(np.isfinite(gb), axis=1)
    moving = finite_g & (np.linalg.norm(ga, axis=1) > params.min_rate_dps)
    finite_a = np.all(np.isfinite(aa), axis=1) & np.all(np.isfinite(ab), axis=1)
    n = int(moving.sum() + finite_a.sum())
    if n < params.min_pairs:
        return MountingEstimate(IDENTITY, 0.0, math.nan, n, (
            f"only {n} usable sample pairs (need {params.min_pairs}): move both boards together, "
            "and check both are streaming",))
    h = np.zeros((3, 3))
    if moving.sum() >= 3:
        h += _kabsch_h(ga[moving], gb[moving])
    if finite_a.sum() >= 3:
        h += _kabsch_h(aa[finite_a], ab[finite_a])
    u, s, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    reasons = []
    if s[1] < 1e-3 * max(s[0], 1e-12):
        reasons.append("the motion turned about one axis only: turn the boards about a second axis too")
    residuals = []
    for a, b, mask in ((ga, gb, moving), (aa, ab, finite_a)):
        if mask.sum():
            rb = (r @ (b[mask] - b[mask].mean(axis=0)).T).T
            ac = a[mask] - a[mask].mean(axis=0)
            cos = np.sum(rb * ac, axis=1) / (np.linalg.norm(rb, axis=1) * np.linalg.norm(ac, axis=1) + 1e-12)
            residuals.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    residual = float(np.sqrt(np.mean(np.concatenate(residuals) ** 2))) if residuals else math.nan
    q = quat_from_matrix(r)
    return MountingEstimate(q, quat_angle_between_deg(q, IDENTITY), residual, n, tuple(reasons))


def aligned(q_b_to_enu: Quat, mounting: MountingEstimate | Quat) -> Quat:
    """Board B's pose expressed for A's axes: q_B ⊗ q_R⁻¹ (equal to A's pose when both are right)."""
    q_r = mounting.quat_wxyz if isinstance(mounting, MountingEstimate) else mounting
    return quat_normalise(quat_mul(q_b_to_enu, quat_conj(q_r)))


def wrap_deg(x: np.ndarray | float):
    """Angles wrapped to [−180, 180)."""
    return (np.asarray(x) + 180.0) % 360.0 - 180.0
