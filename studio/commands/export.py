"""`studio export FILE --to csv|nxp-csv|rrd -o OUT`: convert a recording for the tools people already use."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "export"
HELP = "convert a recording (or raw byte file) to the studio CSV, the NXP Toolbox CSV or a rerun .rrd"
OUTPUTS = ("output",)
FORMATS = ("csv", "nxp-csv", "rrd")


def add_arguments(parser: argparse.ArgumentParser) -> None:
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
                        help="csv: add each algorithm's mag_disturbed column (kalman9; 1 while the heading coasts "
                             "on the gyro)")


def _algorithms(requested: list[str], usable: tuple[str, ...]) -> list[str]:
    from studio.fusion import canonical_algorithm

    out: list[str] = []
    for text in requested:
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            names = list(usable) if part.lower() == "all" else [canonical_algorithm(part)]
            out += [n for n in names if n not in out]
    return out


def run(args: argparse.Namespace) -> int:
    from studio.errors import StudioError
    from studio.export import ExportError, best_algorithm, load_calibration_file, load_session, usable_algorithms
    from studio.export.progress import terminal_progress
    from studio.fusion import canonical_frame

    out_path = args.output
    if out_path == "-" and args.to == "rrd":
        raise StudioError("--to rrd needs a file name (-o OUT.rrd)")
    if out_path != "-" and Path(out_path).resolve() == Path(args.input).resolve():
        raise StudioError(f"refusing to overwrite the input {args.input}")
    try:
        frame_req = canonical_frame(args.frame) if args.frame else None
        _algorithms(args.algorithm, ())  # validate names before the (long) decode
    except ValueError as e:
        raise StudioError(str(e))
    try:
        calibration = load_calibration_file(args.calibration) if args.calibration else None
    except ExportError as e:
        raise StudioError(str(e))
    dialect = None if args.dialect in (None, "auto") else args.dialect
    with terminal_progress(False if args.no_progress else None) as progress:
        try:
            session = load_session(args.input, calibration, dialect, progress)
        except ExportError as e:
            raise StudioError(str(e))
        except Exception as e:  # a decoder failure must still give one line, not a traceback
            raise StudioError(f"cannot read {args.input}: {type(e).__name__}: {e}")
        notes = []
        if session.header_error:
            notes.append(session.header_error)
        damage = session.damage_summary()
        if len(session) == 0:
            raise StudioError(f"{args.input}: no samples" + (f" ({damage})" if damage else ""))
        frame = frame_req or session.frame or "NED"
        usable = usable_algorithms(session)
        algorithms = _algorithms(args.algorithm, usable)
        if args.to == "rrd" and not args.algorithm:
            from studio.fusion import REFERENCE_ALGORITHMS

            # the studio's own pose algorithms; the reference ones (vqf, fusion, ...) when asked for
            algorithms = [a for a in usable if a != "altitude" and a not in REFERENCE_ALGORITHMS]
        if args.to == "nxp-csv":
            from studio.export.nxp_csv import TOOLBOX_ALGORITHMS

            if len(algorithms) > 1:
                raise StudioError("--to nxp-csv takes one --algorithm (the Toolbox logs one orientation)")
            algorithms = algorithms or [best_algorithm(session)]
            if algorithms[0] not in TOOLBOX_ALGORITHMS:
                raise StudioError(f"the NXP Toolbox has no algorithm for {algorithms[0]!r}; choose one of "
                                  f"{', '.join(TOOLBOX_ALGORITHMS)}")
        if not session.calibration.applied:
            notes.append("no calibration in the recording header (or --calibration): calibrated columns "
                         "are the raw values")
        elif session.calibration.magnetic is not None:
            notes.append(magnetic_note(session))
        try:
            rows = _write(args.to, session, out_path, algorithms, frame, progress, args.mag_status)
        except BrokenPipeError:
            raise  # the reader of stdout left (`| head`): main() ends quietly
        except OSError as e:
            raise StudioError(f"cannot write {out_path}: {e}")
    for note in notes:
        print(f"studio export: {note}", file=sys.stderr)
    if damage:
        print(f"studio export: {damage}", file=sys.stderr)
    if session.decode_errors:
        print(f"studio export: {session.decode_errors} decode errors in the byte stream (skipped)", file=sys.stderr)
    if out_path != "-":
        extra = f", algorithms {', '.join(algorithms)}" if algorithms else ""
        print(f"studio export: wrote {rows} samples to {out_path} ({args.to}, frame {frame}{extra})", file=sys.stderr)
    return 0


def magnetic_note(session) -> str:
    """Which magnetic calibration the export applied, when it was made, and whether it fits these readings."""
    from studio.calibration.check import check_calibration

    cal = session.calibration.magnetic
    source = "the recording header" if session.calibration.source == "header" else session.calibration.source
    made = f", made {cal.created_utc}" if cal.created_utc else ""
    check = check_calibration(cal, session.raw["mag_ut"], session.raw["accel_g"])
    verdict = ("it fits these readings" if check.fits else
               "it does NOT fit these readings: " + " ".join(check.reasons))
    return f"applied the {cal.model}-element magnetic calibration from {source}{made}; {verdict}"


def _write(fmt: str, session, out_path: str, algorithms: list[str], frame: str, progress,
           mag_status: bool = False) -> int:
    from studio.commands._output import OutputFile

    if fmt == "rrd":
        from studio.export.rerun_export import export_rrd

        return export_rrd(session, out_path, algorithms, frame, progress).samples
    if fmt == "csv":
        from studio.export.csv_export import export_csv

        def writer(s, f, algs, fr, progress):
            return export_csv(s, f, algs, fr, progress, mag_status)
    else:
        from studio.export.nxp_csv import export_nxp_csv

        def writer(s, f, algs, fr, progress):
            return export_nxp_csv(s, f, algs[0], fr, progress)
    if out_path == "-":
        return writer(session, sys.stdout, algorithms, frame, progress)
    with OutputFile(out_path) as f:
        return writer(session, f, algorithms, frame, progress)
