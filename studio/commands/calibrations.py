"""`studio calibrations [--board KEY] [--json]`: every board's saved magnetic calibrations and their drift.

Reads the calibration store (studio/calibration/store.py: `$STUDIO_CAL_DIR`, else
~/.config/sensor-fusion-studio/calibrations/), where the page's Save and `studio magcal --save KEY` append.
`--json` prints DESIGN.md's object:

    {"boards": [{"board": KEY, "calibrations": [{"saved_at", "model", "hard_iron_ut", "soft_iron_inv",
     "field_ut", "inclination_deg", "fit_error_pct", "gaps_pct", "variance_pct", "wobble_pct", "points_used",
     "created_utc"}, ...], "drift": {"hard_iron_ut_per_day", "max_step_ut"}}]}

Calibrations are oldest first, the one in use last; the drift figures are `history.drift`'s (null with fewer
than two calibrations, the rate also when they span under a minute). Without `--json`, a table per board.

- Without `--board`, every board file in the store is listed, sorted by key; an unreadable file is named on
  stderr and left out.
- With `--board KEY`, that board only, with an empty list when nothing is stored for it. An unreadable
  file is then a one-line error (exit 2).
- Exit 0 otherwise, also for an empty or missing store.
"""

from __future__ import annotations

import argparse
import json
import sys

from studio.calibration import history, store

NAME = "calibrations"
HELP = "the saved magnetic calibrations of each board, oldest first, with the drift of the hard iron"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--board", metavar="KEY", default=None, help="only this board (its key, as saved)")
    parser.add_argument("--json", action="store_true", help="print the machine-readable history")


def run(args: argparse.Namespace) -> int:
    from studio.errors import StudioError

    if args.board is not None:
        board, err = history.board_history(args.board)
        if err is not None:
            raise StudioError(err)
        boards = [board]
    else:
        boards, errors = history.all_boards()
        for err in errors:
            print(f"studio: warning: {err}; left out", file=sys.stderr)
    if args.json:
        print(json.dumps({"boards": [b.to_json() for b in boards]}))
    else:
        _print_table(boards)
    return 0


def _vec(v) -> str:
    return "[" + ", ".join(f"{c:+8.2f}" for c in v) + "]"


def _opt(v, fmt: str) -> str:
    return "-" if v is None else fmt.format(v)


def _print_table(boards: list[history.BoardHistory]) -> None:
    if not boards:
        print(f"no calibrations stored in {store.default_store_dir()}")
        return
    for n, b in enumerate(boards):
        if n:
            print()
        where = f" ({b.path})" if b.path is not None else ""
        print(f"board {b.board}{where}: {len(b.calibrations)} magnetic calibration"
              f"{'s' if len(b.calibrations) != 1 else ''}, oldest first")
        if not b.calibrations:
            continue
        print(f"  {'#':>3}  {'saved (UTC)':<20}  {'model':>5}  {'V (µT)':<30}  {'|ΔV| µT':>8}  {'B µT':>7}  "
              f"{'incl °':>6}  {'fit %':>6}  {'gaps %':>6}")
        prev = None
        for i, s in enumerate(b.calibrations, 1):
            c = s.calibration
            step = history.drift([prev, s]).max_step_ut if prev is not None else None
            print(f"  {i:>3}  {s.saved_at or '?':<20}  {c.model:>5}  {_vec(c.hard_iron_ut):<30}  "
                  f"{_opt(step, '{:8.2f}'):>8}  {c.field_ut:7.2f}  {_opt(c.inclination_deg, '{:6.1f}'):>6}  "
                  f"{c.fit_error_pct:6.2f}  {c.gaps_pct:6.1f}")
            prev = s
        d = b.drift
        rate = history.drift_text(d, len(b.calibrations))
        print(f"  drift: largest step between consecutive calibrations {_opt(d.max_step_ut, '{:.2f} µT')}; {rate}")
        change = history.previous_change(list(b.calibrations))
        if change is not None and change.warning:
            print(f"  warning: {change.message}")
