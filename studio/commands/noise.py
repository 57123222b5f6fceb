"""`studio noise INPUT [--json] [--plot OUT.png|.html] [--part fxos8700,...] [--datasheet KEY=VALUE ...]`.

Noise and timing analysis of a still board: per axis of each sensor the mean, std, PSD noise density and
the Allan-deviation figures (IEEE Std 952), temperature drift when there is a temperature, the stream's
timing health, and pass/fail against datasheet figures (bundled NXP parts or the user's own). INPUT is a
studio CSV or a recording (through `studio.sources.load_samples`). `--json` prints DESIGN.md's
`studio noise --json` object. Exit 0 whenever the input was readable (failed checks included), 2 with a
one-line error when it was not or an argument is wrong.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studio.analysis.datasheets import DEFAULT_TOLERANCE_PCT

NAME = "noise"
HELP = "noise (PSD density, Allan deviation) and timing health of a still board, against its datasheet"
OUTPUTS = ("plot",)
PLOT_SUFFIXES = (".png", ".html", ".htm")


def add_evaluation_arguments(parser: argparse.ArgumentParser) -> None:
    """The options `studio noise` and `studio report` share."""
    parser.add_argument("--part", action="append", default=[], metavar="P[,P...]",
                        help="compare with bundled datasheet figures: fxos8700, fxas21002, mpl3115")
    parser.add_argument("--datasheet", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help="your own limit for a figure, e.g. gyro.noise_density_mdps_rthz=25 (overrides --part)")
    parser.add_argument("--tolerance-pct", type=float, default=DEFAULT_TOLERANCE_PCT, metavar="PCT",
                        help="a figure passes up to this many %% above its limit (default 0: the limit is a "
                             "maximum); the page and the verdict lines state the tolerance used")
    parser.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="nominal sample rate (default: from the board timestamps)")
    parser.add_argument("--skip-s", type=float, default=0.0, metavar="S",
                        help="leave out the first S seconds (warm-up)")
    parser.add_argument("--span", default=None, metavar="S:E",
                        help="evaluate seconds S to E of board time from the first sample (default: the "
                             "longest span in which the board lay still)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="studio CSV or recording of a board lying still")
    parser.add_argument("--json", action="store_true", help="print the machine-readable result")
    parser.add_argument("--curves", action="store_true",
                        help="with --json: add the Allan, PSD and period-histogram curves")
    parser.add_argument("--plot", metavar="OUT.png|OUT.html", default=None,
                        help="also draw the figures (needs matplotlib): one PNG sheet or the HTML report")
    add_evaluation_arguments(parser)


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


def evaluate_input(args: argparse.Namespace) -> EvaluatedInput | str:
    """Loads INPUT and evaluates its still span (or `--span`); returns an `EvaluatedInput` or a one-line error.

    `args` needs the `add_evaluation_arguments` options and `input`; a Namespace without `span` means
    auto-detection.
    """
    import numpy as np

    from studio.analysis.datasheets import parse_datasheet_items, part_figures
    from studio.analysis.session import SessionArrays
    from studio.analysis.span import evaluate_still_span
    from studio.sources import load_samples_or_reason, readings_problem

    names = [n for item in args.part for n in item.split(",")]
    figures, notes, errors = part_figures(names)
    user, user_errors = parse_datasheet_items(args.datasheet)
    errors += user_errors
    if errors:
        return errors[0]
    if args.rate is not None and not (args.rate > 0 and math.isfinite(args.rate)):
        return f"--rate {args.rate}: must be a positive number of Hz"
    if not (args.tolerance_pct >= 0 and math.isfinite(args.tolerance_pct)):
        return f"--tolerance-pct {args.tolerance_pct}: must be a number ≥ 0"
    span_text = getattr(args, "span", None)
    span = parse_span(span_text) if span_text is not None else None
    if isinstance(span, str):
        return span
    samples, reason = load_samples_or_reason(args.input)
    if samples is None:
        return reason
    if not samples:
        return f"{args.input}: no samples"
    problem = readings_problem(args.input, samples, ("accel_g", "gyro_dps", "mag_ut", "pressure_pa"), any_of=True)
    if problem:
        return f"{problem}: nothing to analyse"
    loaded = SessionArrays.from_samples(samples)
    arrays = loaded.skip(args.skip_s)
    if len(arrays) == 0:
        return f"{args.input}: no samples left after --skip-s {args.skip_s:g}"
    t = loaded.board_time_s(args.rate)
    origin = float(np.nanmin(t)) if np.isfinite(t).any() else None
    result = evaluate_still_span(arrays, figures + user, args.tolerance_pct, rate_hz=args.rate, span_s=span,
                                 origin_s=origin)
    if result.error:
        if span is not None:
            return f"--span {span_text}: {result.error}"
        return f"{args.input}: {result.error}; choose a span with --span S:E to evaluate it anyway"
    ev = result.evaluation
    if not ev.sensors:
        why = "; ".join(ev.notes) or "no accelerometer, gyroscope, magnetometer or pressure readings"
        return f"{args.input}: nothing to analyse ({why})"
    return EvaluatedInput(ev, result.arrays, notes + list(result.notes), result.span_s, result.still)


def write_plot(path: str, input_path: str, result: EvaluatedInput) -> str | None:
    """Writes OUT.png (one sheet) or OUT.html (the `studio report` page); returns an error string or None."""
    from studio.analysis.plots import PlotsUnavailable, summary_png
    from studio.commands._output import OutputFile
    from studio.commands.report import report_page  # report builds on this module, so imported here

    problem = plot_path_problem(path)
    if problem:
        return problem
    try:
        if Path(path).suffix.lower() == ".png":
            data = summary_png(result.ev, result.arrays)
        else:
            data = report_page(input_path, result, f"Board evaluation: {Path(input_path).name}").encode("utf-8")
        with OutputFile(path, binary=True) as f:
            f.write(data)
    except PlotsUnavailable as exc:
        return str(exc)
    except OSError as exc:
        return f"{path}: {exc.strerror or exc}"
    return None


def plot_path_problem(path: str) -> str | None:
    """Why --plot PATH is not a plot file name (checked before the input is read), or None."""
    if Path(path).suffix.lower() not in PLOT_SUFFIXES:
        return f"--plot {path}: the file must end in .png or .html"
    return None


def _aligned(rows: list[list[str]], left: tuple[int, ...] = (0,)) -> list[str]:
    """Rows of cells as lines, two spaces apart: the `left` columns left-aligned (text), the rest
    right-aligned (numbers)."""
    widths = [max(len(r[i]) for r in rows if i < len(r)) for i in range(max(len(r) for r in rows))]
    return ["  " + "  ".join(c.ljust(widths[i]) if i in left else c.rjust(widths[i]) for i, c in enumerate(r)).rstrip()
            for r in rows]


def _print_summary(ev, notes: list[str]) -> None:
    """The terminal table: the report's human labels with units, intervals, and the verdict lines."""
    from studio.analysis.noise import AXES
    from studio.analysis.report import FIELD_LABELS, SENSOR_NAMES, TIMING_LABELS, _fmt, check_texts, figure_label
    from studio.analysis.report import interval_text

    out = clean_json(ev.to_json())
    for name in ev.sensors:
        obj = out[name]
        vector = any(isinstance(obj.get(k), list) for k in FIELD_LABELS)
        print(f"{SENSOR_NAMES.get(name, name)}  ({obj['samples']} samples at {_fmt(obj['rate_hz'])} Hz)")
        rows = [["figure", *(AXES if vector else ("value",))]]
        for key, label in FIELD_LABELS.items():
            if key not in obj:
                continue
            vals = obj[key] if isinstance(obj[key], list) else [obj[key]]
            cells = []
            for i, v in enumerate(vals):
                interval = interval_text(obj, key, i if vector else None)
                cells.append(_fmt(v) + ("" if interval is None else f" ({interval})"))
            rows.append([label, *cells])
        print("\n".join(_aligned(rows)))
    if any(k.endswith("_lo") for name in ev.sensors for k in out[name]):
        print("  (in brackets: the figure's confidence interval, lo–hi)")
    t = out["timing"]
    print("timing")
    print("\n".join(_aligned([[label, _fmt(t.get(key), scale)] for key, label, scale in TIMING_LABELS])))
    if ev.checks:
        tolerances = ", ".join(sorted({f"{c.tolerance_pct:g} %" for c in ev.checks}))
        print(f"datasheet (tolerance {tolerances}; margin = limit − worst axis, negative when over)")
        rows = []
        for c in ev.checks:
            x = check_texts(c)
            rows.append([x["verdict"], f"{figure_label(c.key)} [{c.key}]", f"limit {x['limit']}",
                         f"measured {x['measured']}", f"margin {x['margin']} ({x['margin_pct']})",
                         f"tolerance {x['tolerance']}", c.source])
        print("\n".join(_aligned(rows, left=(0, 1, 2, 3, 4, 5, 6))))
    for n in notes + [n for name in ev.sensors for n in out[name]["notes"]] + t["notes"]:
        print(f"note: {n}")


def run(args: argparse.Namespace) -> int:
    from studio.cli import fail

    if args.plot and (problem := plot_path_problem(args.plot)):
        return fail(problem)
    result = evaluate_input(args)
    if isinstance(result, str):
        return fail(result)
    ev, notes = result.ev, result.notes
    if args.json:
        out = clean_json(ev.to_json(curves=args.curves))
        out["timing"]["notes"] = notes + out["timing"]["notes"]
        out["span_s"] = clean_json(list(result.span_s)) if result.span_s is not None else None
        print(json.dumps(out))
    else:
        _print_summary(ev, notes)
    if args.plot:
        error = write_plot(args.plot, args.input, result)
        if error:
            return fail(error)
        if not args.json:
            print(f"wrote {args.plot}", file=sys.stderr)
    return 0
