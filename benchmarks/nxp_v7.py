"""NXP V7 algorithms' speed: start-up (numba import, loading the cached compiled kernels), steady throughput of each algorithm, `studio fuse` end to end, beside imufusion in the same process; the live per-sample cost.

Usage: python benchmarks/nxp_v7.py [--samples 300000] [--live-only] [--live-samples 6000]
Input: BROAD trial 01 from ../shared/data/nxp_v7 repeated to --samples rows (285.7 Hz, N = 7). The first
figure is what one `studio fuse` process pays once: importing numba and loading the kernels numba
compiled and cached on disk (`cache=True`; the very first run after installing or changing the code
compiles them instead, measured with --cold). Throughput figures are best of three.
The live figures (also alone, --live-only) are CPU time per sample (process time, best of three, steady
state after a warm-up run) of the live pipeline's calls on the same rows at 200 Hz (N = 5), live
calibration: NXP's six algorithms as six estimators each with its own data path and live calibration (the
live pipeline's way before they shared one), as one `NxpV7Set` (one data path and calibration for all
six, the live pipeline's way now), Q9 alone, and the whole estimator bank with and without NXP's six.
"""

from __future__ import annotations

import argparse
import atexit
import gzip
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "nxp_v7"
RATE_HZ = 2000.0 / 7.0


def _input(rows: int) -> np.ndarray:
    src = DATA / "inputs" / "broad_01.csv.gz"
    if not src.exists():  # a worktree sits one level deeper than the main checkout
        src = Path(__file__).resolve().parents[2] / "shared" / "data" / "nxp_v7" / "inputs" / "broad_01.csv.gz"
    with gzip.open(src, "rt") as f:
        a = np.loadtxt(f, delimiter=",", skiprows=1)
    a = np.tile(a, (rows // len(a) + 1, 1))[:rows]
    a[:, 0] = np.arange(rows) / RATE_HZ
    return a


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=300_000)
    ap.add_argument("--cold", action="store_true", help="start from an empty numba cache (measures the JIT)")
    ap.add_argument("--live-only", action="store_true", help="only the live per-sample figures")
    ap.add_argument("--live-samples", type=int, default=6000)
    args = ap.parse_args()
    if args.live_only:
        return _live(args.live_samples)
    if args.cold:  # an empty cache directory of its own (studio/fusion/compiled.py reads it at import)
        os.environ["NUMBA_CACHE_DIR"] = cold = tempfile.mkdtemp(prefix="nxp_v7_cold_")
        atexit.register(shutil.rmtree, cold, True)
    t0 = time.perf_counter()
    from studio.fusion.nxp_v7 import StoredCalibration, run_nxp_v7
    from studio.fusion.nxp_v7.f32 import HAS_NUMBA

    t_import = time.perf_counter() - t0
    a = _input(args.samples)
    small = a[:700]
    cal = StoredCalibration((0.0, 0.0, 0.0), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), 44.0)
    t0 = time.perf_counter()
    run_nxp_v7("Q9", RATE_HZ, small[:, 1:4], small[:, 4:7], small[:, 7:10], "Android", None)
    t_first = time.perf_counter() - t0
    print(f"numba {'on' if HAS_NUMBA else 'NOT installed (plain Python)'}; {args.samples:,} samples")
    print(f"start-up: import {t_import:.2f} s, first call ({'compile' if args.cold else 'cached kernels'}) "
          f"{t_first:.2f} s")
    n = len(a)
    for code in ("Q3", "Q3M", "Q3G", "Q6MA", "Q6AG", "Q9"):
        for mode, c in (("stored cal", cal), ("live cal", None)):
            el = _best(lambda: run_nxp_v7(code, RATE_HZ, a[:, 1:4], a[:, 4:7], a[:, 7:10], "Android", c))
            print(f"  {code:5s} {mode:10s} {n / el:12,.0f} samples/s")
    with tempfile.TemporaryDirectory() as tmp:
        from studio.cli import main as studio_main

        src, out = Path(tmp) / "in.csv", Path(tmp) / "out.csv"
        header = "t_s,accel_x_g,accel_y_g,accel_z_g,gyro_x_dps,gyro_y_dps,gyro_z_dps,mag_x_ut,mag_y_ut,mag_z_ut"
        np.savetxt(src, a, delimiter=",", header=header, comments="", fmt="%.10g")
        for alg in ("Q9", "kalman9"):
            el = _best(lambda: studio_main(["fuse", str(src), "--algorithm", alg, "--frame", "android",
                                            "-o", str(out), "--force"]), repeat=2)
            print(f"studio fuse --algorithm {alg:8s} (CSV in and out, in process) {n / el:12,.0f} samples/s")
        import subprocess

        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        cmd = [sys.executable, "-m", "studio", "fuse", str(src), "--algorithm", "Q9", "--frame", "android",
               "-o", str(out), "--force"]
        el = _best(lambda: subprocess.run(cmd, check=True, env=env), repeat=2)
        print(f"python -m studio fuse --algorithm Q9 (a command, start-up included) {n / el:12,.0f} samples/s")
    try:
        import imufusion
    except ImportError:
        print("imufusion not installed: no reference")
        return 0

    def imu():
        ahrs = imufusion.Ahrs()
        ahrs.set_sample_period(1.0 / RATE_HZ)
        for row in a:
            ahrs.update(row[4:7], row[1:4], row[7:10])
            ahrs.get_quaternion()

    el = _best(imu, repeat=1)
    print(f"reference: imufusion Ahrs, Python loop, same samples, same process {n / el:12,.0f} samples/s")
    return _live(args.live_samples)


def _live(rows: int) -> int:
    """The live pipeline's per-sample cost of NXP's six algorithms, shared data path or not (see the docstring)."""
    from studio.fusion.nxp_v7.stream import NxpV7Estimator, NxpV7Set
    from studio.pipeline.estimators import EstimatorBank
    from studio.samples import Sample

    a = _input(rows)
    a[:, 0] = np.arange(rows) / 200.0
    samples = [Sample(t_s=float(r[0]), accel_g=tuple(r[1:4].tolist()), gyro_dps=tuple(r[4:7].tolist()),
                      mag_ut=tuple(r[7:10].tolist())) for r in a]
    codes = ("Q3", "Q3M", "Q3G", "Q6MA", "Q6AG", "Q9")

    def six_own():
        estimators = [NxpV7Estimator(code, "NED") for code in codes]
        for s in samples:
            for e in estimators:
                e.update_live(s, s, None)

    def six_shared():
        nxp = NxpV7Set("NED", codes)
        for s in samples:
            nxp.update_live(s, s, None)

    def q9_alone():
        e = NxpV7Estimator("Q9", "NED")
        for s in samples:
            e.update_live(s, s, None)

    def bank(with_nxp: bool):
        def run():
            b = EstimatorBank("NED")
            if not with_nxp:
                b.nxp = NxpV7Set("NED", ())
            for s in samples:
                b.update(s, s, None, False, None)
        return run

    runs = {"six, each its own data path and calibration": six_own, "six, one shared NxpV7Set": six_shared,
            "Q9 alone": q9_alone, "whole bank (17 estimators)": bank(True), "bank without NXP's six": bank(False)}
    cost = {}
    for name, fn in runs.items():
        fn()  # warm-up: kernels loaded, caches filled
    for _ in range(3):  # interleaved, so that a burst of load elsewhere hits every figure alike
        for name, fn in runs.items():
            t = time.process_time()
            fn()
            cost[name] = min(cost.get(name, math.inf), (time.process_time() - t) / rows * 1e6)
    print(f"live, CPU µs per sample ({rows:,} samples at 200 Hz, NED, live calibration, best of 3):")
    for name, us in cost.items():
        print(f"  {name:46s} {us:8.1f}")
    own, shared, q9, full, rest = cost.values()
    print(f"  NXP's six shared cost {shared / own:.2f}x of six on their own, {shared / q9:.2f}x one engine (Q9); "
          f"the bank with them {full / rest:.2f}x without")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
