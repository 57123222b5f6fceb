"""Fusion throughput: `studio fuse --algorithm kalman9` end to end and its batch core (compiled and Python), VQF and imufusion on the same samples, and the live cost.

Also: the compiled kernel's start-up (compiling it without a cache, loading it from the cache), VQF's
batch and `studio fuse --algorithm vqf` in the same process, and the cost of running every algorithm
live at 200 Hz (% of one core).

Usage: python benchmarks/fusion_throughput.py [--samples 200000] [--repeat 3] [--no-subprocess]
Input is a synthetic 200 Hz tumbling stream (accel, gyro, mag every sample) written as studio CSV.
`studio fuse` is timed CSV in, CSV out, in process (studio.cli.main, imports already done) and as a
subprocess (`python -m studio fuse`, interpreter start and imports included); figures are medians.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from studio.cli import main as studio_main  # noqa: E402
from studio.fusion import ALGORITHMS, make_estimator  # noqa: E402
from studio.samples import Sample  # noqa: E402
from studio.sources import write_csv_samples  # noqa: E402


def stream(n: int, rate_hz: float = 200.0, seed: int = 0):
    """A physically consistent tumbling stream (board → ENU truth integrated from the gyro rate)."""
    from studio.rotations import nxp_matrix_from_quat_np, quat_from_rotvec, quat_mul

    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    w = np.column_stack([40 * np.sin(0.5 * t), 30 * np.sin(0.31 * t + 1), 60 * np.sin(0.17 * t + 2)])
    q = np.empty((n, 4))
    cur = (1.0, 0.0, 0.0, 0.0)
    k = np.radians(1.0 / rate_hz)
    for i, (x, y, z) in enumerate(w.tolist()):
        cur = quat_mul(cur, quat_from_rotvec(x * k, y * k, z * k))
        q[i] = cur
    m = nxp_matrix_from_quat_np(q)
    acc = np.einsum("nij,j->ni", m, [0.0, 0.0, 1.0]) + rng.normal(0, .003, (n, 3))
    mag = np.einsum("nij,j->ni", m, [0.0, 20.0, -40.0]) + rng.normal(0, .3, (n, 3))
    gyr = w + [0.5, -0.3, 0.2] + rng.normal(0, .1, (n, 3))
    return t, acc, gyr, mag


def median_time(fn, repeat):
    return median_times(fn, repeat)[0]


def median_times(fn, repeat):
    """(wall, CPU) medians in seconds; CPU counts this process and its finished children (the machine is
    shared, so wall time alone overstates the cost when other work competes for the cores)."""
    walls, cpus = [], []
    for _ in range(repeat):
        r0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        c0 = time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(time.process_time() - c0 + (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime))
    return statistics.median(walls), statistics.median(cpus)


def jit_costs(n: int) -> None:
    """The compiled kernel's start-up: compiling it (a fresh cache directory, in a subprocess) and loading
    it from the on-disk cache (the first call in this process), on a 2 s input."""
    from studio.fusion.kalman import Kalman9

    code = ("import time, numpy as np; from studio.fusion.kalman import Kalman9; t = np.arange(400) / 200.0; "
            "a = np.tile([0, 0, 1.0], (400, 1)); m = np.tile([0, 20, -40.0], (400, 1)); "
            "c = time.process_time(); w = time.perf_counter(); "
            "Kalman9('NED', compiled=True).update_batch(t, a, np.zeros((400, 3)), m); "
            "print(time.perf_counter() - w, time.process_time() - c)")
    root = str(Path(__file__).resolve().parents[1])
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
        wall, cpu = map(float, subprocess.run([sys.executable, "-c", code], check=True, cwd=root, env=env,
                                              capture_output=True, text=True).stdout.split())
    print(f"compiled kernel, first call without a cache (numba compiles it): {wall:.1f} s ({cpu:.1f} s CPU)")
    t = np.arange(400) / 200.0
    c0, w0 = time.process_time(), time.perf_counter()
    Kalman9("NED", compiled=True).update_batch(t, np.tile([0, 0, 1.0], (400, 1)), np.zeros((400, 3)),
                                               np.tile([0, 20, -40.0], (400, 1)))
    print(f"compiled kernel, first call from the cache (this process): {time.perf_counter() - w0:.2f} s "
          f"({time.process_time() - c0:.2f} s CPU)")


def reference_batches(t, acc, gyr, mag, repeat) -> None:
    """VQF's own C++ batch and the studio's vqf estimator on the same arrays, for the same process's figures."""
    n = len(t)
    try:
        from vqf import VQF
    except ImportError:
        print("vqf not installed: no reference")
        return
    g, a, m = (np.ascontiguousarray(x) for x in (np.radians(gyr), acc * 9.80665, mag))
    el, cpu = median_times(lambda: VQF(1 / 200.0).updateBatch(g, a, m), repeat)
    print(f"vqf package updateBatch (C++ loop, arrays in memory):   {n / el:10,.0f} samples/s  (CPU time: {n / cpu:,.0f}/s)")
    el, cpu = median_times(lambda: make_estimator("vqf", "NED").update_batch(t, acc, gyr, mag), repeat)
    print(f"the studio's vqf update_batch (arrays in memory):        {n / el:10,.0f} samples/s  (CPU time: {n / cpu:,.0f}/s)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--broad", help="also time the batch core on this BROAD .mat trial")
    ap.add_argument("--no-subprocess", action="store_true", help="skip timing `python -m studio fuse`")
    args = ap.parse_args(argv)
    n = args.samples
    t, acc, gyr, mag = stream(n)

    print(f"{n:,} samples at 200 Hz; medians of {args.repeat}; CPU time counts this process only, wall time "
          "also what other work on the machine takes")
    jit_costs(n)
    from studio.fusion.kalman import Kalman9

    for label, compiled in (("compiled kernel", True), ("Python close_block", False)):
        core, core_cpu = median_times(lambda: Kalman9("NED", compiled=compiled).update_batch(t, acc, gyr, mag),
                                      args.repeat)
        print(f"kalman9 update_batch ({label}, arrays in memory): {n / core:10,.0f} samples/s"
              f"  (CPU time: {n / core_cpu:,.0f}/s)")
    reference_batches(t, acc, gyr, mag, args.repeat)
    if args.broad:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from broad import load_trial

        tr = load_trial(Path(args.broad))
        tb = np.arange(len(tr["acc"])) / tr["fs"]
        a_b, g_b, m_b = tr["acc"] / 9.80665, np.degrees(tr["gyr"]), tr["mag"]
        el = median_time(lambda: make_estimator("kalman9", "NED").update_batch(tb, a_b, g_b, m_b), args.repeat)
        print(f"kalman9 update_batch on {Path(args.broad).name} ({tr['fs']:.0f} Hz): {len(tb) / el:10,.0f} samples/s")

    with tempfile.TemporaryDirectory() as d:
        src = os.path.join(d, "in.csv")
        with open(src, "w", newline="") as f:
            write_csv_samples((Sample(t_s=float(t[i]), accel_g=tuple(acc[i]), gyro_dps=tuple(gyr[i]),
                                      mag_ut=tuple(mag[i])) for i in range(n)), f)
        out = os.path.join(d, "out.csv")
        argv = ["fuse", src, "--algorithm", "kalman9", "-o", out]

        def fuse(algorithm):
            """`studio fuse` once (the output is removed first: the command never overwrites a file)."""
            Path(out).unlink(missing_ok=True)
            if studio_main(["fuse", src, "--algorithm", algorithm, "-o", out]) != 0:
                raise SystemExit(f"studio fuse --algorithm {algorithm} failed")

        e2e, e2e_cpu = median_times(lambda: fuse("kalman9"), args.repeat)
        print(f"studio fuse --algorithm kalman9, CSV in/out, in process: {n / e2e:10,.0f} samples/s"
              f"  (CPU time: {n / e2e_cpu:,.0f}/s)")
        vqf_e2e, vqf_cpu = median_times(lambda: fuse("vqf"), args.repeat)
        print(f"studio fuse --algorithm vqf, the same:                  {n / vqf_e2e:10,.0f} samples/s"
              f"  (CPU time: {n / vqf_cpu:,.0f}/s; kalman9 / vqf: {vqf_cpu / e2e_cpu:.2f}x in CPU time)")
        if not args.no_subprocess:
            root = str(Path(__file__).resolve().parents[1])
            env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
            def command():
                Path(out).unlink(missing_ok=True)
                subprocess.run([sys.executable, "-m", "studio", *argv], check=True, cwd=root, env=env)

            sub, sub_cpu = median_times(command, args.repeat)
            print(f"  the same as a subprocess (start-up and imports in): {n / sub:10,.0f} samples/s"
                  f"  (CPU time: {n / sub_cpu:,.0f}/s)")
        from studio.fusion.table import fusion_arrays, result_table
        from studio.export.number_csv import write_table
        from studio.sources import load_sample_arrays, load_samples

        arrays = load_sample_arrays(src)
        inputs = fusion_arrays(arrays)
        est = make_estimator("kalman9", "NED")
        header, table = result_table(inputs[0], est.update_batch(*inputs[1:]), est)

        def write():
            with open(out, "wb") as f:
                write_table(f, header, table)

        for label, fn in (("load_sample_arrays (columnar reader)", lambda: load_sample_arrays(src)),
                          ("fusion_arrays", lambda: fusion_arrays(arrays)),
                          ("update_batch", lambda: make_estimator("kalman9", "NED").update_batch(*inputs[1:])),
                          ("write_table (CSV out)", write)):
            el = median_time(fn, args.repeat)
            print(f"  of which {label + ':':<38} {el:6.3f} s = {n / el:10,.0f} samples/s")
        ld = median_time(lambda: load_samples(src), 1)
        print(f"  (per-row reader load_samples, for comparison:      {n / ld:10,.0f} samples/s)")

    try:
        import imufusion

        def imu_loop():
            ahrs = imufusion.Ahrs()
            ahrs.set_sample_period(1 / 200.0)
            for i in range(n):
                ahrs.update(gyr[i], acc[i], mag[i])
                ahrs.get_quaternion()

        imu, imu_cpu = median_times(imu_loop, args.repeat)
        print(f"imufusion Ahrs Python loop (same samples):             {n / imu:10,.0f} samples/s"
              f"  (CPU time: {n / imu_cpu:,.0f}/s)")
        print(f"studio fuse end to end / imufusion Python loop:        {imu / e2e:10.2f} x"
              f"  (CPU time: {imu_cpu / e2e_cpu:.2f} x)")
    except ImportError:
        print("imufusion not installed: no reference")

    # live cost: every algorithm's update() per sample, as the pipeline calls it
    m = min(n, 20_000)
    samples = [Sample(t_s=float(t[i]), accel_g=tuple(acc[i]), gyro_dps=tuple(gyr[i]), mag_ut=tuple(mag[i]),
                      pressure_pa=100000.0, temperature_c=20.0) for i in range(m)]
    total_us = 0.0
    print(f"\nlive update() cost per sample ({m} samples):")
    for name in ALGORITHMS:
        est = make_estimator(name, "NED")

        def loop():
            est.reset()
            for s in samples:
                est.update(s)

        us = median_time(loop, args.repeat) / m * 1e6
        total_us += us
        print(f"  {name:<10} {us:7.1f} µs")
    print(f"  all        {total_us:7.1f} µs per sample -> at 200 Hz: {total_us * 200 / 1e4:.1f} % of one core")
    return 0


if __name__ == "__main__":
    sys.exit(main())
