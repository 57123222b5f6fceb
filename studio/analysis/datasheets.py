"""Datasheet figures and the pass/fail of measured noise against them (bundled NXP parts, or the user's own).

A figure is keyed `SENSOR.FIELD`, FIELD being a key of that sensor's `studio noise --json` object, e.g.
`gyro.noise_density_mdps_rthz=25`. Every figure is a limit that the measurement should not exceed:
each axis passes when |measured| ≤ value·(1 + tolerance). The default tolerance (10 %) absorbs the
estimator's own uncertainty and the fact that datasheets mostly quote typical values; set it to 0 for a
strict reading of a maximum.

The bundled figures are those of the project's reference (shared/reference/accuracy.md):
- FXOS8700: accelerometer noise density below 126 µg/√Hz; magnetometer below 100 nT/√Hz (≈1 µT rms at
  100 Hz bandwidth).
- FXAS21002: rate noise density 25 mdps/√Hz; zero-rate offset typically within ±3 °/s.
- MPL3115: the reference gives only its output scaling (Q18.2 Pa, 1/256 °C per count in NXP's driver),
  no noise figure; give one with `--datasheet pressure.std_pa=VALUE`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from studio.analysis.noise import SENSOR_UNITS, sensor_fields


@dataclass(frozen=True, slots=True)
class DatasheetFigure:
    """One limit: `key` is SENSOR.FIELD, `value` is in that field's unit."""

    key: str
    value: float
    source: str
    """The part name, or "user"."""
    note: str = ""


PARTS: dict[str, tuple[DatasheetFigure, ...]] = {
    "fxos8700": (
        DatasheetFigure("accel.noise_density_ug_rthz", 126.0, "FXOS8700",
                        "accelerometer noise density, below 126 µg/√Hz"),
        DatasheetFigure("mag.noise_density_nt_rthz", 100.0, "FXOS8700",
                        "magnetometer noise density, below 100 nT/√Hz"),
    ),
    "fxas21002": (
        DatasheetFigure("gyro.noise_density_mdps_rthz", 25.0, "FXAS21002", "rate noise density 25 mdps/√Hz"),
        DatasheetFigure("gyro.mean_dps", 3.0, "FXAS21002", "zero-rate offset, typically within ±3 °/s"),
    ),
    "mpl3115": (),
}

PART_NOTES: dict[str, str] = {
    "mpl3115": "MPL3115: the reference has no noise figure for this part; give one with "
               "--datasheet pressure.std_pa=VALUE",
}


def _validate_key(key: str) -> str | None:
    sensor, _, name = key.partition(".")
    if sensor not in SENSOR_UNITS:
        return f"datasheet key {key!r}: the sensor must be one of {', '.join(SENSOR_UNITS)} (as in accel.std_g)"
    fields = sensor_fields(sensor)
    if name not in fields:
        return f"datasheet key {key!r}: {sensor} has no figure {name!r}; choose one of {', '.join(fields)}"
    return None


def parse_datasheet_items(items: Iterable[str]) -> tuple[list[DatasheetFigure], list[str]]:
    """`KEY=VALUE` strings → figures; the errors come back as plain-language strings, never raised."""
    figures: list[DatasheetFigure] = []
    errors: list[str] = []
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep:
            errors.append(f"datasheet figure {item!r} is not KEY=VALUE")
            continue
        problem = _validate_key(key)
        if problem:
            errors.append(problem)
            continue
        try:
            value = float(text)
        except ValueError:
            errors.append(f"datasheet figure {item!r}: {text!r} is not a number")
            continue
        if not math.isfinite(value) or value < 0:
            errors.append(f"datasheet figure {item!r}: the limit must be a finite number ≥ 0")
            continue
        figures.append(DatasheetFigure(key, value, "user"))
    return figures, errors


def part_figures(names: Iterable[str]) -> tuple[list[DatasheetFigure], list[str], list[str]]:
    """The bundled figures of the named parts: (figures, notes, errors for unknown names)."""
    figures: list[DatasheetFigure] = []
    notes: list[str] = []
    errors: list[str] = []
    for raw in names:
        name = raw.strip().lower()
        if not name:
            continue
        if name not in PARTS:
            errors.append(f"unknown part {raw!r}; bundled parts: {', '.join(PARTS)}")
            continue
        figures.extend(PARTS[name])
        if name in PART_NOTES:
            notes.append(PART_NOTES[name])
    return figures, notes, errors


@dataclass(frozen=True, slots=True)
class Check:
    """One figure compared with its datasheet limit."""

    key: str
    limit: float
    measured: tuple[float | None, ...]
    """Per axis (one entry for pressure)."""
    passed: bool | None
    """None when nothing could be measured (sensor absent, figure undefined)."""
    source: str
    note: str
    tolerance_pct: float

    def to_json(self) -> dict[str, Any]:
        return {"key": self.key, "limit": self.limit, "measured": list(self.measured), "passed": self.passed,
                "source": self.source, "note": self.note, "tolerance_pct": self.tolerance_pct}


def compare(figures_json: Mapping[str, Any], figures: Iterable[DatasheetFigure],
            tolerance_pct: float = 10.0) -> list[Check]:
    """Checks each figure against `figures_json` (the `studio noise --json` object, keyed by sensor).

    A user figure for the same key as a bundled one replaces it (the user knows their part's grade).
    """
    chosen: dict[str, DatasheetFigure] = {}
    for f in figures:
        if f.key in chosen and chosen[f.key].source == "user" and f.source != "user":
            continue
        chosen[f.key] = f
    out: list[Check] = []
    allowed = 1.0 + tolerance_pct / 100.0
    for f in chosen.values():
        sensor, _, name = f.key.partition(".")
        obj = figures_json.get(sensor)
        raw = None if not isinstance(obj, Mapping) else obj.get(name)
        vals = raw if isinstance(raw, list) else [raw]
        measured = tuple(None if v is None or not math.isfinite(float(v)) else float(v) for v in vals)
        known = [abs(v) for v in measured if v is not None]
        passed = None if not known else all(v <= f.value * allowed for v in known)
        note = f.note if obj is not None else f"no {sensor} data in this recording"
        out.append(Check(f.key, f.value, measured, passed, f.source, note, tolerance_pct))
    return out
