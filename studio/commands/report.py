"""`studio report RECORDING -o report.html`: the board evaluation of a session as one self-contained page.

The page has the noise figures of every sensor, the timing health, the datasheet checks (`--part`,
`--datasheet`, as for `studio noise`) and the plots as embedded PNGs (matplotlib; `--no-plots` gives the
tables alone). Exit 0 when the page was written, 2 with a one-line error otherwise.

`studio report REC1 REC2 ... | FOLDER -o lot.html [--jobs N] [--dask SCHEDULER] [--json]`: with more than
one input, a folder, `--json` or `--dask`, the lot report instead (`studio.analysis.lot`): a row per unit, the
spread across the units and the pass rate of each datasheet check; the units are evaluated in `--jobs`
worker processes, or on the Dask cluster at `--dask`. A unit that cannot be read gets a row saying why;
exit 2 only when no unit at all could be evaluated.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from studio.commands.noise import add_evaluation_arguments, evaluate_input

NAME = "report"
HELP = "write a self-contained HTML evaluation report (noise, timing, datasheet checks, plots) of a session"
OUTPUTS = ("output",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="RECORDING", nargs="+",
                        help="recording or studio CSV of the session; several, or a folder of them, for a lot")
    parser.add_argument("-o", "--output", required=True, metavar="report.html",
                        help="the page to write ('-' = stdout)")
    parser.add_argument("--title", default=None, help="page title (default: from the file name)")
    parser.add_argument("--no-plots", action="store_true", help="tables only (no matplotlib needed)")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="lot: worker processes (default: one per core; 1 = in this process)")
    parser.add_argument("--dask", default=None, metavar="SCHEDULER",
                        help="lot: evaluate on this Dask scheduler, e.g. tcp://host:8786 "
                             "(pip install -e '.[dask]')")
    parser.add_argument("--json", action="store_true", help="lot: also print the lot (rows, spread) as JSON")
    add_evaluation_arguments(parser)


def _is_lot(args: argparse.Namespace) -> bool:
    return len(args.input) > 1 or args.json or bool(args.dask) or any(Path(p).is_dir() for p in args.input)


def run(args: argparse.Namespace) -> int:
    if _is_lot(args):
        return run_lot(args)
    args = argparse.Namespace(**{**vars(args), "input": args.input[0]})
    return run_single(args)


def run_lot(args: argparse.Namespace) -> int:
    import json

    from studio.analysis.lot import LotRun, evaluate_lot, evaluation_options, find_recordings, make_lot
    from studio.analysis.lot_report import render_lot_html
    from studio.cli import fail
    from studio.commands._output import STDOUT, write_text

    if args.json and args.output == STDOUT:
        return fail("--json prints to stdout: write the page to a file (-o lot.html)")
    found = find_recordings(args.input)
    if isinstance(found, str):
        return fail(found)
    paths, notes = found
    for note in notes:
        print(note, file=sys.stderr)
    rows = evaluate_lot(paths, evaluation_options(args), LotRun(jobs=args.jobs, dask_scheduler=args.dask))
    if isinstance(rows, str):
        return fail(rows)
    errors = [r["error"] for r in rows if r["error"] is not None]
    if len(errors) == len(rows):
        # one reason for every unit is an option's fault (checked before any file is read): say it once
        if len(set(errors)) == 1:
            return fail(errors[0])
        return fail(f"none of the {len(rows)} units could be evaluated; the first: {errors[0]}")
    lot = make_lot(rows, notes)
    page = render_lot_html(lot, args.title or f"Lot evaluation: {len(rows)} units")
    error = write_text(args.output, page)
    if error:
        return fail(error)
    if args.json:
        from studio.commands.noise import clean_json

        print(json.dumps(clean_json(lot.to_json())))
    if args.output != STDOUT:
        print(f"wrote {args.output} ({len(rows) - len(errors)} of {len(rows)} units evaluated)",
              file=sys.stderr if args.json else sys.stdout)
    return 0


def report_page(input_path: str, result, title: str, plots: bool = True) -> str:
    """The page of one evaluated session (`EvaluatedInput`): where it came from, the calibration it was
    recorded with, and its figures. `studio noise --plot OUT.html` writes the same page.

    Raises `PlotsUnavailable` when plots are asked for and matplotlib is missing.
    """
    import time

    from studio.analysis.calibration_review import review_calibration
    from studio.analysis.provenance import read_provenance
    from studio.analysis.report import render_html

    provenance = read_provenance(input_path)
    # the calibration is checked on the raw readings evaluated, those of the still span
    calibration = review_calibration(provenance.calibration if provenance.source == "recording" else None,
                                     result.arrays.mag_ut, result.arrays.accel_g)
    still = result.still
    record_s = None
    if still is not None and still.record_start_s is not None and still.record_end_s is not None:
        record_s = (still.record_start_s, still.record_end_s)
    return render_html(result.ev, result.arrays, title, plots=plots, notes=tuple(result.notes),
                       provenance=provenance, calibration=calibration, span_s=result.span_s, record_s=record_s,
                       generated_utc=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))


def run_single(args: argparse.Namespace) -> int:
    """One session's page: its evaluation, where it came from, and the calibration it was recorded with."""
    from studio.analysis.plots import PlotsUnavailable
    from studio.cli import fail
    from studio.commands._output import STDOUT, write_text

    result = evaluate_input(args)
    if isinstance(result, str):
        return fail(result)
    title = args.title or f"Board evaluation: {Path(args.input).name}"
    try:
        page = report_page(args.input, result, title, plots=not args.no_plots)
    except PlotsUnavailable as exc:
        return fail(f"{exc}; or use --no-plots")
    error = write_text(args.output, page)
    if error:
        return fail(error)
    if args.output != STDOUT:
        print(f"wrote {args.output}")
    return 0
