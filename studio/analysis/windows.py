"""Moving-window statistics and run finding over sample arrays (shared by pose and still-span detection).

Both work on sample indices, not on time: the caller turns a window in seconds into a sample count
from the sample rate, and turns runs back into seconds through its own time base.
"""

from __future__ import annotations

import numpy as np


def moving_stats(x: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Centred moving mean and std of the rows of `x` (N×k) over `w` samples, skipping non-finite rows.

    NaN where fewer than half of the window is finite. Near the ends the window is shifted inwards
    rather than shortened, so the first and last samples are judged on a full window.
    """
    x = np.asarray(x, dtype=float)
    n, k = x.shape
    finite = np.isfinite(x).all(axis=1)
    # Subtracting the overall mean first keeps the cumulative sums well conditioned (raw counts ~3e4).
    centre = x[finite].mean(axis=0) if finite.any() else np.zeros(k)
    xz = np.where(finite[:, None], x - centre, 0.0)
    c1 = np.vstack([np.zeros((1, k)), np.cumsum(xz, axis=0)])
    c2 = np.vstack([np.zeros((1, k)), np.cumsum(xz * xz, axis=0)])
    cf = np.concatenate([[0], np.cumsum(finite)])
    half = w // 2
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(lo + w, 0, n)
    lo = np.clip(hi - w, 0, n)
    cnt = (cf[hi] - cf[lo]).astype(float)
    ok = cnt >= max(2.0, 0.5 * w)
    safe = np.where(ok, cnt, 1.0)[:, None]
    mean = (c1[hi] - c1[lo]) / safe
    var = np.maximum((c2[hi] - c2[lo]) / safe - mean * mean, 0.0)
    mean[~ok] = np.nan
    var[~ok] = np.nan
    return mean + centre, np.sqrt(var)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs of `mask` (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))
