"""Export throughput in samples/s: decode, studio CSV, NXP CSV, rrd; and the live rerun listener's cost per sample.

    python benchmarks/export.py [RECORDING] [--samples N] [--repeat R]

Without RECORDING, a native-dialect recording of N simulated samples (default 60 000, 10 min at
100 Hz) is made first. Each figure is the median of R runs (default 3). References in the same
process: `decode_file` (what `studio decode` runs) beside the export's decode, `studio fuse`'s kalman9
math beside the fused exports, and row-wise `rr.log` calls (~230 µs per sample in the probe) beside
the live listener.
"""

from __future__ import annotations

import argparse
import io
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


from studio.fusion.table import samples_to_arrays  # noqa: E402
from studio.device import decode_file  # noqa: E402
from studio.export import load_session, usable_algorithms  # noqa: E402
from studio.fusion import make_estimator  # noqa: E402
from studio.export.csv_export import export_csv  # noqa: E402
from studio.export.nxp_csv import export_nxp_csv  # noqa: E402
from studio.export.rerun_export import export_rrd  # noqa: E402
from studio.recording import RecordingWriter  # noqa: E402
from studio.samples import Orientation, Sample  # noqa: E402
from studio.transports.sim import SimTransport  # noqa: E402


def make_recording(path: Path, samples: int) -> None:
    url = "sim://?seed=1&speed=max&dialect=native"
    transport = SimTransport(url)
    writer = RecordingWriter(path, {"device": url, "dialect": "native"})
    t = 0.0
    while transport.readings_sent < samples:
        writer.write_data(t, transport.read(4096, 0.1))
        t += 0.01
    writer.close()
    transport.close()


def timed(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def live_cost_us(n: int, tmp: Path) -> tuple[float, float]:
    """(listener µs/sample, row-wise rr.log µs/sample) for the same samples, in this process."""
    import rerun as rr

    from studio.export.rerun_live import RerunLiveListener

    samples, orients = [], []
    for i in range(n):
        a = 0.001 * i
        samples.append(Sample(t_s=i * 0.01, seq=i, accel_g=(0.01, 0.02, 1.0), gyro_dps=(0.1, 0.2, 0.3),
                              mag_ut=(20.0, 1.0, -40.0), host_t_s=time.monotonic()))
        q = (math.cos(a), 0.0, 0.0, math.sin(a))
        orients.append({name: Orientation(i * 0.01, name, "NED", q, 1.0, 2.0, 3.0, 3.0)
                        for name in ("tilt", "ecompass", "kalman6", "kalman9")})
    listener = RerunLiveListener(tmp / "live.rrd", flush_s=0.5)
    t0 = time.perf_counter()
    for s, o in zip(samples, orients):
        listener.on_sample(s, o)
    listener.stop()
    live = (time.perf_counter() - t0) / n * 1e6

    rec = rr.RecordingStream("bench_rowwise")
    rec.save(str(tmp / "rowwise.rrd"))
    t0 = time.perf_counter()
    for s, o in zip(samples, orients):
        rec.set_time("board_time", duration=s.t_s)
        rec.set_time("host_time", duration=s.host_t_s)
        rec.log("imu/accel_g", rr.Scalars(s.accel_g))
        rec.log("imu/gyro_dps", rr.Scalars(s.gyro_dps))
        rec.log("imu/mag_ut", rr.Scalars(s.mag_ut))
        for name, ori in o.items():
            w, x, y, z = ori.quat_wxyz
            rec.log(f"world/{name}", rr.Transform3D(quaternion=rr.Quaternion(xyzw=[x, y, z, w])))
    rec.flush()
    rec.disconnect()
    rowwise = (time.perf_counter() - t0) / n * 1e6
    return live, rowwise


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", nargs="?", help="a studio recording (default: a simulated one)")
    ap.add_argument("--samples", type=int, default=60000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--live-samples", type=int, default=5000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        path = Path(args.recording) if args.recording else tmp / "bench.sfr"
        if not args.recording:
            t0 = time.perf_counter()
            make_recording(path, args.samples)
            print(f"made {path.name}: {os.path.getsize(path) / 1e6:.1f} MB in {time.perf_counter() - t0:.1f} s")
        dt, session = timed(lambda: load_session(path), args.repeat)
        n = len(session)
        print(f"{n} samples, {os.path.getsize(path) / 1e6:.1f} MB, dialect {session.dialect}; "
              f"median of {args.repeat} runs; samples/s counts the whole export of each kind")
        print(f"{'decode (load_session)':38s} {dt:7.2f} s  {n / dt:10.0f} samples/s")
        ref, _ = timed(lambda: decode_file(path), args.repeat)
        print(f"{'  reference: studio.device.decode_file':38s} {ref:7.2f} s  {n / ref:10.0f} samples/s")
        samples = [x for x in decode_file(path) if isinstance(x, Sample)]

        def fuse_ref():
            _, t, a, g, m, p, tc = samples_to_arrays(samples)
            return make_estimator("kalman9", "NED").update_batch(t, a, g, m, p, tc)

        ref_fuse, _ = timed(fuse_ref, args.repeat)
        print(f"{'  reference: studio fuse math, kalman9':38s} {ref_fuse:7.2f} s  {n / ref_fuse:10.0f} samples/s")
        usable = [a for a in usable_algorithms(session) if a != "altitude"]

        def csv_run(algs):
            session._fusion_inputs = None
            buf = io.StringIO()
            export_csv(session, buf, algs, "NED")
            return buf.tell()

        rows = [
            ("csv, no algorithm", lambda: csv_run(())),
            ("csv, --algorithm kalman9", lambda: csv_run(("kalman9",))),
            (f"csv, all {len(usable)} pose algorithms", lambda: csv_run(tuple(usable))),
            ("nxp-csv (kalman9)", lambda: export_nxp_csv(session, io.StringIO(), "kalman9", "NED")),
            ("rrd, --algorithm kalman9", lambda: export_rrd(session, tmp / "k9.rrd", ["kalman9"], "NED")),
            (f"rrd, all {len(usable)} pose algorithms (default)", lambda: export_rrd(session, tmp / "all.rrd",
                                                                                    usable, "NED")),
        ]
        for name, fn in rows:
            t, _ = timed(fn, args.repeat)
            print(f"{name:38s} {t:7.2f} s  {n / t:10.0f} samples/s   (+decode: {n / (t + dt):8.0f} samples/s)")
        print(f"rrd file sizes: kalman9 {os.path.getsize(tmp / 'k9.rrd') / n:.0f} B/sample, "
              f"all {os.path.getsize(tmp / 'all.rrd') / n:.0f} B/sample")
        live, rowwise = live_cost_us(args.live_samples, tmp)
        print(f"live listener (4 orientations/sample, flush 0.5 s): {live:6.1f} µs/sample;  row-wise rr.log of "
              f"the same: {rowwise:6.1f} µs/sample  (ratio {rowwise / live:.0f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
