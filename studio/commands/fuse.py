"""`studio fuse`: offline orientation fusion of a studio CSV or a recording, one output row per input row."""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

NAME = "fuse"
HELP = "offline fusion: run one algorithm over a CSV or recording and write orientation CSV"

ORIENTATION_COLUMNS = ("t_s", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "compass_deg")
OFFSET_COLUMNS = ("gyro_offset_x_dps", "gyro_offset_y_dps", "gyro_offset_z_dps")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from studio.fusion import ALGORITHMS, FRAMES, NXP_CODES

    parser.add_argument("input", metavar="INPUT", help="studio CSV, recording or raw byte file")
    parser.add_argument("--algorithm", "-a", required=True,
                        help=f"{', '.join(ALGORITHMS)} (or NXP {', '.join(NXP_CODES.values())})")
    parser.add_argument("--frame", "-f", default="NED", help=f"{', '.join(FRAMES)} (default NED)")
    parser.add_argument("-o", "--output", metavar="OUT.csv", help="output CSV (default: stdout)")


def samples_to_arrays(samples, nominal_dt_s: float = 0.01):
    """(t_as_given, t_for_fusion, accel, gyro, mag, pressure, temperature) arrays from samples.

    Missing readings are NaN rows; a present but non-finite vector becomes an all-inf row so the
    estimator drops and counts it rather than taking it for "no reading". A sample without time gets
    the previous time plus `nominal_dt_s`, as the live clock does.
    """
    n = len(samples)
    t_in = np.full(n, np.nan)
    t = np.full(n, np.nan)
    vecs = {k: np.full((n, 3), np.nan) for k in ("accel_g", "gyro_dps", "mag_ut")}
    pres = np.full(n, np.nan)
    temp = np.full(n, np.nan)
    prev = None
    for i, s in enumerate(samples):
        if s.t_s is None:
            cur = 0.0 if prev is None else prev + nominal_dt_s
        else:
            cur = s.t_s
            t_in[i] = s.t_s
        t[i] = cur
        if math.isfinite(cur):
            prev = cur
        for k, arr in vecs.items():
            v = getattr(s, k)
            if v is not None:
                arr[i] = v if all(math.isfinite(c) for c in v) else (math.inf, math.inf, math.inf)
        if s.pressure_pa is not None:
            pres[i] = s.pressure_pa if math.isfinite(s.pressure_pa) else math.inf
        if s.temperature_c is not None:
            temp[i] = s.temperature_c
    return t_in, t, vecs["accel_g"], vecs["gyro_dps"], vecs["mag_ut"], pres, temp


def result_table(t_in, res, est) -> tuple[tuple[str, ...], np.ndarray]:
    """Header and (N, k) float table of the fuse output (NaN = empty cell)."""
    header = list(ORIENTATION_COLUMNS)
    cols = [t_in[:, None], res.quat_wxyz, res.angles_deg]
    if res.gyro_offset_dps is not None:
        header += OFFSET_COLUMNS
        cols.append(res.gyro_offset_dps)
    for name in getattr(est, "extra_columns", ()):
        header.append(name)
        cols.append(res.columns[name][:, None])
    return tuple(header), np.hstack(cols)


def write_table(out, header, table: np.ndarray) -> None:
    out.write(",".join(header) + "\n")
    table = table + 0.0  # -0.0 prints as 0
    fmt = ",".join(["%.10g"] * table.shape[1])
    chunk = 65536
    for start in range(0, len(table), chunk):
        rows = table[start:start + chunk].tolist()
        text = "\n".join(fmt % tuple(r) for r in rows)
        # NaN means "no value": an empty cell, as in the studio CSV format
        out.write(text.replace("nan", "").replace("inf", "") + "\n")


def run(args) -> int:
    from studio.cli import fail
    from studio.fusion import canonical_algorithm, canonical_frame, make_estimator
    from studio.sources import SourceError, load_samples

    try:
        algorithm = canonical_algorithm(args.algorithm)
        frame = canonical_frame(args.frame)
    except ValueError as e:
        return fail(str(e))
    try:
        samples = load_samples(args.input)
    except (SourceError, OSError, ValueError) as e:
        return fail(f"cannot read {args.input}: {e}")
    except Exception as e:  # a decoder failure must still give one line, not a traceback
        return fail(f"cannot read {args.input}: {type(e).__name__}: {e}")
    if not samples:
        return fail(f"{args.input}: no samples")
    est = make_estimator(algorithm, frame)
    t_in, t, acc, gyr, mag, pres, temp = samples_to_arrays(samples)
    res = est.update_batch(t, acc, gyr, mag, pres, temp)
    header, table = result_table(t_in, res, est)
    if args.output:
        try:
            with open(args.output, "w", newline="") as f:
                write_table(f, header, table)
        except OSError as e:
            return fail(f"cannot write {args.output}: {e}")
    else:
        write_table(sys.stdout, header, table)
    if est.skipped:
        print(f"studio fuse: {est.skipped} non-finite readings dropped {est.dropped}", file=sys.stderr)
    return 0
