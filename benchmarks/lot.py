"""Lot evaluation throughput: recordings per second in process, in a process pool and on a Dask LocalCluster.

    python benchmarks/lot.py [--recordings 40] [--seconds 60] [--rate 200] [--repeat 1]

Writes N native recordings of still simulated boards (each its own gyro noise density and seed) to a
temporary folder, then evaluates the lot (what `studio report FOLDER -o lot.html` runs) five ways and
prints recordings/s, each as the median of `--repeat` runs and as a ratio to the in-process run:
in process; a `ProcessPoolExecutor` of 1 and 2 workers (its start-up counted, as in the command); a
Dask `LocalCluster` of 1 and 2 single-threaded worker processes (started, and its workers warmed up on
two recordings, outside the timing: a production cluster stays up). Every run must give the same rows.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from studio.analysis.lot import LotRun, evaluate_in_pool, evaluate_lot, evaluate_unit, find_recordings  # noqa: E402
from studio.simulator import BoardParams, SensorModelParams, SimBoard  # noqa: E402
from studio.simulator.recorded import write_native_recording  # noqa: E402


def write_unit(path: str, seed: int, seconds: float, rate_hz: float) -> None:
    """One still board's native recording, its gyro density between 15 and 35 mdps/√Hz."""
    sensors = SensorModelParams(gyro_noise_mdps_rthz=15.0 + 20.0 * (seed % 10) / 9)
    board = SimBoard(BoardParams(profile="still", seed=seed, rate_hz=rate_hz, sensors=sensors))
    write_native_recording(path, board, seconds, chunk_readings=10, hello_host_s=1.0,
                           host_s=lambda t: 1.0 + t + 2e-3)


def timed(run, paths: list[str], repeat: int) -> tuple[float, list[dict]]:
    """Median recordings/s over `repeat` runs, and the rows of the last."""
    rates, rows = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        rows = run()
        rates.append(len(paths) / (time.perf_counter() - t0))
    bad = [r["error"] for r in rows if r["error"]]
    if bad:
        raise SystemExit(f"benchmark recordings failed to evaluate: {bad[0]}")
    return statistics.median(rates), rows


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recordings", type=int, default=40)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=200.0)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args(argv[1:])
    from distributed import LocalCluster

    with tempfile.TemporaryDirectory(prefix="lot-bench-") as folder:
        t0 = time.perf_counter()
        names = [os.path.join(folder, f"unit-{i:04d}.sfr") for i in range(args.recordings)]
        with ProcessPoolExecutor() as pool:
            list(pool.map(write_unit, names, range(len(names)), [args.seconds] * len(names),
                          [args.rate] * len(names)))
        paths, _ = find_recordings([folder])
        print(f"{len(paths)} recordings of {args.seconds:g} s at {args.rate:g} Hz (still sim boards), written in "
              f"{time.perf_counter() - t0:.1f} s; {os.cpu_count()} cores; median of {args.repeat}")
        evaluate_unit(paths[0], {})  # warm-up: the first evaluation imports the analysis modules
        results: list[tuple[str, float]] = []
        reference = None
        plans = [("in process (--jobs 1)", lambda: evaluate_lot(paths, {}, LotRun(jobs=1))),
                 ("process pool, 1 worker", lambda: evaluate_in_pool(paths, {}, 1)),
                 ("process pool, 2 workers (--jobs 2)", lambda: evaluate_in_pool(paths, {}, 2))]
        for label, run in plans:
            rate, rows = timed(run, paths, args.repeat)
            reference = reference or rows
            assert rows == reference, label
            results.append((label, rate))
        for workers in (1, 2):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                dask = LotRun(dask_scheduler=cluster.scheduler_address)
                evaluate_lot(paths[:2], {}, dask)  # warm-up: the workers import numpy and the studio once
                rate, rows = timed(lambda: evaluate_lot(paths, {}, dask), paths, args.repeat)
            assert rows == reference, f"dask {workers}"
            results.append((f"Dask LocalCluster, {workers} worker{'s' if workers > 1 else ''} (--dask)", rate))
    base = results[0][1]
    print("| how | recordings/s | × in process |")
    print("|---|---|---|")
    for label, rate in results:
        print(f"| {label} | {rate:.2f} | {rate / base:.2f} × |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
