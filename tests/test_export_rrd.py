"""`studio export --to rrd` and the live RerunLiveListener, read back with rerun.chunk.RrdReader (no datafusion)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from studio.cli import main
from studio.export import load_session
from studio.export.rerun_export import (board_half_sizes, column_array, ellipsoid_of, index_array, read_rrd,
                                        xyzw_from_wxyz)
from studio.export.rerun_live import RerunLiveListener
from studio.export.session import fuse
from studio.pipeline import Pipeline
from studio.samples import Event, Orientation, Sample
from tests.test_export_csv import MAG_CAL, make_recording, samples_of

ALL_POSE = ["tilt", "compass2d", "gyro", "ecompass", "kalman6", "kalman9"]


def texts(batches) -> list[str]:
    out = []
    for rb in batches:
        for v in rb.column("TextLog:text").to_pylist():
            out += v
    return out


@pytest.mark.parametrize("dialect", ["native", "nxp"])
def test_rrd_round_trip_samples_and_quaternions(tmp_path, capsys, dialect):
    rec = make_recording(tmp_path / "s.sfr", dialect, reads=60)
    out = tmp_path / "s.rrd"
    assert main(["export", str(rec), "--to", "rrd", "-o", str(out)]) == 0
    data = read_rrd(out)
    direct = samples_of(rec)
    acc = column_array(data["/imu/accel_g"], "Scalars:scalars", 3)
    assert len(acc) == len(direct) > 20
    np.testing.assert_array_equal(acc, [s.accel_g for s in direct])
    np.testing.assert_allclose(index_array(data["/imu/accel_g"], "board_time"), [s.t_s for s in direct],
                               rtol=0, atol=0.6e-9)  # stored as integer ns
    np.testing.assert_allclose(index_array(data["/imu/accel_g"], "host_time"), [s.host_t_s for s in direct],
                               rtol=0, atol=0.6e-9)
    assert list(index_array(data["/imu/accel_g"], "sample")) == list(range(len(direct)))
    session = load_session(rec)
    for alg in ALL_POSE:  # every pose algorithm by default
        res, _ = fuse(session, alg, session.frame or "NED")
        ok = np.isfinite(res.quat_wxyz).all(axis=1)
        q = column_array(data[f"/world/{alg}"], "Transform3D:quaternion", 4)
        assert q.dtype == np.float32 and len(q) == ok.sum() > 0
        np.testing.assert_array_equal(q, xyzw_from_wxyz(res.quat_wxyz[ok]).astype(np.float32))
        t = index_array(data[f"/world/{alg}"], "board_time")
        np.testing.assert_allclose(t, session.t_s[ok], rtol=0, atol=0.6e-9)
    assert any(t.startswith("board: ") for t in texts(data["/log"]))
    assert "/world" in data and "/mag/raw" in data
    assert "wrote" in capsys.readouterr().err


def test_rrd_has_a_default_blueprint(tmp_path):
    from rerun.chunk import RrdReader

    rec = make_recording(tmp_path / "s.sfr", reads=10)
    out = tmp_path / "s.rrd"
    assert main(["export", str(rec), "--to", "rrd", "-o", str(out), "-a", "kalman9"]) == 0
    reader = RrdReader(str(out))
    (bp,) = reader.blueprints()
    names = set()
    for chunk in reader.stream(store=bp).to_chunks():
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            for v in rb.column("ViewBlueprint:display_name").to_pylist():
                names.update(v or [])
    assert {"Pose", "Magnetometer", "Link log", "Accelerometer (g)", "Orientation (°)"} <= names
    data = read_rrd(out)
    assert "/world/kalman9" in data and "/world/tilt" not in data  # --algorithm chooses


def test_rrd_calibrated_magnetics_and_fitted_ellipsoid(tmp_path):
    rec = make_recording(tmp_path / "s.sfr", reads=60, header={"calibration": {"magnetic": MAG_CAL.to_json()}})
    out = tmp_path / "s.rrd"
    assert main(["export", str(rec), "--to", "rrd", "-o", str(out), "-a", "kalman9"]) == 0
    data = read_rrd(out)
    direct = samples_of(rec)
    mag = column_array(data["/imu/mag_ut"], "Scalars:scalars", 3)
    np.testing.assert_allclose(mag, MAG_CAL.apply_array(np.array([s.mag_ut for s in direct])), atol=1e-12)
    np.testing.assert_array_equal(column_array(data["/imu/raw/mag_ut"], "Scalars:scalars", 3),
                                  [s.mag_ut for s in direct])
    raw_pts = column_array(data["/mag/raw"], "Points3D:positions", 3)
    np.testing.assert_allclose(raw_pts, np.array([s.mag_ut for s in direct], dtype=np.float32), atol=1e-5)
    half = column_array(data["/mag/fit"], "Ellipsoids3D:half_sizes", 3)
    assert half.shape == (1, 3) and np.all(half > 30)
    assert "/imu/raw/accel_g" not in data  # only changed sensors get a raw twin


def test_ellipsoid_is_the_raw_field_surface():
    center, half, q_xyzw = ellipsoid_of(MAG_CAL.hard_iron_ut, MAG_CAL.soft_iron_inv, MAG_CAL.field_ut)
    x, y, z, w = q_xyzw
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    u = np.random.default_rng(3).normal(size=(200, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    m = center + (r @ (half[:, None] * u.T)).T
    np.testing.assert_allclose(np.linalg.norm(MAG_CAL.apply_array(m), axis=1), MAG_CAL.field_ut, rtol=1e-9)


def test_rrd_without_board_time_still_has_every_sample(tmp_path):
    rec = make_recording(tmp_path / "s.sfr", "motioncal", reads=30)
    out = tmp_path / "s.rrd"
    assert main(["export", str(rec), "--to", "rrd", "-o", str(out), "-a", "ecompass"]) == 0
    data = read_rrd(out)
    n = len(samples_of(rec))
    assert len(column_array(data["/imu/accel_g"], "Scalars:scalars", 3)) == n > 10
    assert all("board_time" not in rb.schema.names for rb in data["/imu/accel_g"])
    assert len(index_array(data["/imu/accel_g"], "host_time")) == n


def test_board_shape_follows_the_frame():
    a = board_half_sizes("Android")
    assert a[0] > a[1] > a[2]  # long along board x, thin along z
    assert board_half_sizes("NED") == [a[1], a[0], a[2]]  # NED device x is board y


# ------------------------------------------------------------------------------------------ live listener

def _orientation(i: int) -> Orientation:
    a = 0.01 * i
    q = (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))
    return Orientation(i * 0.01, "kalman9", "NED", q, 0.0, 0.0, math.degrees(a), math.degrees(a),
                       gyro_offset_dps=(0.1, 0.2, 0.3))


def test_live_listener_buffers_and_round_trips(tmp_path):
    path = tmp_path / "live.rrd"
    listener = RerunLiveListener(path, flush_s=0.0)  # every sample flushes: many send_columns calls
    quats = []
    for i in range(120):
        s = Sample(t_s=i * 0.01, seq=i, accel_g=(0.0, 0.0, 1.0 + i * 1e-3), gyro_dps=(1.0, 2.0, 3.0),
                   mag_ut=(20.0, 0.0, -40.0) if i % 2 else None, host_t_s=time.monotonic())
        o = {"kalman9": _orientation(i)} if i >= 5 else {}
        if o:
            quats.append(o["kalman9"].quat_wxyz)
        listener.on_sample(s, o)
        if i == 50:
            listener.on_event(Event("link", fields={"state": "lost", "reason": "unplugged"}))
            listener.on_event(Event("angles", 0.5, {"roll_deg": 1.0}))  # per-packet data: not logged
    listener.stop()
    listener.stop()  # idempotent
    listener.on_sample(Sample(t_s=9.0, accel_g=(0, 0, 1)), {})  # after stop: ignored, no crash
    data = read_rrd(path)
    acc = column_array(data["/imu/accel_g"], "Scalars:scalars", 3)
    assert len(acc) == 120 and acc[-1][2] == pytest.approx(1.119)
    assert len(column_array(data["/imu/mag_ut"], "Scalars:scalars", 3)) == 60
    q = column_array(data["/world/kalman9"], "Transform3D:quaternion", 4)
    np.testing.assert_array_equal(q, xyzw_from_wxyz(np.array(quats)).astype(np.float32))
    log = texts(data["/log"])
    assert len(log) == 1 and "unplugged" in log[0]
    assert listener.samples_sent == 120 and listener.events_logged == 1


def test_live_listener_writes_kalman9s_disturbance_flag_as_the_file_export_does(tmp_path):
    from dataclasses import replace

    from studio.samples import MagStatus

    path = tmp_path / "live.rrd"
    listener = RerunLiveListener(path, flush_s=0.05)
    expected = []
    for i in range(60):
        s = Sample(t_s=i * 0.01, seq=i, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 0.0), mag_ut=(20.0, 0.0, -40.0),
                   host_t_s=time.monotonic())
        disturbed = 20 <= i < 40  # a magnet passes by
        k9 = replace(_orientation(i), mag_status=MagStatus(disturbed, reason="magnet" if disturbed else ""))
        k6 = replace(_orientation(i), algorithm="kalman6")  # keeps no MagStatus: no flag written for it
        expected.append(1.0 if disturbed else 0.0)
        listener.on_sample(s, {"kalman9": k9, "kalman6": k6})
    listener.stop()
    data = read_rrd(path)
    flags = column_array(data["/orientation/kalman9/mag_disturbed"], "Scalars:scalars", 1)[:, 0]
    np.testing.assert_array_equal(flags, expected)
    assert list(index_array(data["/orientation/kalman9/mag_disturbed"], "sample")) == list(range(60))
    assert "/orientation/kalman6/mag_disturbed" not in data


def test_live_listener_on_a_running_pipeline(tmp_path):
    path = tmp_path / "live.rrd"
    listener = RerunLiveListener(path, flush_s=0.1)
    seen = []

    class Tap:
        def on_raw(self, *a): ...
        def on_event(self, item): ...
        def stop(self): ...
        def on_sample(self, sample, orientations):
            seen.append(orientations.get("kalman9"))

    pipeline = Pipeline()
    pipeline.subscribe(listener)
    pipeline.subscribe(Tap())
    pipeline.start("sim://?seed=4&speed=5")
    deadline = time.monotonic() + 60  # a loaded machine takes seconds to load numba's kernels before the first pose
    while len(seen) < 150 and time.monotonic() < deadline:
        time.sleep(0.05)
    pipeline.stop()  # stops the listeners too
    data = read_rrd(path)
    assert len(column_array(data["/imu/accel_g"], "Scalars:scalars", 3)) == len(seen) >= 150
    q = column_array(data["/world/kalman9"], "Transform3D:quaternion", 4)
    expect = np.array([o.quat_wxyz for o in seen if o is not None])
    np.testing.assert_array_equal(q, xyzw_from_wxyz(expect).astype(np.float32))
    assert any("board:" in t for t in texts(data["/log"]))


def _magnet_session(tmp_path):
    """A recording's session holding tests.test_mag_status's arrays (a still board, a magnet for 3 s), and them."""
    from dataclasses import replace

    from tests.test_mag_status import _arrays

    arrays = t, acc, gyr, mag, _, _ = _arrays()
    n = len(t)
    nan = np.full(n, np.nan)
    raw = {"accel_g": acc, "gyro_dps": gyr, "mag_ut": mag, "pressure_pa": nan, "temperature_c": nan}
    vectors = ("accel_g", "gyro_dps", "mag_ut")
    session = replace(load_session(make_recording(tmp_path / "s.sfr", reads=5)), t_s=t, host_t_s=t, raw=raw,
                      cal={k: raw[k] for k in vectors}, present={k: np.ones(n, dtype=bool) for k in vectors},
                      board_quat_wxyz=np.full((n, 4), np.nan), events=[], _fusion_inputs=None)
    return session, arrays


def test_rrd_says_when_kalman9_held_its_heading_on_the_gyro(tmp_path):
    from studio.export.rerun_export import export_rrd

    # a still board in a clean field, then a magnet beside it (tripled field), then clean again
    session, (t, acc, gyr, mag, n1, n2) = _magnet_session(tmp_path)
    out = tmp_path / "s.rrd"
    export_rrd(session, out, ["kalman9", "kalman6"], "NED")
    data = read_rrd(out)
    res, _ = fuse(session, "kalman9", "NED")
    col = res.columns["mag_disturbed"]
    ok = np.isfinite(col)
    entity = data["/orientation/kalman9/mag_disturbed"]
    flags = column_array(entity, "Scalars:scalars", 1)[:, 0]
    np.testing.assert_array_equal(flags, col[ok])
    np.testing.assert_allclose(index_array(entity, "board_time"), t[ok], rtol=0, atol=0.6e-9)
    by_row = dict(zip(np.flatnonzero(ok), flags))
    assert by_row[n1 - 1] == 0.0 and by_row[n1 + n2 - 1] == 1.0  # clean, then held on the gyro by the magnet
    assert "/orientation/kalman6/mag_disturbed" not in data  # no magnetometer, nothing to say


def test_rrd_carries_the_reason_and_since_when_for_each_algorithm_that_judges_the_field(tmp_path):
    from studio.export.rerun_export import export_rrd

    session, (t, acc, gyr, mag, n1, n2) = _magnet_session(tmp_path)  # a magnet triples the field from 5 s to 8 s
    out = tmp_path / "s.rrd"
    export_rrd(session, out, ["kalman9", "fusion", "kalman6"], "NED")
    data = read_rrd(out)
    res, _ = fuse(session, "kalman9", "NED")
    since = data["/orientation/kalman9/mag_disturbed_since_s"]
    held = np.isfinite(res.mag_status.since_s)
    np.testing.assert_array_equal(column_array(since, "Scalars:scalars", 1)[:, 0], res.mag_status.since_s[held])
    np.testing.assert_allclose(index_array(since, "board_time"), t[held], rtol=0, atol=0.6e-9)
    assert abs(res.mag_status.since_s[n1 + n2 - 1] - t[n1]) <= 0.026  # the disturbance's start, on its rows
    reasons = data["/orientation/kalman9/mag_disturbed_reason"]
    said = texts(reasons)
    # written where the disturbance begins, not on each of its 300 rows; the words and figures of that moment
    assert said == [res.mag_status.reason[np.flatnonzero(held)[0]]] and "where the field learned is 48.0 µT" in said[0]
    assert index_array(reasons, "board_time")[0] == pytest.approx(res.mag_status.since_s[held][0], abs=0.026)
    assert "/orientation/fusion/mag_disturbed" in data  # every algorithm that judges the field has the entities
    assert "/orientation/kalman6/mag_disturbed_reason" not in data


def test_live_listener_writes_the_reason_once_per_disturbance_across_flushes(tmp_path):
    from dataclasses import replace

    from studio.samples import MagStatus

    path = tmp_path / "live.rrd"
    listener = RerunLiveListener(path, flush_s=0.0)  # a flush after every sample: the reason must not repeat
    for i in range(60):
        s = Sample(t_s=i * 0.01, seq=i, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 0.0), mag_ut=(20.0, 0.0, -40.0),
                   host_t_s=time.monotonic())
        disturbed = 20 <= i < 40 or i >= 50
        ms = MagStatus(disturbed, since_s=(0.2 if i < 40 else 0.5) if disturbed else None,
                       reason=f"magnet, |B| {100 + i} µT" if disturbed else "")
        listener.on_sample(s, {"kalman9": replace(_orientation(i), mag_status=ms)})
    listener.stop()
    data = read_rrd(path)
    reasons = data["/orientation/kalman9/mag_disturbed_reason"]
    assert texts(reasons) == ["magnet, |B| 120 µT", "magnet, |B| 150 µT"]
    assert list(index_array(reasons, "sample")) == [20, 50]
    since = column_array(data["/orientation/kalman9/mag_disturbed_since_s"], "Scalars:scalars", 1)[:, 0]
    np.testing.assert_array_equal(since, [0.2] * 20 + [0.5] * 10)


def test_rrd_altitude_is_a_scalar_not_a_pose(tmp_path):
    rec = make_recording(tmp_path / "s.sfr", reads=20)
    out = tmp_path / "s.rrd"
    assert main(["export", str(rec), "--to", "rrd", "-o", str(out), "-a", "altitude,kalman9"]) == 0
    data = read_rrd(out)
    h = column_array(data["/orientation/altitude/altitude_m"], "Scalars:scalars", 1)
    assert len(h) == len(samples_of(rec)) and np.all(np.abs(h) < 50)  # 101325 Pa ≈ sea level
    assert "/world/altitude" not in data and "/world/kalman9" in data


def test_unwritable_outputs_fail_cleanly(tmp_path, capsys):
    rec = make_recording(tmp_path / "s.sfr", reads=10)
    for fmt in ("rrd", "csv"):
        assert main(["export", str(rec), "--to", fmt, "-o", str(tmp_path / "no" / "dir" / "x")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("studio: error: cannot write") and err.count("\n") == 0
    with pytest.raises(OSError):
        RerunLiveListener(tmp_path / "no" / "dir" / "live.rrd")


def test_studio_run_with_rerun_writes_a_readable_live_recording(tmp_path):
    import socket
    import subprocess
    import sys

    from studio.export.rerun_export import read_rrd

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "live.rrd"
    proc = subprocess.run([sys.executable, "-m", "studio", "run", "--no-browser", "--port", str(port),
                           "--rerun", str(out), "--duration", "3"], capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stderr
    assert out.exists() and out.stat().st_size > 1000
    entities = read_rrd(out)  # the rerun SDK reads it back
    assert any(name.startswith("/world/") for name in entities), sorted(entities)
    assert any(name.startswith("/imu/") for name in entities), sorted(entities)
