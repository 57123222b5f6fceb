"""`studio fuse`: offline orientation fusion of a studio CSV or a recording, one output row per input row."""

from __future__ import annotations

import argparse
import sys

NAME = "fuse"
HELP = "offline fusion: run one algorithm over a CSV or recording and write orientation CSV"
OUTPUTS = ("output",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from studio.fusion import ALGORITHMS, FRAMES, NXP_CODES, REFERENCE_ALGORITHMS

    parser.add_argument("input", metavar="INPUT", help="studio CSV, recording or raw byte file")
    parser.add_argument("--algorithm", "-a", required=True,
                        help=f"{', '.join(ALGORITHMS)} (or NXP {', '.join(NXP_CODES.values())}). "
                             f"{', '.join(REFERENCE_ALGORITHMS)} are reference algorithms run as their authors' "
                             "code: VQF by Laidig & Seel (the vqf package; vqf = 9-D, vqf6d without the "
                             "magnetometer) and x-io Fusion by Madgwick (imufusion; fusion = with the "
                             "magnetometer, fusion6d without); VQF runs at one fixed rate, the median "
                             "sample spacing (docs/fusion.md)")
    parser.add_argument("--frame", "-f", default="NED", help=f"{', '.join(FRAMES)} (default NED)")
    parser.add_argument("-o", "--output", metavar="OUT.csv", help="output CSV (default, or '-': stdout)")
    parser.add_argument("--mag-status", action="store_true",
                        help="add the column mag_disturbed (kalman9): 1 while a magnetic disturbance holds the "
                             "heading on the gyro, 0 while the magnetometer corrects it")


def run(args: argparse.Namespace) -> int:
    from studio.analysis.timing import time_order
    from studio.output_files import STDOUT, OutputFile
    from studio.errors import StudioError
    from studio.export.number_csv import write_table
    from studio.fusion.offline import FuseOptions, fuse_input

    fused = fuse_input(FuseOptions(args.input, args.algorithm, args.frame, args.mag_status))
    if args.output and args.output != STDOUT:
        try:
            with OutputFile(args.output, binary=True) as f:
                write_table(f, fused.header, fused.table)
        except OSError as e:
            raise StudioError(f"cannot write {args.output}: {e}") from e
    else:
        write_table(sys.stdout, fused.header, fused.table)
    warning = time_order(fused.table[:, fused.header.index("t_s")]).warning(args.input) \
        if "t_s" in fused.header else None
    if warning:
        print(f"studio fuse: warning: {warning}", file=sys.stderr)
    if fused.skipped:
        print(f"studio fuse: {fused.skipped} non-finite readings dropped {fused.dropped}", file=sys.stderr)
    return 0
