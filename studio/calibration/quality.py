"""MotionCal's calibration quality figures: 100 equal-area sphere regions, gaps, variance and wobble.

The regions are MotionCal's (`quality.c`): latitude is measured from the calibrated point's direction,
longitude = atan2(y, x) + π.
- region 0 is the north cap (latitude > 78.52°) and region 99 the south cap;
- regions 1–15 and 84–98 split the temperate bands (42.84°…78.52°) into 15 longitudes each;
- regions 16–49 and 50–83 split the tropical bands (0…42.84°) into 34 longitudes each.
Each has 1/100 of the sphere's area (cap area 2πh, with h chosen per band).

- gaps %: Σ over regions of 1.0 (empty), 0.2 (one point), 0.01 (two points): 0 (full) … 100 (nothing).
- variance %: std-dev of the calibrated magnitudes / their mean × 100.
- wobble %: the per-region mean points are compared with the region centres on a sphere of the mean
  radius; |mean offset| / radius × 100. A calibrated cloud whose centre is off the origin wobbles.

`READY_LIMITS` is MotionCal's "Send Cal" table (gui.cpp OnTimer), with the fit error, the one place the
limits live: the live calibrator judges "ready" by it and the page colours its figures by it.

The region centres are MotionCal's `sphereideal` (band mid-latitudes 60.68° and 21.42°, mid-longitudes),
except that MotionCal's southern temperate band uses the wrong longitude index (`i - 1` for `i - 84`); here
every band uses its own index, so a perfect sphere has zero wobble in every band.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np

READY_LIMITS: Mapping[str, float] = MappingProxyType(
    {"gaps_pct": 15.0, "variance_pct": 4.5, "wobble_pct": 4.0, "fit_error_pct": 5.0})
"""MotionCal's limits for sending a calibration, %: a figure passes when it is below its limit (strictly).
MotionCal enables "Send Cal" when all four pass and disables it again only when all four exceed 20 / 5 / 5 /
6 (hysteresis); the studio has no hysteresis: "ready" is exactly "every figure passes now"."""

REGIONS = 100
_CAP_LAT = 1.37046  # 78.52°
_TEMPERATE_LAT = 0.74776  # 42.84°
_TEMPERATE_MID = 1.05911  # 60.68°, MotionCal's centre latitude of the temperate bands
_TROPIC_MID = 0.37388  # 21.42°


def region_of(x: float, y: float, z: float) -> int:
    """The MotionCal region (0–99) of one direction (any length; the zero vector gives region 0)."""
    longitude = math.atan2(y, x) + math.pi
    latitude = math.pi / 2.0 - math.atan2(math.hypot(x, y), z)
    if latitude > _CAP_LAT:
        return 0
    if latitude < -_CAP_LAT:
        return 99
    if latitude > _TEMPERATE_LAT or latitude < -_TEMPERATE_LAT:
        r = min(max(int(math.floor(longitude * (15.0 / (2.0 * math.pi)))), 0), 14)
        return r + 1 if latitude > 0.0 else r + 84
    r = min(max(int(math.floor(longitude * (34.0 / (2.0 * math.pi)))), 0), 33)
    return r + 16 if latitude >= 0.0 else r + 50


def regions_of(points: np.ndarray) -> np.ndarray:
    """Vectorised `region_of` for an N×3 array (int array of length N)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    longitude = np.arctan2(p[:, 1], p[:, 0]) + math.pi
    latitude = math.pi / 2.0 - np.arctan2(np.hypot(p[:, 0], p[:, 1]), p[:, 2])
    out = np.empty(len(p), dtype=np.int64)
    temperate = np.clip(np.floor(longitude * (15.0 / (2.0 * math.pi))), 0, 14).astype(np.int64)
    tropic = np.clip(np.floor(longitude * (34.0 / (2.0 * math.pi))), 0, 33).astype(np.int64)
    out[:] = np.where(latitude >= 0.0, tropic + 16, tropic + 50)
    temp_mask = (latitude > _TEMPERATE_LAT) | (latitude < -_TEMPERATE_LAT)
    out[temp_mask] = np.where(latitude[temp_mask] > 0.0, temperate[temp_mask] + 1, temperate[temp_mask] + 84)
    out[latitude > _CAP_LAT] = 0
    out[latitude < -_CAP_LAT] = 99
    return out


def _centres() -> tuple[tuple[float, float, float], ...]:
    out: list[tuple[float, float, float]] = [(0.0, 0.0, 1.0)]

    def ring(count: int, lat: float) -> None:
        for k in range(count):
            lon = (k + 0.5) * (2.0 * math.pi / count)
            # region longitude is atan2(y, x) + π, hence the minus signs (as MotionCal)
            out.append((-math.cos(lon) * math.cos(lat), -math.sin(lon) * math.cos(lat), math.sin(lat)))

    ring(15, _TEMPERATE_MID)
    ring(34, _TROPIC_MID)
    ring(34, -_TROPIC_MID)
    ring(15, -_TEMPERATE_MID)
    out.append((0.0, 0.0, -1.0))
    return tuple(out)


REGION_CENTRES: tuple[tuple[float, float, float], ...] = _centres()
"""Unit vector at the centre of each of the 100 regions, indexed like `region_of`."""
_CENTRES = np.array(REGION_CENTRES)


@dataclass(frozen=True, slots=True)
class Quality:
    """MotionCal's four figures minus the fit error, plus the per-region counts they come from."""

    gaps_pct: float
    variance_pct: float
    wobble_pct: float
    region_counts: tuple[int, ...]
    mean_field_ut: float

    @property
    def missing_regions(self) -> tuple[int, ...]:
        return tuple(i for i, c in enumerate(self.region_counts) if c == 0)

    @property
    def filled_pct(self) -> float:
        """Share of the 100 regions holding at least one point."""
        return float(sum(1 for c in self.region_counts if c > 0))


EMPTY_QUALITY = Quality(100.0, 100.0, 100.0, (0,) * REGIONS, 0.0)


def gaps_pct(counts: np.ndarray | tuple[int, ...]) -> float:
    c = np.asarray(counts)
    return float(np.sum(np.where(c == 0, 1.0, np.where(c == 1, 0.2, np.where(c == 2, 0.01, 0.0)))))


def quality_of(calibrated_ut: np.ndarray) -> Quality:
    """The figures for N×3 calibrated points (µT). No points gives EMPTY_QUALITY (all 100 %)."""
    p = np.asarray(calibrated_ut, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return EMPTY_QUALITY
    mag = np.linalg.norm(p, axis=1)
    mean = float(mag.mean())
    if not mean > 0.0:
        return EMPTY_QUALITY
    variance = float(mag.std() / mean * 100.0)
    reg = regions_of(p)
    counts = np.bincount(reg, minlength=REGIONS)
    sums = np.zeros((REGIONS, 3))
    np.add.at(sums, reg, p)
    filled = counts > 0
    region_means = sums[filled] / counts[filled, None]
    offset = np.mean(region_means - _CENTRES[filled] * mean, axis=0)
    wobble = float(np.linalg.norm(offset) / mean * 100.0)
    return Quality(gaps_pct(counts), variance, wobble, tuple(int(c) for c in counts), mean)


def suggest_direction(region_counts: tuple[int, ...] | np.ndarray) -> tuple[float, float, float] | None:
    """The centre of the empty region farthest from every filled one (unit vector, board axes), or None.

    It is where the calibrated field should point next: the web view draws it as "turn the board so the
    field points here". Farthest-first fills the biggest hole before the slivers at its edge.
    """
    c = np.asarray(region_counts)
    empty = np.flatnonzero(c == 0)
    if len(empty) == 0:
        return None
    filled = np.flatnonzero(c > 0)
    if len(filled) == 0:
        return REGION_CENTRES[0]
    cos = _CENTRES[empty] @ _CENTRES[filled].T
    best = empty[int(np.argmin(np.max(cos, axis=1)))]
    return REGION_CENTRES[int(best)]
