"""A board's saved magnetic calibrations over time: the list, the drift of the hard iron, the last change.

Every calibration saved for a board (by the page's Save or `studio magcal --save KEY`) is kept in the store
(studio/calibration/store.py), oldest first. This module reads that list and judges it:

- `board_calibrations(key)` → `SavedCalibration`s (save time + `MagCalibration`), oldest first, newest last
  (the one in use);
- `drift(calibrations)` → `Drift`:
  - `max_step_ut`: the largest |V_i − V_(i−1)| between consecutive calibrations (µT), None with fewer
    than two;
  - `hard_iron_ut_per_day`: the least-squares slope (with intercept) of |V_i − V_first| against the save
    time in days, over every calibration with a readable time (V_first: the oldest of those). None with
    fewer than two, or when they span less than `DriftParams.min_span_s` (a day): "too recent to say"
    (`drift_text`), since a rate per day from calibrations minutes apart is their noise times a hundred.
    Least squares rather than the
    end-to-end rate, so that one poor calibration at either end does not set the figure alone. |V − V_first|
    is a distance, so noise alone gives a small positive slope; a steady drift of r µT/day gives r.
- `previous_change(calibrations, new)` → `HardIronChange`: how far V moved since the last calibration, with
  a sentence for the page ("V moved 3.2 µT since the last calibration …") and a warning flag above
  `DriftParams.max_step_ut`.

All functions are pure apart from `board_calibrations` / `all_boards` (which read the store), and none
raises on odd values: entries that are not calibrations are left out, unreadable times count as missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

from studio.calibration import store
from studio.calibration.magnetic import MagCalibration


@dataclass(frozen=True, slots=True)
class DriftParams:
    """Limits of the drift figures (VQF-params style).

    max_step_ut: a change of the hard iron V between two calibrations above this is a warning (µT,
        default 5). Refits of one board in one place agree within ≈1 µT (the benchmark's |ΔV| is 0.1 µT
        on a clean tumble, 0.5 µT on BROAD's real data); 5 µT is ≈10 % of the earth field, the size at
        which a heading error becomes visible (≈ asin(5/(48·cos 65°)) ≈ 14° at 65° dip in the worst
        direction) and the size `check.CheckParams.max_residual_fit_error_pct` notices. Lowering it warns about
        smaller changes (and about noisy refits); raising it lets a moved magnet or a new case pass quietly.
    min_span_s: calibrations closer together in time than this give no drift rate (s, default 86400, a
        day): a rate per day needs at least a day to stand on. Two refits 10 minutes apart that differ by
        their 0.5 µT of noise would otherwise read as 72 µT/day. Raising it needs a longer history before
        a rate is shown; lowering it shows rates that are mostly noise.
    """

    max_step_ut: float = 5.0
    min_span_s: float = 86400.0


DEFAULT_DRIFT_PARAMS = DriftParams()


@dataclass(frozen=True, slots=True)
class SavedCalibration:
    """One saved calibration: when it was saved (ISO 8601 UTC, or None when unknown) and what it is."""

    saved_at: str | None
    calibration: MagCalibration

    def to_json(self) -> dict:
        """The `studio calibrations --json` entry."""
        c = self.calibration
        return {
            "saved_at": self.saved_at,
            "model": c.model,
            "hard_iron_ut": [float(v) for v in c.hard_iron_ut],
            "soft_iron_inv": [[float(v) for v in row] for row in c.soft_iron_inv],
            "field_ut": float(c.field_ut),
            "inclination_deg": None if c.inclination_deg is None else float(c.inclination_deg),
            "fit_error_pct": float(c.fit_error_pct),
            "gaps_pct": float(c.gaps_pct),
            "variance_pct": float(c.variance_pct),
            "wobble_pct": float(c.wobble_pct),
            "points_used": int(c.points_used),
            "created_utc": c.created_utc,
        }


@dataclass(frozen=True, slots=True)
class Drift:
    """How the hard iron moved over a history (see the module text)."""

    hard_iron_ut_per_day: float | None
    max_step_ut: float | None

    def to_json(self) -> dict:
        return {"hard_iron_ut_per_day": self.hard_iron_ut_per_day, "max_step_ut": self.max_step_ut}


@dataclass(frozen=True, slots=True)
class HardIronChange:
    """V of a calibration against the one before it."""

    step_ut: float
    """|V_new − V_previous| (µT)."""
    delta_ut: tuple[float, float, float]
    """V_new − V_previous (µT, board axes)."""
    previous_saved_at: str | None
    warning: bool
    """True when step_ut is above the limit (`DriftParams.max_step_ut`)."""
    limit_ut: float
    message: str
    """One sentence for the page, e.g. "V moved 3.2 µT since the last calibration (saved …)."."""


@dataclass(frozen=True, slots=True)
class BoardHistory:
    """One board's saved calibrations and their drift: an entry of `studio calibrations --json`."""

    board: str
    calibrations: tuple[SavedCalibration, ...]
    drift: Drift
    path: Path | None = None
    """The board's file in the store (None when there is none)."""

    def to_json(self) -> dict:
        return {"board": self.board, "calibrations": [c.to_json() for c in self.calibrations],
                "drift": self.drift.to_json()}


def parse_time(text: str | None) -> datetime | None:
    """An ISO 8601 time (UTC when it names no zone), or None when it is missing or unreadable."""
    if not isinstance(text, str) or not text.strip():
        return None
    try:
        t = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except ValueError:
        return None
    return t if t.tzinfo is not None else t.replace(tzinfo=timezone.utc)


def saved_calibrations(entries: Sequence[dict]) -> list[SavedCalibration]:
    """Stored magnetic objects (oldest first) as `SavedCalibration`s; malformed ones are left out."""
    out = []
    for obj in entries:
        try:
            cal = MagCalibration.from_json(obj)
        except (ValueError, AttributeError):
            continue
        saved = next((obj[k] for k in store.SAVED_KEYS if isinstance(obj.get(k), str) and obj[k]), None)
        out.append(SavedCalibration(saved, cal))
    return out


def board_calibrations(board_key: str, store_dir: str | Path | None = None
                       ) -> tuple[list[SavedCalibration], str | None]:
    """(the board's saved magnetic calibrations, oldest first and the one in use last; error or None)."""
    entries, err = store.load_entries(board_key, store.MAGNETIC, store_dir)
    return saved_calibrations(entries), err


def board_history(board_key: str, store_dir: str | Path | None = None,
                  params: DriftParams = DEFAULT_DRIFT_PARAMS) -> tuple[BoardHistory, str | None]:
    """`BoardHistory` of one board (empty when nothing is stored), with the store's error if any."""
    cals, err = board_calibrations(board_key, store_dir)
    path = store.board_file(board_key, store_dir)
    return BoardHistory(str(board_key), tuple(cals), drift(cals, params), path if path.exists() else None), err


def all_boards(store_dir: str | Path | None = None, params: DriftParams = DEFAULT_DRIFT_PARAMS
               ) -> tuple[list[BoardHistory], list[str]]:
    """Every board in the store, sorted by key, and the one-line errors of files that could not be read."""
    out, errors = [], []
    for key, path in store.stored_boards(store_dir):
        entries, err = store.load_file_entries(path, store.MAGNETIC)
        if err is not None:
            errors.append(err)
            continue
        cals = saved_calibrations(entries)
        out.append(BoardHistory(key, tuple(cals), drift(cals, params), path))
    return out, errors


def _v(item: SavedCalibration | MagCalibration) -> tuple[float, float, float]:
    cal = item.calibration if isinstance(item, SavedCalibration) else item
    return tuple(float(c) for c in cal.hard_iron_ut)  # type: ignore[return-value]


def _distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.sqrt(sum((float(x) - float(y)) ** 2 for x, y in zip(a, b)))


def drift(calibrations: Sequence[SavedCalibration], params: DriftParams = DEFAULT_DRIFT_PARAMS) -> Drift:
    """`Drift` of a history, oldest first (see the module text for both figures)."""
    vs = [_v(c) for c in calibrations]
    steps = [_distance(vs[i], vs[i - 1]) for i in range(1, len(vs))]
    steps = [s for s in steps if math.isfinite(s)]
    max_step = max(steps) if steps else None
    timed = [(t, _v(c)) for c in calibrations
             if isinstance(c, SavedCalibration) and (t := parse_time(c.saved_at)) is not None]
    rate = None
    if len(timed) >= 2:
        t0, v0 = timed[0]
        days = [(t - t0).total_seconds() / 86400.0 for t, _ in timed]
        moved = [_distance(v, v0) for _, v in timed]
        span_s = (max(days) - min(days)) * 86400.0
        if span_s >= params.min_span_s:
            td = sum(days) / len(days)
            md = sum(moved) / len(moved)
            sxx = sum((d - td) ** 2 for d in days)
            sxy = sum((d - td) * (m - md) for d, m in zip(days, moved))
            slope = sxy / sxx if sxx > 0.0 else math.nan
            rate = slope if math.isfinite(slope) else None
    return Drift(hard_iron_ut_per_day=rate, max_step_ut=max_step)


def drift_text(d: Drift, count: int, params: DriftParams = DEFAULT_DRIFT_PARAMS) -> str:
    """The drift rate in words: the figure, or why there is none ("too recent to say")."""
    if d.hard_iron_ut_per_day is not None:
        return f"|V − V_first| grows {d.hard_iron_ut_per_day:+.3f} µT/day (least squares)"
    if count < 2:
        return "no rate (fewer than two calibrations)"
    return (f"too recent to say (the calibrations span less than {params.min_span_s / 3600.0:g} h, or have no "
            "save times)")


def previous_change(calibrations: Sequence[SavedCalibration], new: MagCalibration | None = None,
                    params: DriftParams = DEFAULT_DRIFT_PARAMS) -> HardIronChange | None:
    """How far V moved since the last calibration; None when there is nothing to compare.

    With `new` (a calibration not yet saved, e.g. just accepted on the page), it is compared with the last
    of `calibrations`; when `new` is that last one itself (already saved), with the one before. Without
    `new`, the last two of `calibrations` are compared.
    """
    items = list(calibrations)
    if new is not None and items and items[-1].calibration == new:
        items = items[:-1]
    if new is None:
        if len(items) < 2:
            return None
        previous, latest = items[-2], items[-1].calibration
    else:
        if not items:
            return None
        previous, latest = items[-1], new
    delta = tuple(a - b for a, b in zip(_v(latest), _v(previous)))
    step = math.sqrt(sum(d * d for d in delta))
    if not math.isfinite(step):
        return None
    when = f" (saved {previous.saved_at})" if previous.saved_at else ""
    warn = step > params.max_step_ut
    if warn:
        message = (f"V moved {step:.1f} µT since the last calibration{when}, more than {params.max_step_ut:g} µT: "
                   "something magnetic on or near the board changed (a case, a battery, screws, a magnet), or one "
                   "of the two calibrations is poor.")
    else:
        message = f"V moved {step:.1f} µT since the last calibration{when}."
    return HardIronChange(step_ut=step, delta_ut=delta, previous_saved_at=previous.saved_at,  # type: ignore[arg-type]
                          warning=warn, limit_ut=params.max_step_ut, message=message)
