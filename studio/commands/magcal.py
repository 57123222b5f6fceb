"""`studio magcal INPUT`: offline magnetic calibration, and checking, exporting and saving one.

    studio magcal INPUT [--model auto|4|7|10] [--json] [--motioncal-packet FILE|-]
                        [--export ardupilot|fusion|fusion-1.1|adafruit|json [-o FILE]] [--save KEY]
    studio magcal INPUT --check CAL.json [--json]

INPUT is a studio CSV or a recording (through `studio.sources.load_samples`), magnetometer in µT. The
samples are fed in order to the same `MagCalibrator` the live studio uses (so the buffer, the model
choice and NXP's acceptance rules are the same), then the result is printed as DESIGN.md's
`studio magcal --json` object or as a readable summary.

The result is judged by the page's ready rule too (the calibrator's `progress.ready`: gaps < 15 %, variance,
wobble and fit error under MotionCal's limits, a plausible B): `ready` and `ready_reasons` in the JSON, NOT
READY in the summary. A calibration that is accepted but not ready (the first seconds of a sweep) is
flagged wherever it goes: the export starts with NOT READY comment lines, `--save` and `--motioncal-packet`
warn on stderr.

When no fit was accepted, `accepted` is false, `reasons` says why, and the numbers are those of the last
finite trial fit, or NXP's power-on defaults (V = 0, invW = I, B = 50 µT, fit 100 %) when nothing could be
fitted (reasons worded for a file: `studio.calibration.offline`, which does the work).

- `--motioncal-packet` is written only for an accepted calibration.
- `--export FORMAT` writes the accepted calibration for the library that applies it
  (studio/calibration/formats.py), to `-o FILE` or, without it, to stdout (the summary then goes to
  stderr; `--json` or `--motioncal-packet -` would share stdout and are refused). Without an accepted
  calibration it writes nothing and exits 2 with one line.
- `--save KEY` appends an accepted calibration to board KEY's history in the store (studio/calibration/
  store.py, `$STUDIO_CAL_DIR` respected), as the page's Save does, and says where and how far V moved
  since the last one. Without an accepted calibration it saves nothing, warns on stderr, and exits 0.
- `--check CAL.json` runs no fit: it checks the calibration in CAL.json (a `studio magcal --json` result or a
  board's stored file) on INPUT's readings (studio/calibration/check.py) and prints the DESIGN.md check
  object (`--json`) or a summary; exit 0 whether or not it fits.

Exit 0 whenever the input was readable (except `--export` without an accepted fit), 2 with a one-line
error when INPUT or CAL.json was not, or an output could not be written.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from studio.calibration import formats
from studio.calibration.check import CANNOT_JUDGE, CalibrationCheck
from studio.calibration.export import motioncal_packet
from studio.calibration.magcal import MagCalibrator
from studio.calibration.magnetic import CONVENTION, MagCalibration
from studio.errors import StudioError

NAME = "magcal"
HELP = "offline magnetic calibration (hard and soft iron, NXP 4/7/10-element models); check, export, save"
OUTPUTS = ("motioncal_packet", "output")

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="studio CSV or recording (magnetometer in µT)")
    parser.add_argument("--model", choices=("auto", "4", "7", "10"), default="auto",
                        help="calibration model (default auto: by point count, coverage and fit)")
    parser.add_argument("--json", action="store_true", help="print the machine-readable result")
    parser.add_argument("--motioncal-packet", metavar="FILE|-", default=None,
                        help="also write the 68-byte MotionCal/Adafruit calibration packet (- : hex on stdout)")
    parser.add_argument("--export", choices=tuple(formats.FORMATS), default=None, metavar="FORMAT",
                        help="write the accepted calibration for ardupilot (.param), fusion (x-io Fusion 1.2+ C; fusion-1.1 for Fusion <= 1.1.2), "
                             "adafruit (Adafruit_Sensor_Calibration C) or json, to -o FILE or stdout")
    parser.add_argument("-o", "--output", metavar="FILE", default=None, help="where --export writes (default stdout)")
    parser.add_argument("--save", metavar="KEY", default=None,
                        help="append the accepted calibration to board KEY's history (the page's store, $STUDIO_CAL_DIR)")
    parser.add_argument("--check", metavar="CAL.json", default=None,
                        help="no fit: check the calibration in CAL.json (a --json result or a board's stored file) "
                             "on INPUT's readings")


def _combination_problem(args: argparse.Namespace) -> str | None:
    export_to_stdout = args.export is not None and args.output in (None, "-")
    if args.output is not None and args.export is None:
        return "-o/--output names where --export writes: give --export FORMAT too"
    if args.check is not None:
        extra = [flag for flag, on in (("--export", args.export is not None), ("--save", args.save is not None),
                                       ("--motioncal-packet", args.motioncal_packet is not None),
                                       ("--model", args.model != "auto")) if on]
        if extra:
            return (f"--check runs no fit, so it cannot be combined with {', '.join(extra)}; check and calibrate "
                    "in two runs")
    if export_to_stdout and args.json:
        return "--json and --export both print on stdout: write the export to a file with -o FILE"
    if export_to_stdout and args.motioncal_packet == "-":
        return "--motioncal-packet - and --export both print on stdout: write one of them to a file"
    if args.save is not None and not str(args.save).strip():
        return "--save needs a board key (e.g. the board's serial number)"
    return None


def run(args: argparse.Namespace) -> int:
    from studio.calibration.offline import calibrate_samples, file_calibration, load_calibration, result_json
    from studio.sample_input import load_samples_needing

    problem = _combination_problem(args)
    if problem:
        raise StudioError(problem)
    loaded = load_calibration(args.check) if args.check is not None else None
    samples = load_samples_needing(args.input, ("mag_ut",))
    if loaded is not None:
        return _run_check(args, samples, loaded)
    n_mag = sum(1 for s in samples if s.mag_ut is not None)
    cal = calibrate_samples(samples, args.model)
    accepted = file_calibration(cal, samples)
    out = result_json(cal, args.model, accepted)
    export_to_stdout = args.export is not None and args.output in (None, "-")
    if args.json:
        print(json.dumps(out))
    else:
        _print_summary(args.input, len(samples), n_mag, cal, out, file=sys.stderr if export_to_stdout else sys.stdout)
    if args.motioncal_packet is not None:
        _write_packet(args, accepted, out)
    if args.save is not None:
        _save(args, accepted, out, quiet_stdout=args.json or export_to_stdout)
    if args.export is not None:
        _export(args, accepted, out)
    return 0


def _write_packet(args: argparse.Namespace, accepted: MagCalibration | None, out: dict) -> None:
    from studio.output_files import OutputFile

    if accepted is None:
        print("studio: no MotionCal packet written: the fit was rejected", file=sys.stderr)
        return
    _warn_not_ready(out, "the MotionCal packet")
    packet = motioncal_packet(accepted)
    if args.motioncal_packet == "-":
        print(packet.hex())
        return
    try:
        with OutputFile(args.motioncal_packet, binary=True) as f:
            f.write(packet)
    except OSError as exc:
        raise StudioError(f"{args.motioncal_packet}: cannot write the packet ({exc.strerror or exc})") from exc


def _why_rejected(out: dict) -> str:
    """The calibrator's last reason (the verdict; earlier ones explain the model chosen), in brackets."""
    return f" ({out['reasons'][-1].rstrip('.')})" if out["reasons"] else ""


def _warn_not_ready(out: dict, what: str) -> None:
    """One stderr line when an accepted calibration does not meet the page's ready rule."""
    if out.get("ready_reasons"):
        print(f"studio: warning: {what} is NOT READY by the page's rule: {out['ready_reasons'][0]}", file=sys.stderr)


def _export(args: argparse.Namespace, accepted: MagCalibration | None, out: dict) -> None:
    from studio.output_files import write_text

    if accepted is None:
        raise StudioError(f"no {args.export} export written: no calibration was accepted{_why_rejected(out)}")
    try:
        text = formats.export_text(accepted, args.export, out["reasons"], out.get("ready_reasons"))
    except ValueError as exc:
        raise StudioError(f"no {args.export} export written: {exc}") from exc
    for note in formats.export_notes(accepted, args.export):
        print(f"studio: note: {note}", file=sys.stderr)
    _warn_not_ready(out, f"the {args.export} export")
    error = write_text(args.output, text)
    if error:
        raise StudioError(error)


def _save(args: argparse.Namespace, accepted: MagCalibration | None, out: dict, quiet_stdout: bool) -> None:
    from studio.calibration.offline import save_calibration

    key = str(args.save)
    if accepted is None:
        print(f"studio: warning: nothing saved for board {key}: no calibration was accepted{_why_rejected(out)}",
              file=sys.stderr)
        return
    _warn_not_ready(out, f"the calibration saved for board {key}")
    saved = save_calibration(key, accepted)
    where = sys.stderr if quiet_stdout else sys.stdout
    if saved.already:
        print(f"board {key}'s current calibration in {saved.path} is this one already (the same numbers): "
              f"nothing new recorded ({saved.count} calibration{'s' if saved.count != 1 else ''} in its history)",
              file=where)
        return
    print(f"saved the {accepted.model}-element calibration of board {key} to {saved.path} "
          f"({saved.count} calibration{'s' if saved.count != 1 else ''} in its history)", file=where)
    if saved.change is not None:
        print(("studio: warning: " if saved.change.warning else "") + saved.change.message, file=where)


def _run_check(args: argparse.Namespace, samples, loaded: formats.LoadedCalibration) -> int:
    from studio.calibration.offline import check_on_samples

    result, has_accel = check_on_samples(loaded.calibration, samples)
    if loaded.warning:
        print(f"studio: warning: {args.check}: {loaded.warning}; checking its numbers anyway", file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        _print_check(args.input, args.check, loaded, result, has_accel)
    return 0


def _print_check(path, cal_path, loaded: formats.LoadedCalibration, r: CalibrationCheck, has_accel: bool) -> None:
    c = loaded.calibration
    model = f"{c.model}-element calibration" if c.model else "uncalibrated default"
    only_coverage = not r.fits and all(x.startswith(CANNOT_JUDGE) for x in r.reasons)
    verdict = "FITS" if r.fits else "CANNOT JUDGE (too little coverage)" if only_coverage else "DOES NOT FIT"
    print(f"{path} against {cal_path} ({model}, B {c.field_ut:.2f} µT): {verdict}, {r.points_used} readings used")

    def num(v, fmt):
        return "n/a" if v is None else fmt.format(v)

    print(f"  field after calibration: {num(r.field_ut, '{:.2f} µT')} (calibration {num(r.cal_field_ut, '{:.2f} µT')}"
          f"), {num(r.field_error_pct, '{:.1f} %')} off")
    if r.heading_error_deg is not None:
        judged = "" if r.can_judge else ", not enough to judge"
        print(f"  heading error:           {r.heading_error_deg:.1f}° (95th percentile against a fresh fit of these "
              f"readings, good to ±{num(r.heading_uncertainty_deg, '{:.1f}')}°; gaps {num(r.gaps_pct, '{:.0f}')} %"
              f"{judged}; the limit is 2°)")
    else:
        print(f"  heading error:           not estimated ({(r.heading_note or 'no heading could be computed').rstrip('.')})")
    print(f"  residual fit error:      {num(r.residual_fit_error_pct, '{:.2f} %')} (the calibration's own fit "
          f"error {c.fit_error_pct:.2f} %)")
    if r.inclination_deg is not None and r.cal_inclination_deg is not None:
        print(f"  inclination:             {r.inclination_deg:.1f}° (calibration {r.cal_inclination_deg:.1f}°)")
    else:
        why = ("no accelerometer readings" if not has_accel else
               "no accelerometer readings near rest" if r.inclination_deg is None else
               f"{r.inclination_deg:.1f}°; the calibration has no inclination to compare with")
        print(f"  inclination:             not compared ({why})")
    for reason in r.reasons:
        print(f"  - {reason}")


def _fmt(v, fmt: str = "{:+.3f}") -> str:
    return "[" + ", ".join(fmt.format(c) for c in v) + "]"


def _print_summary(path, n_samples: int, n_mag: int, cal: MagCalibrator, out: dict, file=None) -> None:
    """The readable result, on `file` (stdout, or stderr when stdout carries an export)."""
    lines = []
    st = cal.progress.buffer
    lines.append(f"{path}: {n_samples} samples, {n_mag} with magnetometer readings; buffer kept {len(cal.points())} "
                 f"points ({st.rejected_nonfinite} non-finite and {st.rejected_range} out-of-range readings refused)")
    verdict = "ACCEPTED" if out["accepted"] else "REJECTED"
    if out["accepted"] and not out.get("ready", True):
        verdict += ", NOT READY (the page's ready rule is not met; see below)"
    lines.append(f"{verdict}: {out['model']}-element model, {out['points_used']} points used")
    lines.append(f"  hard iron V:     {_fmt(out['hard_iron_ut'], '{:+.2f}')} µT")
    for i, row in enumerate(out["soft_iron_inv"]):
        lines.append(("  soft iron invW:  " if i == 0 else "                   ") + _fmt(row, "{:+.5f}"))
    lines.append(f"  field B:         {out['field_ut']:.2f} µT")
    incl = out.get("inclination_deg")
    if out["accepted"] and incl is not None:
        lines.append(f"  inclination:     {incl:.1f} deg")
    lines.append(f"  fit error {out['fit_error_pct']:.2f} %, gaps {out['gaps_pct']:.1f} %, variance "
                 f"{out['variance_pct']:.2f} %, wobble {out['wobble_pct']:.2f} %  "
                 "(MotionCal sends below 5 / 15 / 4.5 / 4)")
    missing = cal.progress.region_counts.count(0)
    if missing:
        d = cal.progress.suggested_direction
        hint = f"; next, point the field along {_fmt(np.round(d, 2), '{:+.2f}')} (board axes)" if d else ""
        lines.append(f"  coverage: {missing} of 100 regions empty{hint}")
    lines.append(f"  convention:      {CONVENTION}")
    lines += [f"  - {r}" for r in out["reasons"]]
    if out["accepted"] and out.get("ready_reasons"):
        lines.append("  not ready:")
        lines += [f"  - {r}" for r in out["ready_reasons"]]
    print("\n".join(lines), file=file or sys.stdout)
