"""BROAD accuracy benchmark: the studio's fusion algorithms next to VQF and x-io Fusion (imufusion), same trials.

The references run through the studio's own estimators `vqf`, `vqf6d`, `fusion` and `fusion6d`
(studio/fusion/reference.py, the libraries' code unchanged), at the trial's stated sampling rate.

Data: the BROAD benchmark (github.com/dlaidig/broad), CC-BY-4.0. D. Laidig, M. Caruso, A. Cereatti,
T. Seel, "BROAD: A Benchmark for Robust Inertial Orientation Estimation", Data 6(7):72, 2021.

Metric (BROAD's): q_err = q_est ⊗ q_opt⁻¹; total 2·acos|w|, heading 2·atan|z/w|, inclination
2·acos√(w²+z²); RMSE over the `movement` samples, NaN skipped; mean of the per-trial RMSEs. No
alignment is fitted, except for 6-D filters (and tilt), where one constant heading offset per trial
is removed. Scored in ENU: the studio's Android-frame quaternion is board → ENU (BROAD's IMU axes are
the board axes). `--frame NED` scores the NED output converted back with (w, y, x, −z) instead.

Usage: python benchmarks/broad.py --data ../shared/data/broad [--algorithms kalman9,kalman6,ecompass,tilt]
       [--no-reference] [--set accel_noise_g=0.05 ...] [--trials 01,24]
       python benchmarks/broad.py --data ../shared/data/broad --cv [--json]   (cross-validated tuning,
       leave one motion family out; see benchmarks/broad_cv.py)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.io

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from studio.fusion import (REFERENCE_ALGORITHMS, KalmanParams, ReferenceParams, canonical_algorithm,  # noqa: E402
                           make_estimator)
from studio.fusion.frames import enu_quat_from_frame_np  # noqa: E402
from studio.rotations import quat_conj_np, quat_mul_np  # noqa: E402

G = 9.80665
SIX_D = {"kalman6", "tilt", "vqf6d", "fusion6d", "imufusion6d"}
REFERENCES = ("vqf9d", "vqf6d", "imufusion9d", "imufusion6d")
"""The outside filters scored next to the studio's, by the names `run_reference` takes (aliases of the
studio's reference estimators vqf, vqf6d, fusion, fusion6d: `canonical_algorithm` maps them)."""


def load_trial(path: Path) -> dict:
    d = scipy.io.loadmat(path)
    fs = float(d["sampling_rate"].squeeze())
    return {
        "name": path.stem,
        "fs": fs,
        "acc": np.ascontiguousarray(d["imu_acc"], dtype=float),
        "gyr": np.ascontiguousarray(d["imu_gyr"], dtype=float),
        "mag": np.ascontiguousarray(d["imu_mag"], dtype=float),
        "quat": np.asarray(d["opt_quat"], dtype=float),
        "movement": np.asarray(d["movement"]).squeeze().astype(bool),
    }


def errors(q_est, q_opt, movement, remove_heading: bool):
    """(total, heading, inclination) RMSE in degrees."""
    e = quat_mul_np(q_est, quat_conj_np(q_opt))
    m = movement & np.isfinite(e).all(axis=1)
    e = e[m]
    if remove_heading and len(e):
        psi = 2 * np.arctan2(e[:, 3], e[:, 0])
        off = math.atan2(np.mean(np.sin(psi)), np.mean(np.cos(psi)))
        rz = np.array([[math.cos(-off / 2), 0, 0, math.sin(-off / 2)]])
        e = quat_mul_np(rz, e)
    w = np.abs(e[:, 0])
    total = 2 * np.arccos(np.clip(w, -1, 1))
    heading = 2 * np.arctan(np.abs(e[:, 3] / np.where(w == 0, 1e-12, e[:, 0])))
    incl = 2 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2), -1, 1))
    rmse = lambda x: float(np.degrees(np.sqrt(np.mean(x ** 2)))) if len(x) else float("nan")
    return rmse(total), rmse(heading), rmse(incl)


def run_studio(alg: str, tr: dict, frame: str, params: KalmanParams | None):
    """(board → ENU quaternions, seconds) of one studio estimator, the reference algorithms included.

    The reference algorithms (vqf, vqf6d, fusion, fusion6d) are the libraries' own code behind the
    studio's estimator interface (studio/fusion/reference.py; tests/test_reference_algorithms.py checks
    they equal vqf.VQF and imufusion.Ahrs run directly), given the trial's stated rate.
    """
    if canonical_algorithm(alg) in REFERENCE_ALGORITHMS:
        kw = {"params": ReferenceParams(sample_rate_hz=tr["fs"])}
    else:
        kw = {"params": params} if params is not None and alg.startswith("kalman") else {}
    est = make_estimator(alg, frame, **kw)
    n = len(tr["acc"])
    t = np.arange(n) / tr["fs"]
    t0 = time.perf_counter()
    res = est.update_batch(t, tr["acc"] / G, np.degrees(tr["gyr"]), tr["mag"])
    el = time.perf_counter() - t0
    return enu_quat_from_frame_np(frame, res.quat_wxyz), el


def run_reference(name: str, tr: dict):
    """(board → ENU quaternions, seconds) of a reference filter (a REFERENCES name or the studio's own
    name), through the studio's estimator for it: the library's code, at the trial's stated rate."""
    return run_studio(canonical_algorithm(name), tr, "Android", None)


def parse_sets(items):
    out = {}
    for it in items or []:
        k, v = it.split("=", 1)
        out[k] = float(v)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="../shared/data/broad")
    ap.add_argument("--algorithms", default="kalman9,kalman6,ecompass,tilt")
    ap.add_argument("--frame", default="Android", choices=("Android", "Win8", "NED"))
    ap.add_argument("--no-reference", action="store_true",
                    help="skip the reference algorithms (vqf, vqf6d, fusion, fusion6d)")
    ap.add_argument("--set", action="append", help="KalmanParams override, name=value (tuning)")
    ap.add_argument("--trials", default="", help="comma-separated trial number prefixes (default: all)")
    ap.add_argument("--per-trial", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cv", action="store_true", help="cross-validated tuning report (benchmarks/broad_cv.py)")
    args, rest = ap.parse_known_args(argv)
    if args.cv:  # the CV has its own options (grids, workers); hand it the shared ones and the rest
        from benchmarks import broad_cv

        shared = ["--data", args.data] + (["--json"] if args.json else []) + (
            ["--no-reference"] if args.no_reference else []) + (["--trials", args.trials] if args.trials else [])
        return broad_cv.main(shared + rest)
    if rest:
        ap.error(f"unrecognized arguments: {' '.join(rest)}")

    files = sorted(Path(args.data).glob("*.mat"))
    if args.trials:
        pre = tuple(args.trials.split(","))
        files = [f for f in files if f.name.startswith(pre)]
    params = replace(KalmanParams(), **parse_sets(args.set)) if args.set else None
    algs = [a for a in args.algorithms.split(",") if a]
    if not args.no_reference:
        algs += list(REFERENCES)
    res: dict[str, list] = {a: [] for a in algs}
    speed: dict[str, list] = {a: [0.0, 0] for a in algs}
    for f in files:
        tr = load_trial(f)
        for a in algs:
            if a in REFERENCES:
                q, el = run_reference(a, tr)
            else:
                q, el = run_studio(a, tr, args.frame, params)
            speed[a][0] += el
            speed[a][1] += len(q)
            res[a].append((tr["name"],) + errors(q, tr["quat"], tr["movement"], a in SIX_D))
    if args.json:
        print(json.dumps({a: {"per_trial": r, "mean": [float(np.mean([x[i] for x in r])) for i in (1, 2, 3)]}
                          for a, r in res.items()}))
        return 0
    print(f"BROAD, {len(files)} trials, frame {args.frame}; mean of per-trial RMSE (deg)")
    print(f"{'filter':<14}{'total':>8}{'heading':>9}{'incl':>8}{'samples/s':>12}")
    for a, r in res.items():
        m = [np.mean([x[i] for x in r]) for i in (1, 2, 3)]
        sp = speed[a][1] / speed[a][0] if speed[a][0] else float("nan")
        note = "  (heading offset removed)" if a in SIX_D else ""
        print(f"{a:<14}{m[0]:8.2f}{m[1]:9.2f}{m[2]:8.2f}{sp:12.0f}{note}")
    if args.per_trial:
        names = [x[0] for x in next(iter(res.values()))]
        print("\nper-trial total RMSE (deg)")
        print(f"{'trial':<46}" + "".join(f"{a:>12}" for a in algs))
        for i, nm in enumerate(names):
            print(f"{nm:<46}" + "".join(f"{res[a][i][1]:12.2f}" for a in algs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
