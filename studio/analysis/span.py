"""Evaluating a session on its still span only: the span found (or the one asked for), the cut, and its notes.

`evaluate_still_span` is what `studio noise`, `studio report` and the page's Evaluate folder call, so
all three judge stillness the same way. Span times are seconds of board time from `origin_s` (the
session's first sample unless given: the CLI passes the recording's first sample, so `--skip-s` does
not move the numbers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from studio.analysis.datasheets import DEFAULT_TOLERANCE_PCT, DatasheetFigure
from studio.analysis.noise import NoiseParams
from studio.analysis.session import BoardEvaluation, SessionArrays, evaluate
from studio.analysis.still import StillParams, StillSpan, span_warnings, still_span, unreliable_figures
from studio.analysis.timing import TimingParams


@dataclass(frozen=True, slots=True)
class SpanEvaluation:
    """The evaluation of a session's still span, or why there is none."""

    evaluation: BoardEvaluation | None
    """None when `error` is set."""
    arrays: SessionArrays
    """The rows evaluated (the whole session given when no span could be placed in time)."""
    still: StillSpan | None
    """The still-span detection over the whole session (None when it has no time base)."""
    span_s: tuple[float, float] | None
    """First and last sample evaluated, s from the origin; None without a time base."""
    notes: tuple[str, ...] = ()
    """Which span was evaluated (first), then what it is too short for, in plain words."""
    unreliable: tuple[str, ...] = ()
    """The figure keys (`studio noise --json`) the span is too short to measure (`unreliable_figures`)."""
    error: str | None = None
    """Why nothing was evaluated (the board moved and was never still long enough; a span with no samples)."""


def evaluate_still_span(arrays: SessionArrays, datasheet: Iterable[DatasheetFigure] = (),
                        tolerance_pct: float = DEFAULT_TOLERANCE_PCT, rate_hz: float | None = None,
                        span_s: tuple[float, float] | None = None, origin_s: float | None = None,
                        still_params: StillParams = StillParams(), params: NoiseParams = NoiseParams(),
                        timing_params: TimingParams = TimingParams()) -> SpanEvaluation:
    """`evaluate` on the longest still span of `arrays`, or on `span_s` (start, end) when given."""
    datasheet = tuple(datasheet)
    t = arrays.board_time_s(rate_hz)
    if not np.isfinite(t).any():
        if span_s is not None:
            return SpanEvaluation(None, arrays, None, None, error=(
                "the record has no board timestamps, so a span cannot be placed: give the sample rate"))
        # No time base: nothing can be placed in time; `evaluate` says what is missing.
        ev = evaluate(arrays, datasheet, tolerance_pct, rate_hz, params, timing_params)
        return SpanEvaluation(ev, arrays, None, None)
    origin = float(np.nanmin(t)) if origin_s is None else float(origin_s)
    rel = t - origin
    found = still_span(rel, arrays.accel_g, arrays.gyro_dps, still_params, mag_ut=arrays.mag_ut)
    notes: list[str] = []
    if span_s is not None:
        start, end = span_s
        with np.errstate(invalid="ignore"):
            inside = rel[(rel >= start) & (rel <= end)]
        if not len(inside):
            return SpanEvaluation(None, arrays, found, None, error=(
                f"the span {start:g}–{end:g} s holds no samples: the record runs "
                f"{np.nanmin(rel):.1f}–{np.nanmax(rel):.1f} s"))
        first, last = float(inside.min()), float(inside.max())
        notes.append(f"evaluated the span {first:.1f}–{last:.1f} s asked for ({last - first:.1f} s of "
                     f"{float(np.nanmax(rel) - np.nanmin(rel)):.1f} s)")
        within = [(a, b) for a, b in found.moved_s if a <= last and b >= first]
        if within:
            notes.append("the board moved within it at " + ", ".join(f"{a:.1f}–{b:.1f} s" for a, b in within)
                         + ": its figures include that motion")
        elif found.reason and found.start_s is None:
            notes.append(f"stillness check: {found.reason}")
    elif not found.usable:
        return SpanEvaluation(None, arrays, found, None, error=found.reason)
    else:
        first, last = found.start_s, found.end_s
        notes.append(found.summary())
    notes += found.notes
    cut = arrays.span(first, last, rate_hz, origin)
    unreliable = unreliable_figures(last - first, params.allan)
    ev = evaluate(cut, datasheet, tolerance_pct, rate_hz, params, timing_params, unreliable)
    minima = tuple(a.allan.bias_instability_tau_s for s in ev.sensors.values() for a in s.axes
                   if a.allan.bias_instability_tau_s is not None and not a.allan.bias_instability_at_edge)
    notes += span_warnings(last - first, params.allan, minima)
    return SpanEvaluation(ev, cut, found, (first, last), tuple(notes), unreliable)
