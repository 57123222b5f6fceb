"""A hard-iron estimate from the gyro: the magnetometer minus its hard iron turns with the board, so the offset is the part that does not turn.

Why. A sphere fit needs the board turned through most directions; a phone carried while walking covers
a band of them, and its fits come late and are poor (tyrex's clean walks: a whole walk's 4-element fit is
2–27 µT off Android's hard iron). The gyro tells how the board turned between two readings, which
gives the hard iron V without any coverage: with C the rotation from the board at reading j to the
board at reading k (integrated gyro), m_k − V = C·(m_j − V), i.e. (I − C)·V = m_k − C·m_j, three
linear equations per pair. A turn about one axis leaves V along that axis unknown (a phone held flat
and turned about the vertical: its vertical offset), which `sigma_ut` says; the heading then hardly
depends on it.

How. Each magnetometer reading is paired with the one `lag_s` earlier; the pairs' normal equations are
summed with an exponential memory (`memory_s`, so a changed environment takes over), pairs far off the
current estimate are left out (a field that changed along the walk, a magnet), and V is solved after
every reading from the readings up to it only (causal: a live tool could run it sample by sample).
The gyro must be bias-compensated to about 1 °/s (a 1 °/s offset over 0.5 s moves a 50 µT field by
0.4 µT); soft iron is not estimated (the 4-element model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.rotations import quat_from_rotvec, quat_mul, quat_to_matrix


@dataclass(frozen=True, slots=True)
class GyroHardIronParams:
    """The estimator's settings (units in the names)."""

    lag_s: float = 0.5
    """Time between the two readings of a pair: long enough for the board to turn, short enough that the
    gyro's offset and the walk through the building's field change little."""
    memory_s: float = 60.0
    """Time constant of the exponential memory of the sums (a new environment takes over after about this)."""
    outlier_k: float = 4.0
    """A pair whose residual is above this many times the running RMS residual is left out."""
    outlier_floor_ut: float = 3.0
    """...but never below this residual (µT): noise alone must not cut pairs."""
    field_tol: float = 0.2
    """A pair is left out when either reading's |m − V| is further than this share from the running field
    strength (after the warm-up): the earth's field keeps its strength as the board turns, a field that
    changes along the walk (steel in a building) does not, and it is what would pull V off."""
    residual_pairs: int = 3000
    """Pairs the running mean square residual averages over (once that many are kept)."""
    field_after_pairs: int = 500
    """Pairs summed before the field strength judges any (an early V gives a wrong strength)."""
    field_memory_s: float = 10.0
    """Time over which the running field strength averages."""
    warmup_pairs: int = 50
    """Pairs summed before any is left out as an outlier (the estimate is not yet one to judge by)."""
    usable_sigma_ut: float = 3.0
    """The estimate is usable when its standard error along the best two of its three directions is below
    this (µT): the least-known direction is the axis the board turned about, which the heading hardly needs."""


@dataclass(frozen=True, slots=True)
class HardIronTrack:
    """The estimate after each magnetometer reading (rows of the input that carry a new reading)."""

    rows: np.ndarray
    """(n,) input rows of the readings."""
    hard_iron_ut: np.ndarray
    """(n, 3) V after each reading (NaN before the sums can be solved)."""
    sigma_ut: np.ndarray
    """(n, 3) standard errors of V along the principal directions of its uncertainty, smallest first."""
    field_ut: np.ndarray
    """(n,) |m − V| of the reading (µT)."""

    def usable(self, params: GyroHardIronParams) -> np.ndarray:
        """(n,) whether the estimate after each reading is usable (`GyroHardIronParams.usable_sigma_ut`)."""
        return np.isfinite(self.sigma_ut[:, 1]) & (self.sigma_ut[:, 1] < params.usable_sigma_ut)


def new_readings(mag_ut: np.ndarray) -> np.ndarray:
    """(N,) True on rows whose magnetometer reading is finite and not the previous row's held again
    (inputs put on the gyro's clock repeat each reading until the next)."""
    ok = np.isfinite(mag_ut).all(axis=1)
    same = np.zeros(len(mag_ut), bool)
    same[1:] = ok[:-1] & np.all(mag_ut[1:] == mag_ut[:-1], axis=1)
    return ok & ~same


def board_turns(t_s: np.ndarray, gyro_dps: np.ndarray) -> np.ndarray:
    """(N, 3, 3) board → start-frame rotation at each row, the gyro integrated (each rate held from its
    row to the next; rows without a rate hold the last)."""
    n = len(t_s)
    out = np.empty((n, 3, 3))
    q = (1.0, 0.0, 0.0, 0.0)
    w = (0.0, 0.0, 0.0)
    rate = np.radians(gyro_dps)
    ok = np.isfinite(rate).all(axis=1)
    t_prev = float(t_s[0]) if n else 0.0
    for i in range(n):
        t = float(t_s[i])
        dt = t - t_prev
        if dt > 0.0 and math.isfinite(dt):
            q = quat_mul(q, quat_from_rotvec(w[0] * dt, w[1] * dt, w[2] * dt))
        t_prev = t if math.isfinite(t) else t_prev
        if ok[i]:
            w = tuple(rate[i].tolist())
        out[i] = quat_to_matrix(q)
    return out


def track_hard_iron(t_s: np.ndarray, gyro_dps: np.ndarray, mag_ut: np.ndarray,
                    params: GyroHardIronParams = GyroHardIronParams()) -> HardIronTrack:
    """The causal estimate of V after each new magnetometer reading of rows (t_s (N,) increasing, gyro_dps
    and raw mag_ut (N, 3), NaN = no reading), as the module docstring describes."""
    rows = np.flatnonzero(new_readings(mag_ut) & np.isfinite(t_s))
    n = len(rows)
    hard = np.full((n, 3), np.nan)
    sigma = np.full((n, 3), np.nan)
    if n == 0:
        return HardIronTrack(rows, hard, sigma, np.full(0, np.nan))
    turns = board_turns(t_s, gyro_dps)[rows]
    t = t_s[rows]
    m = mag_ut[rows]
    j = np.searchsorted(t, t - params.lag_s, side="right") - 1
    gap_s = t - t[np.clip(j, 0, None)]
    paired = (j >= 0) & (gap_s > 0.5 * params.lag_s) & (gap_s < 1.5 * params.lag_s)
    j = np.clip(j, 0, None)
    c = np.einsum("nji,njk->nik", turns, turns[j])  # board at j → board at k: M_kᵀ·M_j
    a = np.eye(3) - c
    b = m - np.einsum("nij,nj->ni", c, m[j])
    s_aa, s_ab = np.zeros((3, 3)), np.zeros(3)
    ms = 0.0  # running mean square residual per axis of the kept pairs (µT²)
    field = 0.0  # running |m − V| of the paired readings (µT)
    kept = seen = 0
    v = None
    t_sum = t_field = float(t[0])
    for k in np.flatnonzero(paired).tolist():
        tk = float(t[k])
        warm = v is None or kept < params.warmup_pairs
        r2, norm_k, keep = 0.0, 0.0, True
        if v is not None:
            r = b[k] - a[k] @ v
            r2 = float(r @ r) / 3.0
            norm_k, norm_j = float(np.linalg.norm(m[k] - v)), float(np.linalg.norm(m[j[k]] - v))
            # every reading moves the field strength (one only the kept ones moved could lock itself out)
            seen += 1  # a plain mean at first, then an exponential one
            field += max(1.0 / seen, 1.0 - math.exp(-(tk - t_field) / params.field_memory_s)) * (norm_k - field)
            t_field = tk
            off = max(abs(norm_k - field), abs(norm_j - field))
            steady = kept < params.field_after_pairs or off <= params.field_tol * field
            keep = warm or (math.sqrt(r2) <= max(params.outlier_k * math.sqrt(ms), params.outlier_floor_ut) and steady)
        # the memory runs on the time of kept pairs: the sums do not forget a good estimate while a
        # disturbance has the pairs left out
        decay = math.exp(-(tk - t_sum) / params.memory_s)
        t_sum = tk
        if keep:
            s_aa = decay * s_aa + a[k].T @ a[k]
            s_ab = decay * s_ab + a[k].T @ b[k]
            kept += 1
            if v is not None:
                ms += (r2 - ms) / min(kept, params.residual_pairs)
            vals, vecs = np.linalg.eigh(s_aa)
            if vals[-1] > 0.0:
                # solved along the directions the turns determine; along the others (the axis of a turn
                # about one axis only) V keeps what it had, 0 at first, and its error is infinite
                seen_dir = vals > 1e-9 * vals[-1]
                e = vecs[:, seen_dir]
                prev = np.zeros(3) if v is None else v - e @ (e.T @ v)
                v = prev + e @ ((e.T @ s_ab) / vals[seen_dir])
                if kept >= params.warmup_pairs and ms > 0.0:
                    with np.errstate(divide="ignore"):
                        sigma[k] = np.sqrt(ms / np.where(seen_dir, vals, 0.0))[::-1]
        if v is not None:
            hard[k] = v
    # between solved readings (unpaired, left out) the last estimate holds
    _hold_last(hard)
    _hold_last(sigma)
    return HardIronTrack(rows, hard, sigma, np.linalg.norm(m - hard, axis=1))


def _hold_last(rows: np.ndarray) -> None:
    """Fills each row whose first column is NaN with the newest row before it that has one (in place)."""
    last = np.maximum.accumulate(np.where(np.isfinite(rows[:, 0]), np.arange(len(rows)), -1))
    held = last >= 0
    rows[held] = rows[last[held]]


__all__ = ["GyroHardIronParams", "HardIronTrack", "board_turns", "new_readings", "track_hard_iron"]
