"""`studio magcal INPUT [--model auto|4|7|10] [--json] [--motioncal-packet FILE|-]`: offline magnetic calibration.

INPUT is a studio CSV or a recording (through `studio.sources.load_samples`), magnetometer in µT. The
samples are fed in order to the same `MagCalibrator` the live studio uses (so the buffer, the model
choice and NXP's acceptance rules are the same), then the result is printed as DESIGN.md's
`studio magcal --json` object or as a readable summary.

When no fit was accepted, `accepted` is false, `reasons` says why, and the numbers are those of the last
finite trial fit, or NXP's power-on defaults (V = 0, invW = I, B = 50 µT, fit 100 %) when nothing could be
fitted. The MotionCal packet is written only for an accepted calibration. Exit 0 whenever the input was
readable, 2 with a one-line error when it was not.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from studio.calibration.export import motioncal_packet
from studio.calibration.magcal import MagCalibrator, MagCalParams
from studio.calibration.magnetic import CONVENTION, MODELS, MagCalibration
from studio.calibration.quality import quality_of

NAME = "magcal"
HELP = "offline magnetic calibration (hard and soft iron, NXP 4/7/10-element models)"
OUTPUTS = ("motioncal_packet",)

FIT_CALLS = 400
"""About how many refits an offline run does, whatever the file length (live runs refit every N samples)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="studio CSV or recording (magnetometer in µT)")
    parser.add_argument("--model", choices=("auto", "4", "7", "10"), default="auto",
                        help="calibration model (default auto: by point count, coverage and fit)")
    parser.add_argument("--json", action="store_true", help="print the machine-readable result")
    parser.add_argument("--motioncal-packet", metavar="FILE|-", default=None,
                        help="also write the 68-byte MotionCal/Adafruit calibration packet (- : hex on stdout)")


def calibrate_samples(samples, model: str = "auto", params: MagCalParams | None = None) -> MagCalibrator:
    """Runs the live calibrator over a list of `Sample`s; returns it after a final forced refit."""
    base = params or MagCalParams()
    if model != "auto":
        base = MagCalParams(**{**{f: getattr(base, f) for f in base.__dataclass_fields__}, "models": (int(model),)})
    cal = MagCalibrator(base)
    with_mag = [s for s in samples if s.mag_ut is not None]
    every = max(20, len(with_mag) // FIT_CALLS)
    for i, s in enumerate(with_mag):
        cal.add_sample(s)
        if i % every == every - 1:
            cal.step()
    cal.step(force=True)
    return cal


def result_json(cal: MagCalibrator, model: str = "auto") -> dict:
    """The `studio magcal --json` object for a calibrator's state."""
    accepted = cal.calibration is not None
    progress = cal.progress
    if accepted:
        c = cal.calibration
    else:
        trial = cal.last_trial
        if trial is not None:
            q = quality_of(trial.apply_array(cal.points()))
            c = MagCalibration(trial.model, trial.hard_iron_ut, trial.soft_iron_inv, trial.field_ut,
                               trial.fit_error_pct, q.gaps_pct, q.variance_pct, q.wobble_pct, None,
                               trial.points_used)
        else:
            c = MagCalibration(model=int(model) if model != "auto" else MODELS[0], gaps_pct=progress.gaps_pct,
                               variance_pct=progress.variance_pct, wobble_pct=progress.wobble_pct,
                               points_used=progress.points)
    return {
        "accepted": accepted,
        "model": c.model,
        "hard_iron_ut": [float(v) for v in c.hard_iron_ut],
        "soft_iron_inv": [[float(v) for v in row] for row in c.soft_iron_inv],
        "field_ut": float(c.field_ut),
        "fit_error_pct": float(c.fit_error_pct),
        "gaps_pct": float(c.gaps_pct),
        "variance_pct": float(c.variance_pct),
        "wobble_pct": float(c.wobble_pct),
        "points_used": int(c.points_used),
        "reasons": list(progress.reasons),
    }


def run(args: argparse.Namespace) -> int:
    from studio.cli import fail
    from studio.commands._output import OutputFile
    from studio.sources import load_samples_or_reason, readings_problem

    samples, reason = load_samples_or_reason(args.input)
    if samples is None:
        return fail(reason)
    problem = readings_problem(args.input, samples, ("mag_ut",))
    if problem:
        return fail(problem)
    n_mag = sum(1 for s in samples if s.mag_ut is not None)
    cal = calibrate_samples(samples, args.model)
    out = result_json(cal, args.model)
    if args.json:
        print(json.dumps(out))
    else:
        _print_summary(args.input, len(samples), n_mag, cal, out)
    if args.motioncal_packet is not None:
        if cal.calibration is None:
            print("studio: no MotionCal packet written: the fit was rejected", file=sys.stderr)
        else:
            packet = motioncal_packet(cal.calibration)
            if args.motioncal_packet == "-":
                print(packet.hex())
            else:
                try:
                    with OutputFile(args.motioncal_packet, binary=True) as f:
                        f.write(packet)
                except OSError as exc:
                    return fail(f"{args.motioncal_packet}: cannot write the packet ({exc.strerror or exc})")
    return 0


def _fmt(v, fmt: str = "{:+.3f}") -> str:
    return "[" + ", ".join(fmt.format(c) for c in v) + "]"


def _print_summary(path, n_samples: int, n_mag: int, cal: MagCalibrator, out: dict) -> None:
    st = cal.progress.buffer
    print(f"{path}: {n_samples} samples, {n_mag} with magnetometer readings; buffer kept {len(cal.points())} "
          f"points ({st.rejected_nonfinite} non-finite and {st.rejected_range} out-of-range readings refused)")
    verdict = "ACCEPTED" if out["accepted"] else "REJECTED"
    print(f"{verdict}: {out['model']}-element model, {out['points_used']} points used")
    print(f"  hard iron V:     {_fmt(out['hard_iron_ut'], '{:+.2f}')} µT")
    for i, row in enumerate(out["soft_iron_inv"]):
        print(("  soft iron invW:  " if i == 0 else "                   ") + _fmt(row, "{:+.5f}"))
    print(f"  field B:         {out['field_ut']:.2f} µT")
    c = cal.calibration
    if c is not None and c.inclination_deg is not None and math.isfinite(c.inclination_deg):
        print(f"  inclination:     {c.inclination_deg:.1f} deg")
    print(f"  fit error {out['fit_error_pct']:.2f} %, gaps {out['gaps_pct']:.1f} %, variance "
          f"{out['variance_pct']:.2f} %, wobble {out['wobble_pct']:.2f} %  (MotionCal sends below 5 / 15 / 4.5 / 4)")
    missing = cal.progress.region_counts.count(0)
    if missing:
        d = cal.progress.suggested_direction
        hint = f"; next, point the field along {_fmt(np.round(d, 2), '{:+.2f}')} (board axes)" if d else ""
        print(f"  coverage: {missing} of 100 regions empty{hint}")
    print(f"  convention:      {CONVENTION}")
    for r in out["reasons"]:
        print(f"  - {r}")
