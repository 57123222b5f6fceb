"""`studio noise INPUT [--json] [--plot OUT.png|.html] [--part fxos8700,...] [--datasheet KEY=VALUE ...]`.

Noise and timing analysis of a still board: per axis of each sensor the mean, std, PSD noise density and
the Allan-deviation figures (IEEE Std 952), temperature drift when there is a temperature, the stream's
timing health, and pass/fail against datasheet figures (bundled NXP parts or the user's own). INPUT is a
studio CSV or a recording (through `studio.sources.load_samples`). `--json` prints DESIGN.md's
`studio noise --json` object. Exit 0 whenever the input was readable (failed checks included), 2 with a
one-line error when it was not or an argument is wrong. The work is `studio.analysis.evaluation`'s.
"""

from __future__ import annotations

import argparse
import json
import sys

from studio.analysis.datasheets import DEFAULT_TOLERANCE_PCT

NAME = "noise"
HELP = "noise (PSD density, Allan deviation) and timing health of a still board, against its datasheet"
OUTPUTS = ("plot",)


def add_evaluation_arguments(parser: argparse.ArgumentParser) -> None:
    """The options `studio noise` and `studio report` share (read back by `evaluation_options`)."""
    parser.add_argument("--part", action="append", default=[], metavar="P[,P...]",
                        help="compare with bundled datasheet figures: fxos8700, fxas21002, mpl3115")
    parser.add_argument("--datasheet", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help="your own limit for a figure, e.g. gyro.noise_density_mdps_rthz=25 (overrides --part)")
    parser.add_argument("--tolerance-pct", type=float, default=DEFAULT_TOLERANCE_PCT, metavar="PCT",
                        help="a figure passes up to this many %% above its limit (default 0: the limit is a "
                             "maximum); the page and the verdict lines state the tolerance used")
    parser.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="nominal sample rate (default: from the board timestamps)")
    parser.add_argument("--skip-s", type=float, default=0.0, metavar="S",
                        help="leave out the first S seconds (warm-up)")
    parser.add_argument("--span", default=None, metavar="S:E",
                        help="evaluate seconds S to E of board time from the first sample (default: the "
                             "longest span in which the board lay still)")


def evaluation_options(args: argparse.Namespace, input_path: str = ""):
    """The `add_evaluation_arguments` options of `args` as `EvaluationOptions` for `input_path`."""
    from studio.analysis.evaluation import EvaluationOptions

    return EvaluationOptions(input=input_path, parts=tuple(args.part), datasheet=tuple(args.datasheet),
                             tolerance_pct=args.tolerance_pct, rate_hz=args.rate, skip_s=args.skip_s,
                             span=args.span)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="studio CSV or recording of a board lying still")
    parser.add_argument("--json", action="store_true", help="print the machine-readable result")
    parser.add_argument("--curves", action="store_true",
                        help="with --json: add the Allan, PSD and period-histogram curves")
    parser.add_argument("--plot", metavar="OUT.png|OUT.html", default=None,
                        help="also draw the figures (needs matplotlib): one PNG sheet or the HTML report")
    add_evaluation_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from studio.analysis.evaluation import evaluated, noise_json
    from studio.analysis.noise_summary import summary_lines
    from studio.analysis.report_page import plot_bytes, plot_path_problem
    from studio.output_files import OutputFile
    from studio.errors import StudioError

    if args.plot and (problem := plot_path_problem(args.plot)):
        raise StudioError(problem)
    result = evaluated(evaluation_options(args, args.input))
    if result.time_warning:
        print(f"studio noise: warning: {result.time_warning}", file=sys.stderr)
    if args.json:
        print(json.dumps(noise_json(result, curves=args.curves)))
    else:
        print("\n".join(summary_lines(result.ev, result.notes)))
    if args.plot:
        try:
            data = plot_bytes(args.plot, args.input, result)
            with OutputFile(args.plot, binary=True) as f:
                f.write(data)
        except OSError as exc:
            raise StudioError(f"{args.plot}: {exc.strerror or exc}") from exc
        if not args.json:
            print(f"wrote {args.plot}", file=sys.stderr)
    return 0
