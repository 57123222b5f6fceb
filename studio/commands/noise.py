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
from pathlib import Path
from typing import Any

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
    parser.add_argument("--tolerance-pct", type=float, default=10.0,
                        help="a figure passes up to this much above its limit (default 10)")
    parser.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="nominal sample rate (default: from the board timestamps)")
    parser.add_argument("--skip-s", type=float, default=0.0, metavar="S",
                        help="leave out the first S seconds (warm-up)")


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


def evaluate_input(args: argparse.Namespace):
    """Loads INPUT and evaluates it; returns (evaluation, arrays, notes) or a one-line error string."""
    from studio.analysis.datasheets import parse_datasheet_items, part_figures
    from studio.analysis.session import SessionArrays, evaluate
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
    samples, reason = load_samples_or_reason(args.input)
    if samples is None:
        return reason
    if not samples:
        return f"{args.input}: no samples"
    problem = readings_problem(args.input, samples, ("accel_g", "gyro_dps", "mag_ut", "pressure_pa"), any_of=True)
    if problem:
        return f"{problem}: nothing to analyse"
    arrays = SessionArrays.from_samples(samples).skip(args.skip_s)
    if len(arrays) == 0:
        return f"{args.input}: no samples left after --skip-s {args.skip_s:g}"
    ev = evaluate(arrays, figures + user, args.tolerance_pct, rate_hz=args.rate)
    if not ev.sensors:
        why = "; ".join(ev.notes) or "no accelerometer, gyroscope, magnetometer or pressure readings"
        return f"{args.input}: nothing to analyse ({why})"
    return ev, arrays, notes


def write_plot(path: str, ev, arrays, title: str, notes: tuple[str, ...] = ()) -> str | None:
    """Writes OUT.png (one sheet) or OUT.html (the report); returns an error string or None."""
    from studio.analysis.plots import PlotsUnavailable, summary_png
    from studio.analysis.report import render_html
    from studio.commands._output import OutputFile

    problem = plot_path_problem(path)
    if problem:
        return problem
    try:
        if Path(path).suffix.lower() == ".png":
            data = summary_png(ev, arrays)
        else:
            data = render_html(ev, arrays, title, notes=notes).encode("utf-8")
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


def _print_summary(ev, notes: list[str]) -> None:
    out = clean_json(ev.to_json())
    for name in ev.sensors:
        obj = out[name]
        print(f"{name}  ({obj['samples']} samples at {obj['rate_hz']:.4g} Hz)")
        for key, vals in obj.items():
            if key in ("rate_hz", "samples", "notes", "checks"):
                continue
            vals = vals if isinstance(vals, list) else [vals]
            cells = "  ".join("        –" if v is None else f"{v:>9.4g}" for v in vals)
            print(f"  {key:<26}{cells}")
    t = out["timing"]
    print("timing")
    for key in ("rate_hz", "period_std_s", "period_max_s", "gaps", "missing_samples", "dropped_seq",
                "out_of_order", "drift_ppm"):
        v = t.get(key)
        print(f"  {key:<26}{'–' if v is None else format(v, '.6g')}")
    for c in ev.checks:
        verdict = {True: "PASS", False: "FAIL", None: "n/a"}[c.passed]
        measured = ", ".join("–" if v is None else f"{v:.4g}" for v in c.measured)
        print(f"{verdict:<5} {c.key} ≤ {c.limit:g} (+{c.tolerance_pct:g} %): {measured}  [{c.source}]")
    for n in notes + [n for name in ev.sensors for n in out[name]["notes"]] + t["notes"]:
        print(f"note: {n}")


def run(args: argparse.Namespace) -> int:
    from studio.cli import fail

    if args.plot and (problem := plot_path_problem(args.plot)):
        return fail(problem)
    result = evaluate_input(args)
    if isinstance(result, str):
        return fail(result)
    ev, arrays, notes = result
    if args.json:
        out = clean_json(ev.to_json(curves=args.curves))
        out["timing"]["notes"] = notes + out["timing"]["notes"]
        print(json.dumps(out))
    else:
        _print_summary(ev, notes)
    if args.plot:
        error = write_plot(args.plot, ev, arrays, f"Board evaluation: {Path(args.input).name}",
                           tuple(notes))
        if error:
            return fail(error)
        if not args.json:
            print(f"wrote {args.plot}", file=sys.stderr)
    return 0
