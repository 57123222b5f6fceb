"""Datasheet figures and the pass/fail of measured noise against them (bundled NXP parts, or the user's own).

A figure is keyed `SENSOR.FIELD`, FIELD being a key of that sensor's `studio noise --json` object, e.g.
`gyro.noise_density_mdps_rthz=25`. Every figure is a limit that the measurement should not exceed:
each axis passes when |measured| ≤ value·(1 + tolerance). The default tolerance is 0 %: a limit is read
as the maximum it states, so 101.4 nT/√Hz fails a limit of 100. A tolerance (`--tolerance-pct`) is an
explicit, stated allowance, e.g. for a datasheet that quotes a typical value; every `Check` carries the
one it was judged with, and its margin (limit − worst axis) says how close the call was.

A measured figure is an estimate: where it has a confidence interval (the noise density, the Allan
figures, the mean), the verdict is judged on the interval at `VERDICT_CONFIDENCE` for the check (each
axis at 1 − (1 − c)/axes, so the check as a whole is wrong at most 1 − c of the time): `pass` when
every axis's interval is at or below the limit, `fail` when some axis's is wholly above it, and
`inconclusive` (needs a longer record) when one straddles it. An interval narrows as 1/√(record length)
(χ² degrees of freedom grow with it), so an inconclusive check also says how long a record would
decide it (`needed_s`). Figures without an interval (std, temperature drift) are judged on the value.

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
VERDICT_CONFIDENCE = 0.99
"""Confidence of a check's verdict (over all its axes together). A part built exactly at its limit is
then called FAIL (or PASS) by chance in at most 1 % of the checks, and inconclusive otherwise."""
VERDICTS = ("pass", "fail", "inconclusive")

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
    """The worst axis's value at or below the limit, its uncertainty aside (the call is `verdict`); None
    when nothing could be measured (sensor absent, figure undefined)."""
    source: str
    note: str
    tolerance_pct: float
    """The allowance above the limit this check was judged with, %."""
    verdict: str | None = None
    """"pass", "fail" or "inconclusive" (the interval straddles the limit); None when nothing was measured."""
    intervals: tuple[tuple[float, float] | None, ...] = ()
    """Per axis, the (lo, hi) of |figure| the verdict was judged on (None: judged on the value alone)."""
    confidence: float = VERDICT_CONFIDENCE
    record_s: float | None = None
    """The length of the still span the figures come from, s."""
    needed_s: float | None = None
    """Inconclusive only: about how long a record would decide it, s (inf: the figure sits on the limit)."""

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
                "worst": self.worst, "margin": self.margin, "margin_pct": self.margin_pct,
                "verdict": self.verdict, "intervals": [None if iv is None else list(iv) for iv in self.intervals],
                "confidence": self.confidence, "record_s": self.record_s,
                "needed_s": None if self.needed_s is None or not math.isfinite(self.needed_s) else self.needed_s,
                "on_limit": self.needed_s is not None and not math.isfinite(self.needed_s)}


def magnitude_interval(lo: float, hi: float) -> tuple[float, float]:
    """The interval of |x| for x in [lo, hi]."""
    if lo >= 0:
        return lo, hi
    if hi <= 0:
        return -hi, -lo
    return 0.0, max(-lo, hi)


def _needed_s(value: float, interval: tuple[float, float], limit: float, record_s: float | None,
              linear: bool) -> float | None:
    """How long a record would make `interval` (around |value|) clear `limit`, if it narrows as 1/√length:
    in log for the χ²-bounded figures, linearly for the mean. inf when the value is on the limit."""
    if record_s is None or not record_s > 0:
        return None
    lo, hi = interval
    if linear:
        half, gap = (hi - value if value <= limit else value - lo), abs(value - limit)
    else:
        if not (value > 0 and limit > 0 and lo > 0):
            return None
        half, gap = (math.log(hi / value) if value <= limit else math.log(value / lo)), abs(math.log(value / limit))
    if gap == 0:
        return math.inf
    return record_s * (half / gap) ** 2


def judge(value: float | None, interval: tuple[float, float] | None, limit: float) -> str | None:
    """One axis: "pass", "fail" or "inconclusive" for |value| (with the |value| interval) against `limit`."""
    if value is None:
        return None
    if interval is None:
        return "pass" if abs(value) <= limit else "fail"
    lo, hi = interval
    if hi <= limit:
        return "pass"
    return "fail" if lo > limit else "inconclusive"


def verdict_of(axes: Iterable[str | None]) -> str | None:
    """A check's verdict from its axes': any fail fails, else any inconclusive, else pass."""
    known = [v for v in axes if v is not None]
    if not known:
        return None
    return "fail" if "fail" in known else ("inconclusive" if "inconclusive" in known else "pass")


def compare(figures_json: Mapping[str, Any], figures: Iterable[DatasheetFigure],
            tolerance_pct: float = DEFAULT_TOLERANCE_PCT, *,
            intervals: Mapping[str, tuple[tuple[float, float] | None, ...]] | None = None,
            record_s: float | None = None, confidence: float = VERDICT_CONFIDENCE,
            unreliable: Iterable[str] = ()) -> list[Check]:
    """Checks each figure against `figures_json` (the `studio noise --json` object, keyed by sensor).

    `intervals` maps a key (SENSOR.FIELD) to each axis's (lo, hi) of the signed figure at the verdict's
    confidence (`figure_intervals`); a key without one is judged on its value. `unreliable` keys (a span too
    short for them) are inconclusive whatever they measure. A user figure for the same key as a bundled one
    replaces it (the user knows their part's grade).
    """
    intervals = intervals or {}
    unreliable = set(unreliable)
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
        unjudged = Check(f.key, f.value, measured, None, f.source, note, tolerance_pct, confidence=confidence,
                         record_s=record_s)
        limit = f.value * allowed
        given = tuple(intervals.get(f.key, ()))
        axis_iv = tuple(None if i >= len(given) or given[i] is None or v is None else magnitude_interval(*given[i])
                        for i, v in enumerate(measured))
        axis_verdicts = [judge(None if v is None else abs(v), iv, limit) for v, iv in zip(measured, axis_iv)]
        verdict = verdict_of(axis_verdicts)
        needed = None
        if verdict == "inconclusive":
            linear = name.startswith("mean_")
            needs = [_needed_s(abs(v), iv, limit, record_s, linear) for v, iv, a in zip(measured, axis_iv, axis_verdicts)
                     if a == "inconclusive" and iv is not None]
            needs = [n for n in needs if n is not None]
            needed = max(needs) if needs else None
        if f.key.partition(".")[2] in unreliable and verdict is not None:
            verdict, needed = "inconclusive", None
            note = f"{note}; the still span is too short to measure this figure".lstrip("; ")
        worst = unjudged.worst  # `passed` and the margin shown beside it come from the same number
        out.append(replace(unjudged, passed=None if worst is None else worst <= limit, verdict=verdict,
                           intervals=axis_iv, needed_s=needed, note=note))
    return out
