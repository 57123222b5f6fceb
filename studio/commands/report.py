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

from studio.commands.noise import add_evaluation_arguments, evaluation_options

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
    return run_lot(args) if _is_lot(args) else run_single(args)


def _write(path: str, page: str) -> None:
    from studio.output_files import write_text
    from studio.errors import StudioError

    error = write_text(path, page)
    if error:
        raise StudioError(error)


def run_lot(args: argparse.Namespace) -> int:
    import json

    from studio.analysis.evaluation import clean_json
    from studio.analysis.lot import LotRun
    from studio.analysis.lot_run import lot_recordings, lot_report
    from studio.output_files import STDOUT
    from studio.errors import StudioError

    if args.json and args.output == STDOUT:
        raise StudioError("--json prints to stdout: write the page to a file (-o lot.html)")
    paths, notes = lot_recordings(args.input)
    for note in notes:
        print(note, file=sys.stderr)
    report = lot_report(paths, notes, evaluation_options(args), LotRun(jobs=args.jobs, dask_scheduler=args.dask),
                        args.title)
    _write(args.output, report.page)
    if args.json:
        print(json.dumps(clean_json(report.lot.to_json())))
    if args.output != STDOUT:
        units = len(report.lot.rows)
        print(f"wrote {args.output} ({report.evaluated} of {units} units evaluated)",
              file=sys.stderr if args.json else sys.stdout)
    return 0


def run_single(args: argparse.Namespace) -> int:
    """One session's page: its evaluation, where it came from, and the calibration it was recorded with."""
    from studio.analysis.report_page import session_report
    from studio.output_files import STDOUT

    page = session_report(evaluation_options(args, args.input[0]), args.title, plots=not args.no_plots,
                          on_warning=lambda text: print(f"studio report: warning: {text}", file=sys.stderr))
    _write(args.output, page)
    if args.output != STDOUT:
        print(f"wrote {args.output}")
    return 0
