"""NXP V7 algorithms' speed: start-up (numba import, loading the cached compiled kernels), steady throughput of each algorithm, `studio fuse` end to end, beside imufusion in the same process.

Usage: python benchmarks/nxp_v7.py [--samples 300000]
Input: BROAD trial 01 from ../shared/data/nxp_v7 repeated to --samples rows (285.7 Hz, N = 7). The first
figure is what one `studio fuse` process pays once: importing numba and loading the kernels numba
compiled and cached on disk (`cache=True`; the very first run after installing or changing the code
compiles them instead, measured with --cold). Throughput figures are best of three.
"""

from __future__ import annotations

import argparse
import gzip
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
    ap.add_argument("--cold", action="store_true", help="drop numba's on-disk cache first (measures the JIT)")
    args = ap.parse_args()
    if args.cold:
        for d in (Path(__file__).resolve().parents[1] / "studio" / "fusion" / "nxp_v7").glob("__pycache__"):
            for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
                f.unlink()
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
                                            "-o", str(out)]), repeat=2)
            print(f"studio fuse --algorithm {alg:8s} (CSV in and out, in process) {n / el:12,.0f} samples/s")
        import os
        import subprocess

        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        cmd = [sys.executable, "-m", "studio", "fuse", str(src), "--algorithm", "Q9", "--frame", "android",
               "-o", str(out)]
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
