"""`studio fuse`: offline orientation fusion of a studio CSV or a recording, one output row per input row."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

NAME = "fuse"
HELP = "offline fusion: run one algorithm over a CSV or recording and write orientation CSV"
OUTPUTS = ("output",)

ORIENTATION_COLUMNS = ("t_s", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "compass_deg")
OFFSET_COLUMNS = ("gyro_offset_x_dps", "gyro_offset_y_dps", "gyro_offset_z_dps")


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
    parser.add_argument("--mag-status", action="store_true",
                        help="add the column mag_disturbed (kalman9): 1 while a magnetic disturbance holds the "
                             "heading on the gyro, 0 while the magnetometer corrects it")


def samples_to_arrays(samples, nominal_dt_s: float = 0.01):
    """`fusion_arrays` of a list of samples."""
    from studio.sources import SampleArrays

    return fusion_arrays(SampleArrays.from_samples(samples), nominal_dt_s)


def fusion_arrays(arrays, nominal_dt_s: float = 0.01):
    """(t_as_given, t_for_fusion, accel, gyro, mag, pressure, temperature) arrays from `SampleArrays`.

    Missing readings are NaN rows; a present but non-finite vector becomes an all-inf row so the
    estimator drops and counts it rather than taking it for "no reading". A sample without time gets
    the previous time plus `nominal_dt_s`, as the live clock does.
    """
    present = arrays.present
    t_in = arrays.t_s.copy()
    t_in[~present["t_s"]] = np.nan
    t = _fusion_times(t_in, present["t_s"], nominal_dt_s)
    vecs = []
    for name in ("accel_g", "gyro_dps", "mag_ut"):
        v = getattr(arrays, name).copy()
        ok = present[name]
        v[~ok] = np.nan
        v[ok & ~np.isfinite(v).all(axis=1)] = np.inf
        vecs.append(v)
    pres = arrays.pressure_pa.copy()
    ok = present["pressure_pa"]
    pres[~ok] = np.nan
    pres[ok & ~np.isfinite(pres)] = np.inf
    temp = arrays.temperature_c.copy()
    temp[~present["temperature_c"]] = np.nan
    return (t_in, t, *vecs, pres, temp)


def _fusion_times(t_in: np.ndarray, has_t: np.ndarray, nominal_dt_s: float) -> np.ndarray:
    """Given times, and for rows without one the last finite time plus `nominal_dt_s` (0 at the start)."""
    t = t_in.copy()
    missing = np.flatnonzero(~has_t)
    if not len(missing):
        return t
    # the previous time is the last finite row before, given or itself made up: step by step, since
    # repeated additions round differently from a multiplication
    idx = np.arange(len(t))
    last_given = np.maximum.accumulate(np.where(has_t & np.isfinite(t_in), idx, -1)).tolist()
    given = t_in.tolist()
    made_i, made_t = -1, 0.0
    for i in missing.tolist():
        j = last_given[i]
        if made_i > j:
            cur = made_t + nominal_dt_s
        elif j >= 0:
            cur = given[j] + nominal_dt_s
        else:
            cur = 0.0
        t[i] = cur
        if math.isfinite(cur):
            made_i, made_t = i, cur
    return t


def result_table(t_in, res, est, mag_status: bool = False) -> tuple[tuple[str, ...], np.ndarray]:
    """Header and (N, k) float table of the fuse output (NaN = empty cell); `mag_status` adds the
    estimator's status columns (`mag_disturbed`: 1 while the heading coasts on the gyro), after the rest."""
    header = list(ORIENTATION_COLUMNS)
    cols = [t_in[:, None], res.quat_wxyz, res.angles_deg]
    if res.gyro_offset_dps is not None:
        header += OFFSET_COLUMNS
        cols.append(res.gyro_offset_dps)
    names = tuple(getattr(est, "extra_columns", ()))
    if mag_status:
        names += tuple(c for c in getattr(est, "status_columns", ()) if c in res.columns)
    for name in names:
        header.append(name)
        cols.append(res.columns[name][:, None])
    return tuple(header), np.hstack(cols)


def run(args) -> int:
    from studio.cli import fail
    from studio.commands._output import STDOUT
    from studio.export.number_csv import write_table
    from studio.export.session import SENSORS_NEEDED
    from studio.fusion import canonical_algorithm, canonical_frame, make_estimator
    from studio.sources import READING_WORDS, SourceError, load_sample_arrays, readings_problem, word_list

    from studio.calibration.formats import load_calibration_file
    from studio.fusion.nxp_v7 import nxp_code

    nxp = nxp_code(args.algorithm)
    try:
        algorithm = nxp or canonical_algorithm(args.algorithm)
        frame = canonical_frame(args.frame)
        calibration = load_calibration_file(args.calibration).calibration if args.calibration else None
    except ValueError as e:
        return fail(str(e))
    if not nxp and (args.oversample is not None or args.magcal_out):
        return fail("--oversample and --magcal-out are for NXP's algorithms (Q3 ... Q9)")
    if args.oversample is not None and args.oversample < 1:
        return fail(f"--oversample must be at least 1, not {args.oversample}")
    if args.magcal_out and calibration is not None:
        return fail("--magcal-out needs NXP's live calibration: leave out --calibration")
    try:
        arrays = load_sample_arrays(args.input)
    except (SourceError, OSError, ValueError) as e:
        return fail(f"cannot read {args.input}: {e}")
    except Exception as e:  # a decoder failure must still give one line, not a traceback
        return fail(f"cannot read {args.input}: {type(e).__name__}: {e}")
    if not len(arrays):
        return fail(f"{args.input}: no samples")
    # every row would come out empty: an input without what the algorithm reads is unusable, not a result
    needed = _nxp_sensors(nxp) if nxp else SENSORS_NEEDED[algorithm]
    problem = readings_problem(args.input, arrays, needed)
    if problem:
        return fail(f"{problem}; {algorithm} reads the {word_list([READING_WORDS[n] for n in needed], 'and')}")
    if arrays.present["t_s"].any():  # times that are all text drop every row; no time at all is the nominal clock
        problem = readings_problem(args.input, arrays, ("t_s",))
        if problem:
            return fail(problem)
    t_in, t, acc, gyr, mag, pres, temp = fusion_arrays(arrays)
    est = None
    if nxp:
        from studio.fusion.nxp_v7.table import nxp_fuse_table

        header, table, ev_header, events = nxp_fuse_table(nxp, t_in, acc, gyr, mag, frame, calibration,
                                                          args.oversample)
        if args.magcal_out:
            problem = _write_file(args.magcal_out, ev_header, events)
            if problem:
                return fail(problem)
    else:
        if calibration is not None:
            mag = calibration.apply_array(mag)
        est = make_estimator(algorithm, frame)
        res = est.update_batch(t, acc, gyr, mag, pres, temp)
        header, table = result_table(t_in, res, est, mag_status=args.mag_status)
    if args.output and args.output != STDOUT:
        problem = _write_file(args.output, header, table)
        if problem:
            return fail(problem)
    else:
        write_table(sys.stdout, header, table)
    if est is not None and est.skipped:
        print(f"studio fuse: {est.skipped} non-finite readings dropped {est.dropped}", file=sys.stderr)
    return 0


def _nxp_sensors(code: str) -> tuple[str, ...]:
    from studio.fusion.nxp_v7.table import SENSORS_READ

    return SENSORS_READ[code]


def _write_file(path: str, header, table) -> str | None:
    """Write a table to `path` (all or nothing); the error sentence, or None."""
    from studio.commands._output import OutputFile
    from studio.export.number_csv import write_table

    try:
        with OutputFile(path, binary=True) as f:
            write_table(f, header, table)
    except OSError as e:
        return f"cannot write {path}: {e}"
    return None
