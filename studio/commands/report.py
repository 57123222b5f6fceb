"""`studio report RECORDING -o report.html`: the board evaluation of a session as one self-contained page.

The page has the noise figures of every sensor, the timing health, the datasheet checks (`--part`,
`--datasheet`, as for `studio noise`) and the plots as embedded PNGs (matplotlib; `--no-plots` gives the
tables alone). Exit 0 when the page was written, 2 with a one-line error otherwise.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from studio.commands.noise import add_evaluation_arguments, evaluate_input

NAME = "report"
HELP = "write a self-contained HTML evaluation report (noise, timing, datasheet checks, plots) of a session"
OUTPUTS = ("output",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="RECORDING", help="recording or studio CSV of the session")
    parser.add_argument("-o", "--output", required=True, metavar="report.html",
                        help="the page to write ('-' = stdout)")
    parser.add_argument("--title", default=None, help="page title (default: from the file name)")
    parser.add_argument("--no-plots", action="store_true", help="tables only (no matplotlib needed)")
    add_evaluation_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from studio.analysis.plots import PlotsUnavailable
    from studio.analysis.report import render_html
    from studio.cli import fail
    from studio.commands._output import STDOUT, write_text

    result = evaluate_input(args)
    if isinstance(result, str):
        return fail(result)
    ev, arrays, notes = result
    title = args.title or f"Board evaluation: {Path(args.input).name}"
    try:
        page = render_html(ev, arrays, title, plots=not args.no_plots, notes=tuple(notes))
    except PlotsUnavailable as exc:
        return fail(f"{exc}; or use --no-plots")
    error = write_text(args.output, page)
    if error:
        return fail(error)
    if args.output != STDOUT:
        print(f"wrote {args.output}")
    return 0
