"""`studio export FILE --to csv|nxp-csv|rrd -o OUT`: convert a recording for the tools people already use.

The conversion is `studio.export.convert`'s; this parses the options and says what was written.
"""

from __future__ import annotations

import argparse
import sys

NAME = "export"
HELP = "convert a recording (or raw byte file) to the studio CSV, the NXP Toolbox CSV or a rerun .rrd"
OUTPUTS = ("output",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from studio.export.convert import FORMATS

    parser.add_argument("input", metavar="FILE", help="studio recording or raw byte file")
    parser.add_argument("--to", required=True, choices=FORMATS, help="output format")
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help="output file ('-' = stdout for CSV)")
    parser.add_argument("--algorithm", "-a", action="append", default=[], metavar="A",
                        help="fusion algorithm(s), repeatable or comma-separated; 'all' = every one the recording's "
                             "sensors allow. csv: none by default; nxp-csv: one (default: the best the sensors "
                             "allow); rrd: all the studio's own pose algorithms by default (the reference "
                             "algorithms vqf, vqf6d, fusion, fusion6d when named, or with 'all')")
    parser.add_argument("--frame", "-f", default=None,
                        help="NED, Android or Win8 (default: the board's own frame when it states one, else NED)")
    parser.add_argument("--calibration", metavar="FILE", default=None,
                        help="per-board calibration JSON (studio/calibration/store.py) to apply instead of the "
                             "recording header's")
    parser.add_argument("--dialect", default=None, choices=("auto", "native", "nxp", "motioncal", "hid"),
                        help="decode as this dialect (default: the recording header's, else auto-detect)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars even on a terminal")
    parser.add_argument("--mag-status", action="store_true",
                        help="csv: add each algorithm's mag_disturbed_since_s, mag_disturbed_reason and "
                             "mag_disturbed columns (kalman9, vqf, fusion: since when and why the heading coasts on "
                             "the gyro, and 1 while it does)")


def run(args: argparse.Namespace) -> int:
    from studio.export.convert import ExportOptions, export_recording
    from studio.export.progress import terminal_progress

    options = ExportOptions(args.input, args.to, args.output, tuple(args.algorithm), args.frame, args.calibration,
                            args.dialect, args.mag_status)
    with terminal_progress(False if args.no_progress else None) as progress:
        result = export_recording(options, progress)
    for note in result.notes:
        print(f"studio export: {note}", file=sys.stderr)
    if result.damage:
        print(f"studio export: {result.damage}", file=sys.stderr)
    if result.decode_errors:
        print(f"studio export: {result.decode_errors} decode errors in the byte stream (skipped)", file=sys.stderr)
    if args.output != "-":
        extra = f", algorithms {', '.join(result.algorithms)}" if result.algorithms else ""
        print(f"studio export: wrote {result.rows} samples to {args.output} ({args.to}, frame {result.frame}{extra})",
              file=sys.stderr)
    return 0
