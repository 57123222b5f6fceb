"""A stored calibration of another board that fits this one: offered by name when this board has none stored.

A board seen for the first time (a new key: another port, a replay of an older recording, a renamed board)
may well be one whose calibration is stored under another key. Each stored board's current magnetic
calibration is applied to the newest raw readings; the one under which the field magnitude varies least
is offered, if that spread is small (a calibration that fits turns the readings' ellipsoid into a sphere)
and well below the raw readings' own spread.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from studio.calibration import store

FITS_SPREAD = 0.03
"""Largest field-magnitude spread (std / mean of |B|) under a calibration that is offered (default 3 %)."""
BETTER_THAN_RAW = 0.5
"""... and at most this fraction of the raw readings' own spread (default a half): a board whose hard iron
is small fits every calibration about as well as none."""
MIN_POINTS = 200
"""Raw readings needed before a calibration is judged on them (default 200, 2 s at 100 Hz)."""


@dataclass(frozen=True, slots=True)
class OtherBoardFit:
    """The stored calibration of `board_key` fits the newest readings of a board that has none stored."""

    board_key: str
    spread_pct: float
    """Field-magnitude spread of the readings under that calibration, % of its mean."""
    raw_spread_pct: float
    """The same of the raw readings, %."""
    points: int

    def text(self) -> str:
        """The offer in words, for people."""
        return (f"The calibration stored for {self.board_key} fits this board: under it the field strength of the "
                f"last {self.points} readings varies by {self.spread_pct:.1f} % (raw: {self.raw_spread_pct:.1f} %).")


def spread(mag_ut: np.ndarray) -> float:
    """std / mean of the field magnitude of `mag_ut` (N×3), a fraction; inf when there is no field."""
    norms = np.linalg.norm(mag_ut, axis=1)
    mean = float(norms.mean()) if len(norms) else 0.0
    return float(norms.std() / mean) if mean > 0 else float("inf")


def fitting_calibration(raw_mag_ut: np.ndarray, this_board: str | None,
                        store_dir: str | Path | None = None) -> OtherBoardFit | None:
    """The best-fitting stored magnetic calibration of another board than `this_board`, if one fits
    (FITS_SPREAD, BETTER_THAN_RAW); None otherwise, and with fewer than MIN_POINTS finite readings."""
    raw = np.asarray(raw_mag_ut, dtype=float).reshape(-1, 3)
    raw = raw[np.isfinite(raw).all(axis=1)]
    if len(raw) < MIN_POINTS:
        return None
    raw_spread = spread(raw)
    best: OtherBoardFit | None = None
    for key, _path in store.stored_boards(store_dir):
        if key == this_board:
            continue
        cal, _err = store.load_magnetic(key, store_dir)  # an unreadable file is not offered
        if cal is None or not cal.is_calibrated:
            continue
        s = spread(cal.apply_array(raw))
        if s <= FITS_SPREAD and s <= BETTER_THAN_RAW * raw_spread and (best is None or s < best.spread_pct / 100):
            best = OtherBoardFit(key, 100 * s, 100 * raw_spread, len(raw))
    return best
