"""The magnetometer measurement buffer: a bounded set of raw readings that keeps the sphere covered.

Why it is not a plain ring buffer: a user tumbling a board lingers in some orientations and rushes through
others. Keeping the last N readings would give a fit dominated by where the board happened to rest, and
a lopsided cloud fits a wrong ellipsoid. So, like NXP's `iUpdateMagBuffer` and MotionCal's
`choose_discard_magcal`, the buffer spends its capacity on directions, not on time:

- Readings are binned by the direction of the *calibrated* field, invW·(m − centre), on an equal-area
  grid (`bands` slices of equal height in z × `longitudes` sectors; slices of equal height have equal area,
  Archimedes). The centre and invW are set by the calibrator (`recentre`) and every point is re-binned then,
  so the bins stay meaningful while a 1000 µT offset is still unknown.
- A reading closer than `min_distance_ut` (µT, Euclidean, raw space) to a point already in its bin is merged
  into that point: the point becomes the running mean of its last `merge_count` readings. Repeated
  readings of the same direction refresh the point and average its noise down; they do not pile up. (The
  mean of readings within 1.5 µT of each other on a 25–65 µT sphere sits < 0.03 µT inside it.)
- Otherwise it is added while there is room (at most `max_points` active points).
- When the buffer is full, the oldest point of the *most crowded* bin is retired (the new reading's own bin
  when it is at least as crowded). Sparse directions are never given up for crowded ones, and old points
  age out of every bin that keeps being revisited. Only when every bin holds at most one point is the
  oldest point of all retired (NXP's rule), since then no direction is better covered than another.
- Readings that are not finite, or have a component beyond `max_abs_ut` (spikes, saturation flags), are
  refused and counted.

`add` costs a few microseconds and never scans the whole buffer; `recentre` and `remove` are O(N) and are
called from the calibrator's bounded `step()`. No threads, no clocks: `stamp` is the add counter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True, slots=True)
class BufferParams:
    """How many points the buffer holds and how it spreads them.

    max_points: active points kept (count, default 800). More points average noise down (V error falls
        like 1/√N) but each refit costs proportionally more (about 2 ms per 1000 points for the 10-element
        solver). Fewer points track a changing environment faster.
    bands, longitudes: the equal-area direction grid (default 16 × 32 = 512 bins). A finer grid spreads
        points more evenly; a coarser one lets more points share a bin before the crowded-bin rule applies.
    min_distance_ut: readings closer than this to a point of their bin replace it (µT, default 1.5). Raise
        it to thin slow motion more aggressively; lower it (toward the noise, ~1 µT) and consecutive readings
        at 100 Hz all count as new points.
    max_abs_ut: readings with any component beyond this are refused (µT, default 5000, above every common
        magnetometer's range). Lower it to the sensor's own full scale to catch saturation.
    merge_count: how many close readings a point averages (count, default 8; 1 = NXP's plain overwrite).
        Higher averages more noise away but lets a point follow a drifting field more slowly.
    """

    max_points: int = 800
    bands: int = 16
    longitudes: int = 32
    min_distance_ut: float = 1.5
    max_abs_ut: float = 5000.0
    merge_count: int = 8


@dataclass(frozen=True, slots=True)
class BufferStats:
    """Counters since the last reset: what happened to every reading offered."""

    offered: int = 0
    stored: int = 0
    merged: int = 0
    retired: int = 0
    expired: int = 0
    removed: int = 0
    rejected_nonfinite: int = 0
    rejected_range: int = 0


class MagBuffer:
    """The bounded, direction-binned store of raw magnetometer readings (µT) and optional accel (g)."""

    def __init__(self, params: BufferParams = BufferParams()) -> None:
        if params.max_points < 10 or params.bands < 2 or params.longitudes < 2:
            raise ValueError("MagBuffer needs max_points >= 10 and a grid of at least 2 x 2 bins")
        self.params = params
        self._nbins = params.bands * params.longitudes
        cap = params.max_points
        self._pts = np.zeros((cap, 3))
        self._acc = np.full((cap, 3), np.nan)
        self._stamp = np.zeros(cap, dtype=np.int64)
        self._weight = np.zeros(cap, dtype=np.int64)
        self._t_s = np.zeros(cap)
        self._now_s = 0.0
        self._bin = np.full(cap, -1, dtype=np.int64)
        self._members: list[list[int]] = [[] for _ in range(self._nbins)]
        self._bin_counts = np.zeros(self._nbins, dtype=np.int64)
        self._free = list(range(cap - 1, -1, -1))
        self._centre = (0.0, 0.0, 0.0)
        self._inv_w = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        self._counter = 0
        self._stats = dict.fromkeys(BufferStats.__slots__, 0)
        self.changes = 0
        """Stored + merged + retired + removed since creation: the calibrator refits when it moves."""

    # --- queries -------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.params.max_points - len(self._free)

    @property
    def stats(self) -> BufferStats:
        return BufferStats(**self._stats)

    @property
    def n_bins(self) -> int:
        return self._nbins

    @property
    def centre_ut(self) -> tuple[float, float, float]:
        return self._centre

    def _active(self) -> np.ndarray:
        return np.flatnonzero(self._bin >= 0)

    def points(self) -> np.ndarray:
        """Raw readings of the active points, N×3 µT (a copy, oldest first)."""
        idx = self._active()
        return self._pts[idx[np.argsort(self._stamp[idx], kind="stable")]].copy()

    def snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(slots, raw points N×3, accel N×3 with NaN where absent) of the active points, oldest first."""
        idx = self._active()
        idx = idx[np.argsort(self._stamp[idx], kind="stable")]
        return idx, self._pts[idx].copy(), self._acc[idx].copy()

    def occupied_bins(self) -> int:
        return int(np.count_nonzero(self._bin_counts))

    # --- binning -------------------------------------------------------------------------------------
    def _bin_of(self, x: float, y: float, z: float) -> int:
        c, w = self._centre, self._inv_w
        dx, dy, dz = x - c[0], y - c[1], z - c[2]
        u = w[0][0] * dx + w[0][1] * dy + w[0][2] * dz
        v = w[1][0] * dx + w[1][1] * dy + w[1][2] * dz
        s = w[2][0] * dx + w[2][1] * dy + w[2][2] * dz
        r = math.sqrt(u * u + v * v + s * s)
        if r == 0.0:
            return 0
        band = min(int((s / r + 1.0) * 0.5 * self.params.bands), self.params.bands - 1)
        lon = min(int((math.atan2(v, u) + math.pi) / (2.0 * math.pi) * self.params.longitudes),
                  self.params.longitudes - 1)
        return band * self.params.longitudes + lon

    def _bins_of(self, pts: np.ndarray) -> np.ndarray:
        d = (pts - np.asarray(self._centre)) @ np.asarray(self._inv_w).T
        r = np.linalg.norm(d, axis=1)
        safe = np.where(r > 0.0, r, 1.0)
        band = np.clip(((d[:, 2] / safe + 1.0) * 0.5 * self.params.bands).astype(np.int64), 0, self.params.bands - 1)
        lon = np.clip(((np.arctan2(d[:, 1], d[:, 0]) + math.pi) / (2.0 * math.pi) * self.params.longitudes)
                      .astype(np.int64), 0, self.params.longitudes - 1)
        out = band * self.params.longitudes + lon
        out[r == 0.0] = 0
        return out

    def recentre(self, centre_ut: Sequence[float], inv_w: Sequence[Sequence[float]] | None = None) -> None:
        """Re-bins every point around a new centre (and soft iron): O(N), for `step()`, never for `add()`."""
        c = tuple(float(v) for v in centre_ut)
        w = np.eye(3) if inv_w is None else np.asarray(inv_w, dtype=float)
        if len(c) != 3 or not all(math.isfinite(v) for v in c) or w.shape != (3, 3) or not np.all(np.isfinite(w)):
            return
        self._centre = (c[0], c[1], c[2])
        self._inv_w = tuple(tuple(float(v) for v in row) for row in w)  # type: ignore[assignment]
        idx = self._active()
        self._members = [[] for _ in range(self._nbins)]
        self._bin_counts[:] = 0
        if len(idx) == 0:
            return
        bins = self._bins_of(self._pts[idx])
        self._bin[idx] = bins
        for slot, b in zip(idx.tolist(), bins.tolist()):
            self._members[b].append(slot)
        self._bin_counts[:] = np.bincount(bins, minlength=self._nbins)

    # --- updates -------------------------------------------------------------------------------------
    def add(self, mag_ut: Sequence[float], accel_g: Sequence[float] | None = None, t_s: float | None = None) -> bool:
        """Offers one reading; True when it was stored (as a new point or merged into a close one).

        `t_s` is the sample time (s) used by `expire`; without it the point gets the last time seen.
        """
        self._stats["offered"] += 1
        if t_s is not None and math.isfinite(t_s):
            self._now_s = float(t_s)
        try:
            x, y, z = (float(mag_ut[0]), float(mag_ut[1]), float(mag_ut[2]))
        except (TypeError, ValueError, IndexError):
            self._stats["rejected_nonfinite"] += 1
            return False
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            self._stats["rejected_nonfinite"] += 1
            return False
        lim = self.params.max_abs_ut
        if abs(x) > lim or abs(y) > lim or abs(z) > lim:
            self._stats["rejected_range"] += 1
            return False
        acc = (math.nan, math.nan, math.nan)
        if accel_g is not None:
            try:
                a = (float(accel_g[0]), float(accel_g[1]), float(accel_g[2]))
                if all(math.isfinite(v) for v in a):
                    acc = a
            except (TypeError, ValueError, IndexError):
                pass
        self._counter += 1
        b = self._bin_of(x, y, z)
        members = self._members[b]
        if members:
            nearest, dist2 = self._nearest(members, x, y, z)
            if dist2 <= self.params.min_distance_ut ** 2:
                self._merge(nearest, x, y, z, acc)
                self._stats["merged"] += 1
                self.changes += 1
                return True
        if not self._free:
            victim = int(np.argmax(self._bin_counts))
            if self._bin_counts[b] >= self._bin_counts[victim]:
                victim = b
            if self._bin_counts[victim] <= 1:
                # one point per bin everywhere: nothing is crowded, so the oldest point goes (NXP's rule)
                active = self._active()
                oldest = int(active[np.argmin(self._stamp[active])])
            else:
                oldest = min(self._members[victim], key=lambda s: self._stamp[s])
            self._drop(oldest)
            self._stats["retired"] += 1
        slot = self._free.pop()
        self._write(slot, x, y, z, acc)
        self._bin[slot] = b
        self._members[b].append(slot)
        self._bin_counts[b] += 1
        self._stats["stored"] += 1
        self.changes += 1
        return True

    def _nearest(self, members: list[int], x: float, y: float, z: float) -> tuple[int, float]:
        if len(members) > 12:
            d = self._pts[members] - (x, y, z)
            d2 = np.einsum("ij,ij->i", d, d)
            k = int(np.argmin(d2))
            return members[k], float(d2[k])
        best, best_d2 = members[0], math.inf
        pts = self._pts
        for s in members:
            p = pts[s]
            d2 = (p[0] - x) ** 2 + (p[1] - y) ** 2 + (p[2] - z) ** 2
            if d2 < best_d2:
                best, best_d2 = s, d2
        return best, best_d2

    def _write(self, slot: int, x: float, y: float, z: float, acc: tuple[float, float, float]) -> None:
        self._pts[slot] = (x, y, z)
        self._acc[slot] = acc
        self._stamp[slot] = self._counter
        self._t_s[slot] = self._now_s
        self._weight[slot] = 1

    def _merge(self, slot: int, x: float, y: float, z: float, acc: tuple[float, float, float]) -> None:
        k = min(int(self._weight[slot]) + 1, max(self.params.merge_count, 1))
        f = 1.0 / k
        p = self._pts[slot]
        self._pts[slot] = (p[0] + (x - p[0]) * f, p[1] + (y - p[1]) * f, p[2] + (z - p[2]) * f)
        if math.isfinite(acc[0]):
            self._acc[slot] = acc  # the latest attitude: averaging accel across a turn means nothing
        self._stamp[slot] = self._counter
        self._t_s[slot] = self._now_s
        self._weight[slot] = k

    def _drop(self, slot: int) -> None:
        b = int(self._bin[slot])
        if b < 0:
            return
        self._members[b].remove(slot)
        self._bin_counts[b] -= 1
        self._bin[slot] = -1
        self._free.append(slot)

    def remove(self, slots: Sequence[int] | np.ndarray) -> int:
        """Drops the given slots (e.g. outliers found by a fit); returns how many were active."""
        n = 0
        for s in np.asarray(slots, dtype=np.int64).ravel().tolist():
            if 0 <= s < self.params.max_points and self._bin[s] >= 0:
                self._drop(s)
                n += 1
        self._stats["removed"] += n
        self.changes += n
        return n

    def expire(self, older_than_s: float) -> int:
        """Retires every point last refreshed before `older_than_s` (sample time); O(N), for `step()`.

        This is what lets a changed environment take over: the crowded-bin rule alone would keep old
        points in every direction the new readings do not revisit.
        """
        idx = self._active()
        old = idx[self._t_s[idx] < older_than_s]
        for s in old.tolist():
            self._drop(s)
        self._stats["expired"] += len(old)
        self.changes += len(old)
        return len(old)

    def clear(self) -> None:
        """Empties the buffer and its counters; the binning centre is kept."""
        centre, inv_w = self._centre, self._inv_w
        self.__init__(self.params)  # type: ignore[misc]
        self._centre, self._inv_w = centre, inv_w
