"""Datasheet figures and the pass/fail of measured noise against them (bundled NXP parts, or the user's own).

A figure is keyed `SENSOR.FIELD`, FIELD being a key of that sensor's `studio noise --json` object, e.g.
`gyro.noise_density_mdps_rthz=25`. Every figure is a limit that the measurement should not exceed:
each axis passes when |measured| ≤ value·(1 + tolerance). The default tolerance is 0 %: a limit is read
as the maximum it states, so 101.4 nT/√Hz fails a limit of 100. A tolerance (`--tolerance-pct`) is an
explicit, stated allowance, e.g. for a datasheet that quotes a typical value; every `Check` carries the
one it was judged with, and its margin (limit − worst axis) says how close the call was.

The bundled figures are those of the project's reference (shared/reference/accuracy.md):
- FXOS8700: accelerometer noise density below 126 µg/√Hz; magnetometer below 100 nT/√Hz (≈1 µT rms at
  100 Hz bandwidth).
- FXAS21002: rate noise density 25 mdps/√Hz; zero-rate offset typically within ±3 °/s.
- MPL3115: the reference gives only its output scaling (Q18.2 Pa, 1/256 °C per count in NXP's driver),
  no noise figure; give one with `--datasheet pressure.std_pa=VALUE`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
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


DEFAULT_TOLERANCE_PCT = 0.0
"""How far above its limit a figure may be and still pass, % (default 0: the limit is a maximum)."""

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
    """The allowance above the limit this check was judged with, %."""

    @property
    def worst(self) -> float | None:
        """The largest |measured| over the axes, in the figure's unit (None: nothing measured).

        Magnitudes, because a limit like a zero-rate offset of ±3 °/s is as far out at −2.9 as at +2.9."""
        known = [abs(v) for v in self.measured if v is not None]
        return max(known) if known else None

    @property
    def margin(self) -> float | None:
        """limit − worst, in the figure's unit: negative when the worst axis is above the limit."""
        worst = self.worst
        return None if worst is None else self.limit - worst

    @property
    def margin_pct(self) -> float | None:
        """The margin as % of the limit (None when nothing was measured or the limit is 0)."""
        margin = self.margin
        return None if margin is None or self.limit == 0 else 100.0 * margin / self.limit

    def to_json(self) -> dict[str, Any]:
        return {"key": self.key, "limit": self.limit, "measured": list(self.measured), "passed": self.passed,
                "source": self.source, "note": self.note, "tolerance_pct": self.tolerance_pct,
                "worst": self.worst, "margin": self.margin, "margin_pct": self.margin_pct}


def compare(figures_json: Mapping[str, Any], figures: Iterable[DatasheetFigure],
            tolerance_pct: float = DEFAULT_TOLERANCE_PCT) -> list[Check]:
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
        note = f.note if obj is not None else f"no {sensor} data in this recording"
        unjudged = Check(f.key, f.value, measured, None, f.source, note, tolerance_pct)
        worst = unjudged.worst  # the verdict and the margin shown beside it come from the same number
        out.append(replace(unjudged, passed=None if worst is None else worst <= f.value * allowed))
    return out
