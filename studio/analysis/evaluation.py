"""One still recording's board evaluation from its file name and the evaluation options (`studio noise`'s work).

`evaluate_input(options)` loads the recording, finds (or takes) the still span and evaluates it; it returns an
`EvaluatedInput`, or a one-line error string for an unusable input or option, so a lot can keep the reason
in its row. `studio noise` and `studio report` share `EvaluationOptions`; the lot's workers receive them too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from studio.analysis.datasheets import DEFAULT_TOLERANCE_PCT
from studio.errors import StudioError

@dataclass(frozen=True, slots=True)
class EvaluationOptions:
    """What to evaluate and against which figures (`studio noise`'s --part, --datasheet, ... options)."""

    input: str = ""
    """Studio CSV or recording of a board lying still."""
    parts: tuple[str, ...] = ()
    """Bundled datasheets to compare with, each "P" or "P,P,..." (fxos8700, fxas21002, mpl3115); none by default."""
    datasheet: tuple[str, ...] = ()
    """The user's own limits, "KEY=VALUE" each (e.g. gyro.noise_density_mdps_rthz=25); they override `parts`."""
    tolerance_pct: float = DEFAULT_TOLERANCE_PCT
    """A figure passes up to this many % above its limit (default 0: the limit is a maximum)."""
    rate_hz: float | None = None
    """Nominal sample rate, Hz (default None: from the board timestamps)."""
    skip_s: float = 0.0
    """Seconds left out at the start (warm-up), s (default 0)."""
    span: str | None = None
    """"S:E", seconds S to E of board time from the first sample (default None: the longest still span)."""

    @classmethod
    def from_mapping(cls, given: Mapping[str, Any]) -> EvaluationOptions:
        """The options `given` names (by field name), each other one at its default; an unknown name is a
        TypeError rather than an option silently not used."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(given) - known)
        if unknown:
            raise TypeError(f"unknown evaluation options: {', '.join(unknown)}")
        values = {k: tuple(v) if k in ("parts", "datasheet") else v for k, v in given.items()}
        return cls(**values)


def evaluation_options(given: EvaluationOptions | Mapping[str, Any] = ()) -> EvaluationOptions:
    """`given` as `EvaluationOptions` (a mapping names fields; the rest keep their defaults)."""
    return given if isinstance(given, EvaluationOptions) else EvaluationOptions.from_mapping(dict(given))


def clean_json(value: Any) -> Any:
    """JSON-safe copy: non-finite floats become null (the contract never carries NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean_json(v) for v in value]
    return value


@dataclass(frozen=True, slots=True)
class EvaluatedInput:
    """What `evaluate_input` gives a command: the evaluation, the rows it covers, notes, and the span."""

    ev: Any
    """The `BoardEvaluation` of the span."""
    arrays: Any
    """The `SessionArrays` evaluated (the span only)."""
    notes: list[str]
    """Plain-language notes: the datasheet parts', then which span was evaluated and what it is short for."""
    span_s: tuple[float, float] | None
    """The span evaluated, [start, end] s of board time from the recording's first sample (None without
    timestamps)."""
    still: Any = None
    """The `StillSpan` detection over the recording (after --skip-s), None without a time base."""
    time_order: Any = None
    """The `TimeOrder` of the whole input's timestamps (backwards and repeated steps; None: not counted)."""

    @property
    def time_warning(self) -> str | None:
        """The one-line warning of timestamps that go back or repeat, None when they all go forward."""
        return None if self.time_order is None else self.time_order.warning(self.source)

    source: str = ""
    """The input's name, as the warning says it."""
    unreliable: tuple[str, ...] = ()
    """Figure keys the span is too short to measure (`studio.analysis.still.unreliable_figures`)."""


def parse_span(text: str) -> tuple[float, float] | str:
    """`--span S:E` as (S, E) seconds, or a one-line error."""
    start, sep, end = text.partition(":")
    try:
        first, last = float(start), float(end)
    except ValueError:
        return f"--span {text}: must be START:END in seconds, e.g. 10:250"
    if not sep or not (math.isfinite(first) and math.isfinite(last)):
        return f"--span {text}: must be START:END in seconds, e.g. 10:250"
    if not first < last:
        return f"--span {text}: the start must come before the end"
    return first, last


def evaluate_input(options: EvaluationOptions) -> EvaluatedInput | str:
    """Loads `options.input` and evaluates its still span (or `options.span`); returns an `EvaluatedInput`
    or a one-line error."""
    import numpy as np

    from studio.analysis.datasheets import parse_datasheet_items, part_figures
    from studio.analysis.session import SessionArrays
    from studio.analysis.span import evaluate_still_span
    from studio.analysis.timing import time_order
    from studio.sources import load_samples_or_reason, readings_problem

    names = [n for item in options.parts for n in item.split(",")]
    figures, notes, errors = part_figures(names)
    user, user_errors = parse_datasheet_items(options.datasheet)
    errors += user_errors
    if errors:
        return errors[0]
    rate = options.rate_hz
    if rate is not None and not (rate > 0 and math.isfinite(rate)):
        return f"--rate {rate}: must be a positive number of Hz"
    if not (options.tolerance_pct >= 0 and math.isfinite(options.tolerance_pct)):
        return f"--tolerance-pct {options.tolerance_pct}: must be a number ≥ 0"
    span = parse_span(options.span) if options.span is not None else None
    if isinstance(span, str):
        return span
    samples, reason = load_samples_or_reason(options.input)
    if samples is None:
        return reason
    if not samples:
        return f"{options.input}: no samples"
    problem = readings_problem(options.input, samples, ("accel_g", "gyro_dps", "mag_ut", "pressure_pa"),
                               any_of=True)
    if problem:
        return f"{problem}: nothing to analyse"
    loaded = SessionArrays.from_samples(samples)
    order = time_order(loaded.t_s)
    arrays = loaded.skip(options.skip_s)
    if len(arrays) == 0:
        return f"{options.input}: no samples left after --skip-s {options.skip_s:g}"
    t = loaded.board_time_s(rate)
    origin = float(np.nanmin(t)) if np.isfinite(t).any() else None
    result = evaluate_still_span(arrays, figures + user, options.tolerance_pct, rate_hz=rate, span_s=span,
                                 origin_s=origin)
    if result.error:
        if span is not None:
            return f"--span {options.span}: {result.error}"
        return f"{options.input}: {result.error}; choose a span with --span S:E to evaluate it anyway"
    ev = result.evaluation
    if not ev.sensors:
        why = "; ".join(ev.notes) or "no accelerometer, gyroscope, magnetometer or pressure readings"
        return f"{options.input}: nothing to analyse ({why})"
    warning = order.warning(str(options.input))
    notes = notes + ([warning] if warning else [])  # on the page and in the summary too, not only on stderr
    return EvaluatedInput(ev, result.arrays, notes + list(result.notes), result.span_s, result.still, order,
                          str(options.input), result.unreliable)


def evaluated(options: EvaluationOptions) -> EvaluatedInput:
    """`evaluate_input`, its error raised as a `StudioError`."""
    result = evaluate_input(options)
    if isinstance(result, str):
        raise StudioError(result)
    return result


def noise_json(result: EvaluatedInput, curves: bool = False) -> dict[str, Any]:
    """DESIGN.md's `studio noise --json` object of an evaluation (`curves`: with the Allan, PSD and
    period-histogram curves)."""
    out = clean_json(result.ev.to_json(curves=curves))
    out["timing"]["notes"] = result.notes + out["timing"]["notes"]
    if result.time_order is not None:  # the whole input's, where out_of_order is the span's
        out["timing"]["input_time_order"] = result.time_order.to_json()
    out["span_s"] = clean_json(list(result.span_s)) if result.span_s is not None else None
    from studio.analysis.report import conditions

    # session-level extras live under `timing` (the top level's keys are the contract's)
    out["timing"]["conditions"] = clean_json(conditions(result.arrays))
    for name in result.ev.sensors:  # what the span is too short for: the figure is given, but not to be trusted
        out[name]["unreliable"] = [k for k in result.unreliable if k in out[name]]
    return out
