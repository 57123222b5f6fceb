"""`studio export`'s work: one recording decoded, checked and written as the studio CSV, the NXP Toolbox CSV
or a rerun .rrd."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from studio.errors import StudioError
from studio.export.progress import SILENT, Progress

FORMATS = ("csv", "nxp-csv", "rrd")


@dataclass(frozen=True, slots=True)
class ExportOptions:
    """What to convert, to what and where."""

    input: str
    """Studio recording or raw byte file."""
    to: str
    """One of FORMATS."""
    output: str
    """The file to write ('-': stdout, for the CSVs)."""
    algorithms: tuple[str, ...] = ()
    """Fusion algorithms, each item one name, several comma-separated, or 'all' (every one the sensors allow).
    Default none: csv none, nxp-csv the best the sensors allow, rrd the studio's own pose algorithms."""
    frame: str | None = None
    """NED, Android or Win8 (default None: the board's own frame when it states one, else NED)."""
    calibration: str | None = None
    """Per-board calibration JSON to apply instead of the recording header's (default None)."""
    dialect: str | None = None
    """Decode as this dialect (default None or 'auto': the recording header's, else auto-detect)."""
    mag_status: bool = False
    """csv: add each algorithm's mag_disturbed column (default off)."""


@dataclass(frozen=True, slots=True)
class ExportResult:
    """What was written, and what the user should be told about the input."""

    rows: int
    """Samples written."""
    frame: str
    algorithms: tuple[str, ...]
    notes: tuple[str, ...]
    """About the header and the calibration applied."""
    damage: str
    """The recording's damage in one line, "" when it has none."""
    decode_errors: int
    """Decode errors in the byte stream (skipped)."""


def algorithm_names(requested: tuple[str, ...] | list[str], usable: tuple[str, ...]) -> list[str]:
    """The canonical names `requested` gives ('all' = `usable`), each once, in order; ValueError for an
    unknown one."""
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


def export_recording(options: ExportOptions, progress: Progress = SILENT) -> ExportResult:
    """Decodes `options.input` and writes it as `options.to`; `StudioError` for an unusable option or input
    (checked before the long decode where it can be) or an output that cannot be written."""
    from studio.export import ExportError, best_algorithm, load_calibration_file, load_session, usable_algorithms
    from studio.fusion import canonical_frame

    out_path = options.output
    if out_path == "-" and options.to == "rrd":
        raise StudioError("--to rrd needs a file name (-o OUT.rrd)")
    if out_path != "-" and Path(out_path).resolve() == Path(options.input).resolve():
        raise StudioError(f"refusing to overwrite the input {options.input}")
    try:
        frame_req = canonical_frame(options.frame) if options.frame else None
        algorithm_names(options.algorithms, ())  # validate names before the (long) decode
    except ValueError as e:
        raise StudioError(e) from e
    try:
        calibration = load_calibration_file(options.calibration) if options.calibration else None
    except ExportError as e:
        raise StudioError(e) from e
    dialect = None if options.dialect in (None, "auto") else options.dialect
    try:
        session = load_session(options.input, calibration, dialect, progress)
    except ExportError as e:
        raise StudioError(e) from e
    except Exception as e:  # a decoder failure must still give one line, not a traceback
        raise StudioError(f"cannot read {options.input}: {type(e).__name__}: {e}") from e
    notes = []
    if session.header_error:
        notes.append(session.header_error)
    damage = session.damage_summary()
    if len(session) == 0:
        raise StudioError(f"{options.input}: no samples" + (f" ({damage})" if damage else ""))
    frame = frame_req or session.frame or "NED"
    usable = usable_algorithms(session)
    algorithms = algorithm_names(options.algorithms, usable)
    if options.to == "rrd" and not options.algorithms:
        from studio.fusion import REFERENCE_ALGORITHMS

        # the studio's own pose algorithms; the reference ones (vqf, fusion, ...) when asked for
        algorithms = [a for a in usable if a != "altitude" and a not in REFERENCE_ALGORITHMS]
    if options.to == "nxp-csv":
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
        rows = _write(options.to, session, out_path, algorithms, frame, progress, options.mag_status)
    except BrokenPipeError:
        raise  # the reader of stdout left (`| head`): main() ends quietly
    except OSError as e:
        raise StudioError(f"cannot write {out_path}: {e}") from e
    return ExportResult(rows, frame, tuple(algorithms), tuple(notes), damage, session.decode_errors)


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
    from studio.output_files import OutputFile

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
