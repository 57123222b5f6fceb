"""kalman9 from the raw phone magnetometer with the studio's live magnetic calibration, beside VQF on Android's calibration (tyrex data).

Usage: python benchmarks/tyrex_livecal.py [--data ../shared/data/tyrex] [--cache /tmp/tyrex_cache]
       [--sequences NAME,...]

Per sequence of ../shared/data/tyrex/ (benchmarks/tyrex.py: its protocol and scores): `studio fuse`'s own
path (`studio.fusion.offline.fuse_input`, i.e. `studio fuse imu.csv --algorithm kalman9 --frame Android
--mag-calibration live`) on imu.csv's raw magnetometer (hard iron ≈ 420 µT), beside VQF 9D and kalman9
on the magnetometer minus Android's hard-iron estimate (the input VQF gets in the issue's table). The last
two columns score only the samples from the first live calibration in use on (the filter once
calibrated, without the warm-up on the raw field), for kalman9 live and VQF on the same samples; then
when that was (s from the start) and how far the hard iron in use at the end is from Android's (µT).
Means per area, then per area and subject.

--cv: leave-one-subject-out choice of the second re-lock's thresholds (`live_pass.SettledRelock`:
moved_ut × settled_ut on a grid, or none): each subject's clean and disturbed means are the held-out
figures of the setting picked on the other subject (lowest mean of its clean and disturbed means),
beside VQF 9D and kalman9 on Android's calibration from the same run.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks import tyrex  # noqa: E402
from studio.calibration.live_pass import SettledRelock, live_calibration_pass, page_pass  # noqa: E402
from studio.fusion import make_estimator  # noqa: E402
from studio.fusion.frames import enu_quat_from_frame_np  # noqa: E402
from studio.fusion.offline import FuseOptions, fuse_input  # noqa: E402
from studio.rotations import quat_mul_np  # noqa: E402

SUBJECTS = ("Guillaume", "Jakob")
GRID = {"none": None, **{f"moved {m:g} µT, settled {s:g} µT": SettledRelock(moved_ut=m, settled_ut=s)
                         for s in (1.0, 1.5, 2.0) for m in (3.0, 4.0, 5.0, 6.0, 8.0)}}
"""The --cv candidates for the second re-lock (None: no second re-lock)."""

COLUMNS = ("kalman9 live", "kalman9 Android", "vqf Android", "live, calibrated", "vqf, same samples", "first use s",
           "V off Android µT")


def error_from(q_est: np.ndarray, seq: dict, from_s: float) -> float:
    """tyrex.score's 9-D error (°) over the evaluation samples at or after from_s (sequence time)."""
    q_ref, ok, _ = tyrex.reference_at(seq)
    ok &= seq["t_s"] >= from_s
    if not ok.any():
        return math.nan
    turn = np.repeat(tyrex._about_up(-tyrex.DECLINATION_RAD), int(ok.sum()), axis=0)
    return float(tyrex.angle_deg(quat_mul_np(turn, q_est[ok]), q_ref[ok]).mean())


def run(folder: Path, name: str, cache: Path) -> dict:
    seq = tyrex.load_sequence(folder, name)
    live = fuse_input(FuseOptions(str(folder / name / "imu.csv"), "kalman9", "Android", mag_calibration="live"))
    h = live.header
    q_live = live.table[:, [h.index(c) for c in ("qw", "qx", "qy", "qz")]]  # Android frame = board → ENU
    start = live.live_calibration.first_in_use_s
    start = math.inf if start is None else start
    q_vqf = tyrex.run_vqf(seq, cache)["vqf9d"]
    cal = live.live_calibration.calibration
    android = seq["mag_raw_ut"][-1] - seq["mag_ut"][-1]  # Android's hard-iron estimate at the end
    off = math.dist(cal.hard_iron_ut, android) if cal is not None and cal.is_calibrated else math.nan
    return {"kalman9 live": tyrex.score(q_live, seq, False)["error"],
            "kalman9 Android": tyrex.evaluate("kalman9", seq)["error"],
            "vqf Android": tyrex.score(q_vqf, seq, False)["error"],
            "live, calibrated": error_from(q_live, seq, start), "vqf, same samples": error_from(q_vqf, seq, start),
            "first use s": start - seq["t_s"][0], "V off Android µT": off,
            "note": " ".join(live.notes), "area": seq["area"], "subject": seq["subject"]}


def cv_errors(folder: Path, name: str, cache: Path) -> dict:
    """One walk's kalman9 live error for every `GRID` candidate (the page's pass run once), and the references."""
    seq = tyrex.load_sequence(folder, name)
    t, acc, gyr, raw = seq["t_s"], seq["accel_g"], seq["gyro_dps"], seq["mag_raw_ut"]
    page = page_pass(t, acc, raw)
    out = {"subject": seq["subject"], "area": seq["area"],
           "vqf Android": tyrex.score(tyrex.run_vqf(seq, cache)["vqf9d"], seq, False)["error"],
           "kalman9 Android": tyrex.evaluate("kalman9", seq)["error"]}
    for key, settled in GRID.items():
        live = live_calibration_pass(t, acc, raw, gyro_dps=gyr, settled=settled, page=page)
        res = make_estimator("kalman9", "Android").update_batch(t, acc, gyr, live.mag_ut, relock_rows=live.relock_rows)
        out[key] = tyrex.score(enu_quat_from_frame_np("Android", res.quat_wxyz), seq, False)["error"]
    return out


def cross_validate(rows: list[dict]) -> list[str]:
    """Leave-one-subject-out over `GRID`: lines per held-out subject and area, then the held-out means."""
    def mean(subject, area, key):
        return statistics.mean(r[key] for r in rows if r["subject"] == subject and r["area"] == area)

    lines, held = [], {}
    for test in SUBJECTS:
        train = next(s for s in SUBJECTS if s != test)
        pick = min(GRID, key=lambda k: statistics.mean(mean(train, a, k) for a in ("clean", "disturbed")))
        lines.append(f"held out {test} (picked on {train}: {pick})")
        for area in ("clean", "disturbed"):
            live, vqf, k9 = mean(test, area, pick), mean(test, area, "vqf Android"), mean(test, area, "kalman9 Android")
            held[(test, area)] = (live, vqf, k9)
            lines.append(f"  {area:<10} kalman9 live {live:6.2f}   VQF 9D {vqf:6.2f}   kalman9 Android {k9:6.2f}   "
                         f"live / VQF {live / vqf:.2f}x")
    for area in ("clean", "disturbed"):
        live, vqf, k9 = (statistics.mean(held[(s, area)][i] for s in SUBJECTS) for i in range(3))
        lines.append(f"held-out mean {area:<10} kalman9 live {live:6.2f}   VQF 9D {vqf:6.2f}   kalman9 Android "
                     f"{k9:6.2f}   live / VQF {live / vqf:.2f}x")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(tyrex.DEFAULT_DATA))
    ap.add_argument("--cache", default="/tmp/tyrex_cache")
    ap.add_argument("--sequences", default="", help="comma-separated names (default: all)")
    ap.add_argument("--cv", action="store_true", help="leave-one-subject-out choice of the second re-lock")
    args = ap.parse_args(argv)
    cache = Path(args.cache)
    folder = tyrex.unpack(Path(args.data), cache)
    names = [s for s in args.sequences.split(",") if s] or tyrex.sequence_names(folder)
    if args.cv:
        rows = []
        for name in names:
            rows.append(cv_errors(folder, name, cache))
            print(f"{name:<34} " + " ".join(f"{rows[-1][k]:6.2f}" for k in GRID), flush=True)
        print("\n".join(cross_validate(rows)))
        return 0
    print(f"{'sequence':<34}" + "".join(f"{c:>18}" for c in COLUMNS) + "   (mean error, °)")
    rows = []
    for name in names:
        r = run(folder, name, cache)
        rows.append(r)
        print(f"{name:<34}" + "".join(f"{r[c]:18.2f}" for c in COLUMNS) + f"\n    {r['note']}", flush=True)
    for area in ("clean", "disturbed"):
        sel = [r for r in rows if r["area"] == area]
        if sel:
            print(mean_line(f"mean {area}", sel, calibrated=True))
        for subject in SUBJECTS:
            sub = [r for r in sel if r["subject"] == subject]
            if sub:
                print(mean_line(f"  {subject}", sub))
    return 0


def mean_line(label: str, rows: list[dict], calibrated: bool = False) -> str:
    """One line of `COLUMNS`' means over rows, with live / VQF (and, calibrated: the same once calibrated)."""
    m = {c: statistics.mean(r[c] for r in rows) for c in COLUMNS}
    line = (f"{label + f' ({len(rows)})':<34}" + "".join(f"{m[c]:18.2f}" for c in COLUMNS)
            + f"   live / VQF: {m['kalman9 live'] / m['vqf Android']:.2f}x")
    if calibrated:
        line += f", once calibrated: {m['live, calibrated'] / m['vqf, same samples']:.2f}x"
    return line


if __name__ == "__main__":
    sys.exit(main())
