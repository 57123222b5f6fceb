"""The 1 g sphere fit of the accelerometer calibration: NXP's algebraic 4/7/10-element solutions, refined.

Every static pose reads `W·R·g + V`; a fit finds V and a symmetric invW that put every pose on the 1 g
sphere (see `accel.py` for the model and its application). Each fit starts from NXP's algebraic
solution (normal equations for 4 elements, smallest eigenvector for 7 and 10) and is refined by
Gauss-Newton on the geometric residual |invW·(x − V)| − 1 g. `dilution` says how well the poses' spread
pins the parameters down. Own small linear-algebra helpers (the symmetric square root, the polar
factor) rather than the magnetic calibration's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MODELS = (4, 7, 10)
MIN_POSES = {4: 4, 7: 6, 10: 9}
"""Poses each model needs: its count of free parameters (the radius is fixed at 1 g), as NXP counts."""


@dataclass(frozen=True)
class SphereFit:
    """A raw sphere/ellipsoid fit: V, symmetric invW, and the per-point residual |invW(x − V)| − 1."""

    model: int
    offset: np.ndarray
    gain_inv: np.ndarray
    residuals: np.ndarray


def sym_sqrt(a: np.ndarray) -> np.ndarray:
    """The symmetric positive square root of a symmetric positive definite matrix (ValueError if not)."""
    a = 0.5 * (a + a.T)
    w, q = np.linalg.eigh(a)
    if not np.all(w > 0):
        raise ValueError("matrix is not positive definite")
    return (q * np.sqrt(w)) @ q.T


def polar_symmetric(m: np.ndarray) -> np.ndarray:
    """The symmetric positive factor P of m = Q·P (what a 1 g sphere fit can identify of invW)."""
    return sym_sqrt(m.T @ m)


# ----------------------------------------------------------------------------------------------
# Fits


def _algebraic(points: np.ndarray, model: int) -> tuple[np.ndarray, np.ndarray]:
    """NXP's algebraic fits (on centred points); returns (V, invW). ValueError when degenerate."""
    c = points.mean(axis=0)
    p = points - c
    x, y, z = p.T
    one = np.ones(len(p))
    if model == 4:
        X = np.column_stack([x, y, z, one])
        beta, *_ = np.linalg.lstsq(X, (p * p).sum(axis=1), rcond=None)
        v = beta[:3] / 2
        r2 = beta[3] + v @ v
        if not r2 > 0:
            raise ValueError("the sphere fit has no real radius")
        return v + c, np.eye(3) / math.sqrt(r2)
    if model == 7:
        X = np.column_stack([x * x, y * y, z * z, x, y, z, one])
        beta = np.linalg.svd(X, full_matrices=True)[2][-1]
        if beta[0] * beta[1] * beta[2] < 0:
            beta = -beta
        a = beta[:3]
        if not np.all(a > 0):
            raise ValueError("the 7-element fit is not an ellipsoid")
        v = -beta[3:6] / (2 * a)
        b2 = -beta[6] + (a * v * v).sum()
        if not b2 > 0:
            raise ValueError("the 7-element fit has no real radius")
        return v + c, np.diag(np.sqrt(a / b2))
    X = np.column_stack([x * x, 2 * x * y, 2 * x * z, y * y, 2 * y * z, z * z, x, y, z, one])
    beta = np.linalg.svd(X, full_matrices=True)[2][-1]
    a = np.array([[beta[0], beta[1], beta[2]], [beta[1], beta[3], beta[4]], [beta[2], beta[4], beta[5]]])
    if np.linalg.det(a) < 0:
        beta = -beta
        a = -a
    v = -0.5 * np.linalg.solve(a, beta[6:9])
    b2 = v @ a @ v - beta[9]
    if not b2 > 0:
        raise ValueError("the 10-element fit has no real radius")
    return v + c, sym_sqrt(a / b2)


def _unpack(p: np.ndarray, model: int) -> tuple[np.ndarray, np.ndarray]:
    v = p[:3]
    if model == 4:
        return v, np.eye(3) * p[3]
    if model == 7:
        return v, np.diag(p[3:6])
    g = np.array([[p[3], p[4], p[5]], [p[4], p[6], p[7]], [p[5], p[7], p[8]]])
    return v, g


def _pack(v: np.ndarray, g: np.ndarray, model: int) -> np.ndarray:
    if model == 4:
        return np.concatenate([v, [np.trace(g) / 3]])
    if model == 7:
        return np.concatenate([v, np.diag(g)])
    return np.concatenate([v, [g[0, 0], g[0, 1], g[0, 2], g[1, 1], g[1, 2], g[2, 2]]])


def _residual_jacobian(points: np.ndarray, p: np.ndarray, model: int) -> tuple[np.ndarray, np.ndarray]:
    """Geometric residual r = |G(x − V)| − 1 and its Jacobian in the packed parameters."""
    v, g = _unpack(p, model)
    y = points - v
    u = y @ g.T
    nu = np.linalg.norm(u, axis=1)
    nu = np.where(nu > 0, nu, 1e-300)
    r = nu - 1.0
    du = u / nu[:, None]  # dr/du
    jv = -(du @ g)  # dr/dV
    if model == 4:
        jg = (du * y).sum(axis=1, keepdims=True)
    elif model == 7:
        jg = du * y
    else:
        cols = []
        for j, k in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
            cols.append(du[:, j] * y[:, k] + (du[:, k] * y[:, j] if j != k else 0.0))
        jg = np.column_stack(cols)
    return r, np.hstack([jv, jg])


def _refine(points: np.ndarray, v: np.ndarray, g: np.ndarray, model: int, iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on the geometric residual, starting from the algebraic fit."""
    p = _pack(v, g, model)
    r, j = _residual_jacobian(points, p, model)
    cost = r @ r
    lam = 1e-6
    for _ in range(iterations):
        h = j.T @ j
        step = np.linalg.lstsq(h + lam * np.diag(np.diag(h) + 1e-12), -j.T @ r, rcond=None)[0]
        p_new = p + step
        r_new, j_new = _residual_jacobian(points, p_new, model)
        cost_new = r_new @ r_new
        if cost_new <= cost:
            small = np.abs(step).max() < 1e-12
            p, r, j, cost = p_new, r_new, j_new, cost_new
            lam = max(lam / 10, 1e-12)
            if small:
                break
        else:
            lam *= 10
            if lam > 1e6:
                break
    return _unpack(p, model)


def fit_sphere(points_g: np.ndarray, model: int, refine: bool = True) -> SphereFit:
    """Fits N×3 pose means to the 1 g sphere with the 4-, 7- or 10-element model.

    Raises ValueError when the points cannot give that model (too few, or a degenerate fit).
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}")
    pts = np.asarray(points_g, dtype=float).reshape(-1, 3)
    if len(pts) < MIN_POSES[model]:
        raise ValueError(f"the {model}-element model needs at least {MIN_POSES[model]} poses")
    v, g = _algebraic(pts, model)
    if refine:
        v, g = _refine(pts, v, g, model)
    g = 0.5 * (g + g.T)
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(g))):
        raise ValueError(f"the {model}-element fit did not converge")
    if not np.all(np.linalg.eigvalsh(g) > 0):
        raise ValueError(f"the {model}-element fit is not positive definite")
    r = np.linalg.norm((pts - v) @ g.T, axis=1) - 1.0
    return SphereFit(model, v, g, r)


def dilution(points_g: np.ndarray, fit: SphereFit) -> float:
    """mg of parameter error per mg of (white) pose error: √max diag((JᵀJ)⁻¹) of the geometric fit."""
    pts = np.asarray(points_g, dtype=float).reshape(-1, 3)
    _, j = _residual_jacobian(pts, _pack(fit.offset, fit.gain_inv, fit.model), fit.model)
    h = j.T @ j
    try:
        cov = np.linalg.inv(h)
    except np.linalg.LinAlgError:
        return math.inf
    d = np.diag(cov)
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        return math.inf
    return float(math.sqrt(d.max()))
