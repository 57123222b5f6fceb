"""`studio accelcal INPUT [--json]`: offline precision accelerometer calibration from a multi-pose recording.

INPUT is a studio CSV or a recording (through `studio.sources.load_samples`), accelerometer in g. The
static poses are found (free-form workflow), fitted to the 1 g sphere, and printed as DESIGN.md's
`studio accelcal --json` object, or as a readable summary. Exit 0 whenever the input was readable (even
when the fit is rejected), 2 with a one-line error when it is not.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from studio.commands._values import positive_number
from studio.calibration.accel import CONVENTION, AccelFitParams, calibrate_detection
from studio.calibration.gyro import GyroOffsetParams, estimate_gyro_offset
from studio.calibration.poses import PoseParams, detect_poses_in_samples

NAME = "accelcal"
HELP = "offline accelerometer calibration (static poses fitted to the 1 g sphere)"


def _flat_pose(text: str) -> int | None:
    if text.strip().lower() in ("none", "off", "no"):
        return None
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError("the flat pose index must be 0 or more")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="studio CSV or recording (accelerometer in g)")
    parser.add_argument("--json", action="store_true", help="print the machine-readable result")
    parser.add_argument("--model", choices=("auto", "4", "7", "10"), default="auto",
                        help="calibration model (default auto: by the number and spread of the poses)")
    parser.add_argument("--flat-pose", type=_flat_pose, default=0, metavar="N|none",
                        help="static pose used as the flat reference R0 (default 0, the first; none: no R0)")
    parser.add_argument("--still-mg", type=positive_number, default=PoseParams.accel_std_max_g * 1000,
                        help="largest accelerometer std (mg) over the window that counts as still (default %(default)g)")
    parser.add_argument("--min-pose-s", type=positive_number, default=PoseParams.min_pose_s,
                        help="shortest static pose kept, s (default %(default)g)")
    parser.add_argument("--max-residual-mg", type=positive_number, default=AccelFitParams.max_residual_mg,
                        help="largest accepted rms residual, mg (default %(default)g)")
    parser.add_argument("--rate-hz", type=positive_number, default=PoseParams.rate_hz,
                        help="sample rate assumed when the input has no time column (default %(default)g)")


def run(args: argparse.Namespace) -> int:
    from studio.sample_input import load_samples_needing

    samples = load_samples_needing(args.input, ("accel_g",))
    pose_params = PoseParams(
        accel_std_max_g=args.still_mg / 1000.0, min_pose_s=args.min_pose_s, rate_hz=args.rate_hz
    )
    fit_params = AccelFitParams(
        model=args.model if args.model == "auto" else int(args.model),
        flat_pose=args.flat_pose,
        max_residual_mg=args.max_residual_mg,
    )
    detection = detect_poses_in_samples(samples, pose_params)
    fit = calibrate_detection(detection, fit_params)
    if args.json:
        print(json.dumps(fit.to_json()))
        return 0
    _print_summary(args.input, samples, detection, fit, pose_params, args.flat_pose)
    return 0


def _fmt_vec(v, scale: float = 1.0, fmt: str = "{:+.3f}") -> str:
    return "[" + ", ".join(fmt.format(c * scale) for c in v) + "]"


def _print_summary(path, samples, detection, fit, pose_params, args_flat) -> None:
    out = sys.stdout
    cal = fit.calibration
    print(f"{path}: {detection.n_samples} samples at {detection.rate_hz:.1f} Hz, "
          f"{len(detection.poses)} static poses found", file=out)
    verdict = "ACCEPTED" if fit.accepted else "REJECTED"
    model = f"{fit.model}-element" if fit.model else "no fit"
    print(f"{verdict}: {model}, {fit.positions_used} poses used", file=out)
    if fit.residual_mg is not None:
        print(f"  residual:        {fit.residual_mg:.3f} mg rms (|calibrated pose| - 1 g)", file=out)
        loo = "–" if fit.residual_loo_mg is None else f"{fit.residual_loo_mg:.3f} mg rms"
        print(f"  leave-one-out:   {loo} (each pose under a fit of the others: the error on a new pose)", file=out)
        print(f"  offset V:        {_fmt_vec(cal.offset_g, 1000.0, '{:+.2f}')} mg", file=out)
        g = np.array(cal.gain_inv)
        for i, row in enumerate(g):
            label = "  gain_inv invW:   " if i == 0 else "                   "
            print(label + _fmt_vec(row, fmt="{:+.6f}"), file=out)
        if cal.flat_rotation is None:
            print("  flat rotation:   none", file=out)
        else:
            r = np.array(cal.flat_rotation)
            angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2))))
            print(f"  flat rotation R0: {angle:.3f} deg (pose {args_flat} reads exactly flat)", file=out)
        print(f"  convention:      {CONVENTION}", file=out)
        print("  poses (index, time, mean g, residual mg):", file=out)
        by_index = {p.index: p for p in detection.poses}
        for i, res in zip(fit.pose_indices, fit.pose_residuals_mg):
            p = by_index.get(i)
            where = f"{p.start_s:7.1f}-{p.end_s:7.1f} s" if p else ""
            mean = _fmt_vec(p.mean_g, fmt="{:+.4f}") if p else ""
            print(f"    {i:3d} {where} {mean} {res:+8.3f}", file=out)
    gyro = estimate_gyro_offset(samples, GyroOffsetParams(stillness=pose_params))
    if gyro.offset is not None:
        print(f"  gyro offset at rest: {_fmt_vec(gyro.offset.offset_dps, fmt='{:+.3f}')} deg/s "
              f"(over {gyro.offset.duration_s:.1f} s still)", file=out)
    if fit.reasons:
        print("  reasons:", file=out)
        for r in fit.reasons:
            print(f"    - {r}", file=out)
