"""`studio fuse`: offline orientation fusion of a studio CSV or a recording, one output row per input row."""

from __future__ import annotations

import argparse
import sys

NAME = "fuse"
HELP = "offline fusion: run one algorithm over a CSV or recording and write orientation CSV"
OUTPUTS = ("output", "magcal_out")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from studio.fusion import ALGORITHMS, FRAMES, NXP_ALGORITHMS, REFERENCE_ALGORITHMS

    studio_own = [a for a in ALGORITHMS if a not in REFERENCE_ALGORITHMS]
    parser.add_argument("input", metavar="INPUT", help="studio CSV, recording or raw byte file")
    parser.add_argument("--algorithm", "-a", required=True,
                        help=f"NXP's algorithms as NXP V7.20's code computes them on the board: "
                             f"{', '.join(NXP_ALGORITHMS)} (or {', '.join(NXP_ALGORITHMS.values())}; N = "
                             "round(rate/40) samples per fusion step, NXP's stored calibration with "
                             "--calibration, else NXP's live magnetic calibration). The studio's own filters: "
                             f"{', '.join(studio_own)}. "
                             f"{', '.join(REFERENCE_ALGORITHMS)} are reference algorithms run as their authors' "
                             "code: VQF by Laidig & Seel (the vqf package; vqf = 9-D, vqf6d without the "
                             "magnetometer) and x-io Fusion by Madgwick (imufusion; fusion = with the "
                             "magnetometer, fusion6d without); VQF runs at one fixed rate, the median "
                             "sample spacing (docs/fusion.md)")
    parser.add_argument("--frame", "-f", default="NED", help=f"{', '.join(FRAMES)} (default NED)")
    parser.add_argument("-o", "--output", metavar="OUT.csv", help="output CSV (default, or '-': stdout)")
    parser.add_argument("--calibration", metavar="CAL.json",
                        help="magnetic calibration (a `studio magcal --json` result or a board's stored file): "
                             "NXP's stored calibration for the NXP algorithms (no live calibration), applied to "
                             "the magnetometer first for the others")
    parser.add_argument("--oversample", type=int, metavar="N",
                        help="NXP algorithms: samples per fusion step (default round(rate/40))")
    parser.add_argument("--magcal-out", metavar="EVENTS.csv",
                        help="NXP algorithms without --calibration: write each of NXP's live magnetic "
                             "calibration solver completions (t_s, model, V, invW, B, fit error, accepted)")
    parser.add_argument("--mag-calibration", choices=("live",),
                        help="live: calibrate the raw magnetometer in the same pass with the studio's own live "
                             "magnetic calibration, as the page does (fit as the readings come, accepted when the "
                             "page calls it ready; the fusion re-locks when it changes); the outcome goes to "
                             "standard error. Not for NXP's algorithms (their own live calibration) or with "
                             "--calibration")
    parser.add_argument("--mag-status", action="store_true",
                        help="add the columns mag_disturbed_since_s, mag_disturbed_reason and mag_disturbed "
                             "(kalman9, vqf, fusion): since when and why a magnetic disturbance holds the heading "
                             "on the gyro, and 1 while it does, 0 while the magnetometer corrects it")


def run(args: argparse.Namespace) -> int:
    from studio.analysis.timing import time_order
    from studio.export.number_csv import write_table
    from studio.fusion.offline import FuseOptions, fuse_input
    from studio.output_files import STDOUT

    fused = fuse_input(FuseOptions(args.input, args.algorithm, args.frame, args.mag_status, args.calibration,
                                   args.oversample, bool(args.magcal_out), args.mag_calibration))
    if args.magcal_out:
        _write_file(args.magcal_out, fused.magcal_header, fused.magcal_table)
    if args.output and args.output != STDOUT:
        _write_file(args.output, fused.header, fused.table, fused.texts)
    else:
        write_table(sys.stdout, fused.header, fused.table, fused.texts)
    warning = time_order(fused.table[:, fused.header.index("t_s")]).warning(args.input) \
        if "t_s" in fused.header else None
    if warning:
        print(f"studio fuse: warning: {warning}", file=sys.stderr)
    for note in fused.notes:
        print(f"studio fuse: {note}", file=sys.stderr)
    if fused.skipped:
        print(f"studio fuse: {fused.skipped} non-finite readings dropped {fused.dropped}", file=sys.stderr)
    return 0


def _write_file(path: str, header, table, texts=None) -> None:
    """Write a table to `path`, all or nothing; `StudioError` naming the file when it cannot be written."""
    from studio.errors import StudioError
    from studio.export.number_csv import write_table
    from studio.output_files import OutputFile

    try:
        with OutputFile(path, binary=True) as f:
            write_table(f, header, table, texts)
    except OSError as e:
        raise StudioError(f"cannot write {path}: {e}") from e
