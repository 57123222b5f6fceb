"""Lot evaluation: many recordings of still boards → one JSON row per unit, and the spread across the units.

`evaluate_unit(path, options)` is the worker: a top-level function of plain values (a path and the
`studio noise` options, `EvaluationOptions` or a dict of its fields) that returns a JSON-able row and never
raises, so it can run in process, in a `ProcessPoolExecutor` or on a Dask cluster and its result travels
as a small dict.
`evaluate_lot(paths, options, run)` runs it over a lot (results in input order) and `lot_spread(rows)`
gives, per figure and axis, the mean, std, worst and count across the units that measured it, and the
pass rate of every datasheet check.

A row: `{"unit", "file", "error", "span_s", "figures", "checks", "notes"}`. `error` is null for an
evaluated unit and a one-line reason otherwise (then `figures` is {} and `checks` []); `span_s` is the
still span evaluated, [start, end] s of board time from the first sample; `figures` is the unit's
`studio noise --json` object without the per-sensor `checks` and `notes` (those are the row's flat
`checks` and `notes`, which also carry checks of sensors the unit does not have).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from studio.analysis.evaluation import EvaluationOptions, evaluation_options
from studio.analysis.noise import sensor_fields

RECORDING_SUFFIXES = (".sfr", ".csv")
TIMING_FIELDS = ("rate_hz", "period_std_s", "period_max_s", "gaps", "missing_samples", "dropped_seq",
                 "drift_ppm")
"""The timing figures whose spread a lot shows (the stream's health per unit)."""
DASK_HINT = "pip install -e '.[dask]'"


@dataclass(frozen=True, slots=True)
class LotRun:
    """Where a lot is evaluated."""

    jobs: int | None = None
    """Worker processes on this machine (None: os.cpu_count(); 1: in this process, for debugging)."""
    dask_scheduler: str | None = None
    """Address of an existing Dask scheduler (tcp://host:8786); when set, `jobs` is not used."""
    connect_timeout_s: float = 5.0
    """How long to try reaching the scheduler before giving up, s (default 5)."""


@dataclass(frozen=True, slots=True)
class Lot:
    """A lot's rows (in input order) and their spread."""

    rows: tuple[dict[str, Any], ...]
    spread: dict[str, Any]
    pass_rates: tuple[dict[str, Any], ...]
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {"units": len(self.rows), "evaluated": sum(r["error"] is None for r in self.rows),
                "rows": list(self.rows), "spread": self.spread, "pass_rates": list(self.pass_rates),
                "notes": list(self.notes)}


def _evaluation_of(result: Any) -> tuple[Any, list[str], list[float] | None] | str:
    """`evaluate_input`'s result as (evaluation, notes, span evaluated [start, end] s or None), or its error
    string: the one place that knows its return shape."""
    if isinstance(result, str):
        return result
    return result.ev, list(result.notes), None if result.span_s is None else [float(v) for v in result.span_s]


def _unit_name(path: str) -> str:
    return Path(path).stem or str(path)


def error_row(path: str, error: str) -> dict[str, Any]:
    return {"unit": _unit_name(path), "file": str(path), "error": error, "span_s": None, "figures": {},
            "checks": [], "notes": []}


def evaluate_unit(path: str, options: EvaluationOptions | Mapping[str, Any]) -> dict[str, Any]:
    """One unit's JSON-able row (see the module docstring); an unreadable recording gives a row with its
    `error`, never an exception, so one bad unit cannot stop the lot."""
    from studio.analysis.evaluation import clean_json, evaluate_input

    path = str(path)
    try:
        result = _evaluation_of(evaluate_input(replace(evaluation_options(options), input=path)))
        if isinstance(result, str):
            return error_row(path, result)
        ev, notes, span_s = result
        figures = clean_json(ev.to_json())
    except Exception as exc:  # a bug or an odd file costs this unit its row, not the lot
        return error_row(path, f"{path}: {type(exc).__name__}: {exc}".splitlines()[0])
    for name, obj in figures.items():
        obj.pop("checks", None)
        notes += [n if n.startswith(name) else f"{name}: {n}" for n in obj.pop("notes", [])]
    checks = [clean_json(c.to_json()) for c in ev.checks]
    return {"unit": _unit_name(path), "file": path, "error": None, "span_s": clean_json(span_s),
            "figures": figures, "checks": checks, "notes": notes}


def find_recordings(inputs: Sequence[str]) -> tuple[list[str], list[str]] | str:
    """The lot's files and a note per folder: files as given, each folder's recordings and studio CSVs
    (not recursive, sorted by name). A folder without any is a one-line error string."""
    from studio.recording import is_recording

    def wanted(p: Path) -> bool:
        if p.name.startswith(".") or not p.is_file():
            return False
        if p.suffix.lower() in RECORDING_SUFFIXES:
            return True
        try:
            return is_recording(p)
        except OSError:  # unreadable and not named like a recording: not one of ours
            return False

    paths: list[str] = []
    notes: list[str] = []
    for item in inputs:
        folder = Path(item)
        if not folder.is_dir():
            paths.append(str(item))
            continue
        try:
            found = sorted((p for p in folder.iterdir() if wanted(p)), key=lambda p: p.name)
        except OSError as exc:
            return f"{item}: {exc.strerror or exc}"
        if not found:
            return f"{item}: no recordings (*.sfr) or studio CSVs (*.csv) in this folder"
        notes.append(f"{item}: {len(found)} recording{'s' if len(found) != 1 else ''} found")
        paths += [str(p) for p in found]
    return paths, notes


def evaluate_in_pool(paths: Sequence[str], options: EvaluationOptions | Mapping[str, Any], jobs: int) -> list[dict[str, Any]]:
    """The rows from a pool of `jobs` worker processes (at most one per path), in the order of `paths`."""
    with ProcessPoolExecutor(max_workers=min(jobs, len(paths))) as pool:
        futures = [pool.submit(evaluate_unit, p, options) for p in paths]
        return [_row_of(f, p) for f, p in zip(futures, paths)]


def _row_of(future: Future, path: str) -> dict[str, Any]:
    try:
        return future.result()
    except Exception as exc:  # the worker process died (out of memory, a crash in native code)
        return error_row(path, f"{path}: the worker evaluating it failed ({type(exc).__name__}: {exc})")


def _on_dask(paths: Sequence[str], options: EvaluationOptions, run: LotRun) -> list[dict[str, Any]] | str:
    try:
        from distributed import Client
    except ImportError:
        return f"--dask needs dask.distributed, which is not installed: {DASK_HINT}"
    try:
        client = Client(run.dask_scheduler, timeout=run.connect_timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return f"--dask {run.dask_scheduler}: cannot reach the scheduler ({why})"
    with client:
        # pure=False: two paths with the same content are still two units
        futures = client.map(evaluate_unit, list(paths), options=options, pure=False)
        return [_row_of(f, p) for f, p in zip(futures, paths)]


def evaluate_lot(paths: Sequence[str], options: EvaluationOptions | Mapping[str, Any],
                 run: LotRun = LotRun()) -> list[dict[str, Any]] | str:
    """Every unit's row, in the order of `paths` whatever the order they finish in; or a one-line error
    when the lot could not be run at all (no Dask, an unreachable scheduler, a bad --jobs)."""
    options = evaluation_options(options)
    if not paths:
        return "no recordings to evaluate"
    if run.dask_scheduler:
        return _on_dask(paths, options, run)
    jobs = (os.cpu_count() or 1) if run.jobs is None else run.jobs
    if jobs < 1:
        return f"--jobs {jobs}: must be at least 1"
    if jobs == 1 or len(paths) == 1:
        return [evaluate_unit(p, options) for p in paths]
    return evaluate_in_pool(paths, options, jobs)


def _finite(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _stats(values: list[tuple[str, float]]) -> dict[str, Any]:
    """mean, std (ddof=1; None for one unit), worst (largest |value|: datasheet figures are limits) with its
    unit, and n for one axis's (unit, value) pairs."""
    if not values:
        return {"n": 0, "mean": None, "std": None, "worst": None, "worst_unit": None}
    x = np.array([v for _, v in values])
    i = int(np.argmax(np.abs(x)))
    return {"n": len(x), "mean": float(x.mean()), "std": float(x.std(ddof=1)) if len(x) > 1 else None,
            "worst": float(abs(x[i])), "worst_unit": values[i][0]}


def _figure_spread(rows: Sequence[Mapping[str, Any]], sensor: str, field: str) -> dict[str, Any] | None:
    per_axis: list[list[tuple[str, float]]] = []
    vector = False
    for row in rows:
        raw = row["figures"].get(sensor, {}).get(field)
        vector = vector or isinstance(raw, list)
        vals = raw if isinstance(raw, list) else [raw]
        for i, v in enumerate(vals):
            while len(per_axis) <= i:
                per_axis.append([])
            if (f := _finite(v)) is not None:
                per_axis[i].append((row["unit"], f))
    if not any(per_axis):
        return None
    stats = [_stats(a) for a in per_axis]
    if not vector:
        return stats[0]
    return {key: [s[key] for s in stats] for key in stats[0]}


def lot_spread(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per sensor and figure (and `timing`), the spread across the evaluated units: `{"n", "mean", "std",
    "worst", "worst_unit"}`, each a 3-list per axis for a vector sensor. Figures no unit measured are
    left out."""
    good = [r for r in rows if r["error"] is None]
    out: dict[str, Any] = {}
    for sensor in ("accel", "gyro", "mag", "pressure"):
        if not any(sensor in r["figures"] for r in good):
            continue
        fields = {f: s for f in sensor_fields(sensor) if (s := _figure_spread(good, sensor, f)) is not None}
        if fields:
            out[sensor] = fields
    timing = {f: s for f in TIMING_FIELDS if (s := _figure_spread(good, "timing", f)) is not None}
    if timing:
        out["timing"] = timing
    return out


def _call(check: Mapping[str, Any]) -> bool | None:
    """True for a pass, False for a fail, None for inconclusive or unmeasured (`verdict`; `passed` for a
    check judged before verdicts had intervals)."""
    if "verdict" in check:
        return {"pass": True, "fail": False}.get(check["verdict"])
    return check["passed"]


def pass_rates(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per datasheet check: `{"key", "limit", "tolerance_pct", "source", "passed", "failed", "checked",
    "inconclusive", "unmeasured", "rate", "failed_units", "inconclusive_units"}`. `checked` = passed +
    failed; `inconclusive` counts the units whose interval straddles the limit (neither passed nor failed);
    `unmeasured` the units without a verdict (the figure could not be measured, or the recording not read),
    so checked, inconclusive and unmeasured add up to the lot's units; `rate` = passed / checked (None when
    nothing was checked)."""
    first: dict[str, Mapping[str, Any]] = {}
    verdicts: dict[str, list[tuple[str, bool | None]]] = {}
    for row in rows:
        for c in row["checks"]:
            first.setdefault(c["key"], c)
    for key in first:
        verdicts[key] = [(r["unit"], next((_call(c) for c in r["checks"] if c["key"] == key), None))
                         for r in rows]
    out = []
    for key, c in first.items():
        passed = sum(v is True for _, v in verdicts[key])
        failed = [u for u, v in verdicts[key] if v is False]
        checked = passed + len(failed)
        unsure = [r["unit"] for r in rows for c in r["checks"] if c["key"] == key and c.get("verdict") == "inconclusive"]
        out.append({"key": key, "limit": c["limit"], "tolerance_pct": c["tolerance_pct"], "source": c["source"],
                    "passed": passed, "failed": len(failed), "checked": checked,
                    "inconclusive": len(unsure), "unmeasured": len(rows) - checked - len(unsure),
                    "rate": passed / checked if checked else None, "failed_units": failed,
                    "inconclusive_units": unsure})
    return out


def lot_notes(rows: Sequence[Mapping[str, Any]], notes: Iterable[str] = ()) -> tuple[str, ...]:
    """The lot's notes: `notes`, then each note every evaluated unit has (once), then the others with
    their unit's name; unreadable units are counted (their reasons are in their rows)."""
    good = [r for r in rows if r["error"] is None]
    common = [n for n in (good[0]["notes"] if good else []) if all(n in r["notes"] for r in good[1:])]
    out = list(notes) + common
    out += [f"{r['unit']}: {n}" for r in good for n in r["notes"] if n not in common]
    bad = len(rows) - len(good)
    if bad:
        out.append(f"{bad} of {len(rows)} unit{'s' if len(rows) != 1 else ''} could not be evaluated "
                   "(see their rows)")
    return tuple(out)


def make_lot(rows: Sequence[dict[str, Any]], notes: Iterable[str] = ()) -> Lot:
    return Lot(tuple(rows), lot_spread(rows), tuple(pass_rates(rows)), lot_notes(rows, notes))
