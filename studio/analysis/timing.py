"""Timing health of a sample stream: measured rate, period jitter, gaps, dropped and reordered samples, clock drift.

Definitions (DESIGN.md's `timing` object):
- The nominal period T is given, or the median positive period.
- Periods are taken between consecutive *distinct* board timestamps in time order, so one late sample
  counts as out of order (a backwards step in arrival order) and not also as a gap.
- A gap is one period longer than `gap_factor`·T (default 1.5, the contract's value); it hides
  round(period/T) − 1 missing samples.
- `rate_hz` counts the missing samples in: (intervals + missing) / (last − first timestamp), so a dropout
  does not lower the rate a board actually produces.
- Jitter is the std of the regular periods (0 < period ≤ gap_factor·T); `period_max_s` is the longest
  period of all (a gap when there is one).
- Dropped sequence numbers come from the unwrapped `seq` (wrap modulus given, or the smallest of 2⁸, 2¹⁶,
  2³² above the largest value seen): the count of values missing between the lowest and highest.
- Board-clock drift (ppm, positive when the board clock runs fast against the host's): the offset
  host − board time is only ever delayed by USB, driver and scheduler latency, never advanced, so its
  lower envelope follows the true clock offset. The session is cut into `drift_windows` spans of board
  time; the earliest-arriving sample of each (minimum offset) is kept, and a Theil–Sen line through those
  minima gives the slope s of host vs board time. drift_ppm = (1/(1 + s) − 1)·10⁶. Theil–Sen ignores up
  to ~29 % of windows whose every sample was delayed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True, slots=True)
class TimingParams:
    """How timing health is judged."""

    gap_factor: float = 1.5
    """A period longer than this many nominal periods is a gap (default 1.5, DESIGN.md's value). Lowering
    counts heavy jitter as gaps; raising misses single dropped samples."""
    drift_windows: int = 20
    """Board-time windows for the lower envelope of the clock offset (default 20). Raising resolves a
    drift that changes over the session but each window has fewer chances of an undelayed sample."""
    histogram_bins: int = 60
    """Bins of the period histogram (default 60), spread over T ± max(6·jitter, `histogram_min_halfwidth`·T)
    so the jitter's shape is visible; shorter and longer periods are counted in `below` and `above`."""
    histogram_min_halfwidth: float = 0.05
    """The least half-width of the histogram, in nominal periods (default 0.05). Raising shows more
    context around a very clean clock; lowering zooms further into it."""
    seq_modulus: int | None = None
    """The wrap of the board's sequence counter (None: inferred from the largest value, 2⁸, 2¹⁶ or 2³²)."""


@dataclass(frozen=True, slots=True)
class PeriodHistogram:
    """Counts of sample periods (data for the web view's histogram)."""

    edges_s: tuple[float, ...]
    counts: tuple[int, ...]
    below: int
    """Positive periods shorter than the first edge (a late sample's neighbour, bursts)."""
    above: int
    """Periods longer than the last edge (gaps, mostly)."""

    def to_json(self) -> dict[str, Any]:
        return {"edges_s": list(self.edges_s), "counts": list(self.counts), "below": self.below,
                "above": self.above}


EMPTY_HISTOGRAM = PeriodHistogram((), (), 0, 0)


@dataclass(frozen=True, slots=True)
class TimingHealth:
    """The timing figures of one stream (one sensor, or all samples)."""

    samples: int
    """Samples with a finite board timestamp."""
    duration_s: float
    nominal_rate_hz: float | None
    rate_hz: float | None
    period_mean_s: float | None
    """Mean regular period."""
    period_std_s: float | None
    """Jitter: std of the regular periods."""
    period_min_s: float | None
    period_max_s: float | None
    gaps: int
    missing_samples: int
    """Samples hidden in the gaps."""
    out_of_order: int
    """Timestamps earlier than the one before them, in arrival order."""
    duplicate_timestamps: int
    dropped_seq: int | None
    """Sequence numbers never seen between the first and last (None: no sequence numbers)."""
    seq_out_of_order: int | None
    seq_duplicates: int | None
    drift_ppm: float | None
    """Board clock against host clock, ppm, positive = board fast (None: no host times)."""
    drift_windows_used: int
    histogram: PeriodHistogram

    def to_json(self) -> dict[str, Any]:
        """DESIGN.md's `timing` object: `rate_hz, period_std_s, period_max_s, gaps, drift_ppm`, then extras."""
        return {
            "rate_hz": self.rate_hz,
            "period_std_s": self.period_std_s,
            "period_max_s": self.period_max_s,
            "gaps": self.gaps,
            "drift_ppm": self.drift_ppm,
            "nominal_rate_hz": self.nominal_rate_hz,
            "samples": self.samples,
            "duration_s": self.duration_s,
            "period_mean_s": self.period_mean_s,
            "period_min_s": self.period_min_s,
            "missing_samples": self.missing_samples,
            "out_of_order": self.out_of_order,
            "duplicate_timestamps": self.duplicate_timestamps,
            "dropped_seq": self.dropped_seq,
            "seq_out_of_order": self.seq_out_of_order,
            "seq_duplicates": self.seq_duplicates,
        }


@dataclass(frozen=True, slots=True)
class TimeOrder:
    """How a stream's board timestamps step, in arrival order: `studio fuse`, `noise` and `report` say it."""

    samples: int
    """Samples with a finite timestamp (the others are no step)."""
    backwards: int
    """Timestamps earlier than the one before them."""
    repeated: int
    """Timestamps equal to the one before them."""

    @property
    def ordered(self) -> bool:
        return not (self.backwards or self.repeated)

    def warning(self, source: str) -> str | None:
        """The one-line warning naming `source`, or None when every timestamp is later than the one before."""
        if self.ordered:
            return None
        parts = [f"{n} {one if n == 1 else many}" for n, one, many in (
            (self.backwards, "goes back in time", "go back in time"),
            (self.repeated, "repeats the one before", "repeat the one before")) if n]
        return (f"{source}: of {self.samples} timestamps, {' and '.join(parts)}; the samples are taken in the "
                "order they came, so the results around them may be off")

    def to_json(self) -> dict[str, int]:
        return {"backwards": self.backwards, "repeated": self.repeated}


def time_order(t_s) -> TimeOrder:
    """The `TimeOrder` of board timestamps `t_s` (s, arrival order; NaN entries are left out)."""
    t = np.asarray(t_s if t_s is not None else [], dtype=float).reshape(-1)
    t = t[np.isfinite(t)]
    step = np.diff(t)
    return TimeOrder(len(t), int(np.count_nonzero(step < 0)), int(np.count_nonzero(step == 0)))


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _seq_figures(seq, modulus: int | None) -> tuple[int | None, int | None, int | None]:
    """(dropped, out of order, duplicates) of a possibly wrapping sequence counter, in arrival order."""
    if seq is None:
        return None, None, None
    s = np.array([np.nan if v is None else v for v in seq], dtype=float)
    s = s[np.isfinite(s)].astype(np.int64)
    if len(s) == 0:
        return None, None, None
    if modulus is None:
        top = int(s.max())
        modulus = next((m for m in (1 << 8, 1 << 16, 1 << 32) if top < m), 1 << 62)
    step = np.diff(s) % modulus
    # A step of more than half the range is a reordered (earlier) number, not a long run of drops.
    signed = np.where(step >= modulus // 2, step - modulus, step)
    unwrapped = np.concatenate([[0], np.cumsum(signed)])
    unique = np.unique(unwrapped)
    dropped = int(unique[-1] - unique[0] + 1 - len(unique))
    return dropped, int(np.sum(signed < 0)), int(len(unwrapped) - len(unique))


def theil_sen_slope(x: np.ndarray, y: np.ndarray) -> float:
    """The median of the slopes between every pair of points with distinct x (NaN when there is none)."""
    i, j = np.triu_indices(len(x), k=1)
    dx = x[j] - x[i]
    keep = dx != 0
    if not keep.any():
        return math.nan
    return float(np.median((y[j] - y[i])[keep] / dx[keep]))


def clock_drift_ppm(t_s, host_t_s, windows: int = 20) -> tuple[float | None, int]:
    """Board-vs-host drift from the lower envelope of host − board time; returns (ppm, windows used)."""
    t = np.asarray(t_s, dtype=float)
    h = np.asarray(host_t_s, dtype=float)
    ok = np.isfinite(t) & np.isfinite(h)
    t, h = t[ok], h[ok]
    if len(t) < 3 or not np.ptp(t) > 0:
        return None, 0
    offset = h - t
    edges = np.linspace(t.min(), t.max(), max(2, windows) + 1)
    which = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(edges) - 2)
    xs, ys = [], []
    for w in range(len(edges) - 1):
        idx = np.flatnonzero(which == w)
        if len(idx):
            j = idx[np.argmin(offset[idx])]
            xs.append(t[j])
            ys.append(offset[j])
    if len(xs) < 3:
        return None, len(xs)
    slope = theil_sen_slope(np.asarray(xs), np.asarray(ys))
    if not math.isfinite(slope) or slope <= -1.0:  # host time standing still or running backwards
        return None, len(xs)
    return (1.0 / (1.0 + slope) - 1.0) * 1e6, len(xs)


def timing_health(t_s, seq=None, host_t_s=None, nominal_rate_hz: float | None = None,
                  params: TimingParams = TimingParams()) -> TimingHealth:
    """Timing figures of one stream. `t_s` is board time (s) in arrival order; `seq` and `host_t_s` are
    optional and aligned with it (None entries allowed in `seq`, NaN in the arrays)."""
    # Corrupt timestamps (1e308) overflow the arithmetic; they give None figures, not warnings or errors.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _timing_health(t_s, seq, host_t_s, nominal_rate_hz, params)


def _timing_health(t_s, seq, host_t_s, nominal_rate_hz: float | None, params: TimingParams) -> TimingHealth:
    t_all = np.asarray(t_s if t_s is not None else [], dtype=float).reshape(-1)
    t_arr = t_all[np.isfinite(t_all)]
    dropped, seq_ooo, seq_dup = _seq_figures(seq, params.seq_modulus)
    n = len(t_arr)
    out_of_order = time_order(t_arr).backwards
    ts = np.sort(t_arr)
    d = np.diff(ts)
    duplicates = int(np.sum(d == 0))
    periods = d[d > 0]
    if nominal_rate_hz is not None and nominal_rate_hz > 0:
        nominal_s = 1.0 / nominal_rate_hz
    elif len(periods):
        nominal_s = float(np.median(periods))
    else:
        nominal_s = math.nan
    drift, used = (None, 0)
    if host_t_s is not None:
        h_all = np.asarray(host_t_s, dtype=float).reshape(-1)
        if len(h_all) == len(t_all):
            drift, used = clock_drift_ppm(t_all, h_all, params.drift_windows)
    if not len(periods) or not math.isfinite(nominal_s):
        return TimingHealth(n, 0.0, None, None, None, None, None, None, 0, 0, out_of_order, duplicates,
                            dropped, seq_ooo, seq_dup, drift, used, EMPTY_HISTOGRAM)
    limit = params.gap_factor * nominal_s
    gap_periods = periods[periods > limit]
    regular = periods[periods <= limit]
    per_gap = np.maximum(np.floor(gap_periods / nominal_s + 0.5) - 1, 1)
    # absurd timestamps (a corrupt 1e300) must not overflow the count: such a gap counts once
    missing = int(np.sum(np.where(per_gap < 1e12, per_gap, 1)))
    span = float(ts[-1] - ts[0])
    rate = (len(periods) + missing) / span if 0 < span < math.inf else math.nan
    jitter = float(np.std(regular)) if len(regular) else 0.0
    half = max(6.0 * jitter, params.histogram_min_halfwidth * nominal_s)
    lo, hi = max(0.0, nominal_s - half), nominal_s + half
    hist = EMPTY_HISTOGRAM
    if math.isfinite(hi) and hi > lo:
        counts, edges = np.histogram(periods, bins=params.histogram_bins, range=(lo, hi))
        hist = PeriodHistogram(tuple(float(e) for e in edges), tuple(int(c) for c in counts),
                               int(np.sum(periods < lo)), int(np.sum(periods > hi)))
    return TimingHealth(
        samples=n,
        duration_s=span,
        nominal_rate_hz=float(1.0 / nominal_s),
        rate_hz=_finite_or_none(rate),
        period_mean_s=float(np.mean(regular)) if len(regular) else None,
        period_std_s=float(np.std(regular)) if len(regular) else None,
        period_min_s=float(periods.min()),
        period_max_s=float(periods.max()),
        gaps=int(len(gap_periods)),
        missing_samples=missing,
        out_of_order=out_of_order,
        duplicate_timestamps=duplicates,
        dropped_seq=dropped,
        seq_out_of_order=seq_ooo,
        seq_duplicates=seq_dup,
        drift_ppm=drift,
        drift_windows_used=used,
        histogram=hist,
    )
