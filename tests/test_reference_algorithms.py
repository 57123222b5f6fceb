"""The reference algorithms (vqf, vqf6d, fusion, fusion6d) give the libraries' own output in every frame,
live and batch alike, screen bad readings, and work through `studio fuse`, every export and the pipeline."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from studio.cli import main
from studio.fusion import ALGORITHMS, FRAMES, REFERENCE_ALGORITHMS, ReferenceParams, canonical_algorithm, make_estimator
from studio.fusion.frames import device_vec, enu_quat_from_frame
from studio.samples import Sample
from studio.simulator.board import BoardParams, SimBoard
from tests.rotation_oracle import angle_deg
from tests.test_fuse_cli import read, sample_csv  # noqa: F401 - the fuse tests' input file (a fixture)

G = 9.80665
ROOT = Path(__file__).resolve().parent.parent
BROAD = ROOT.parent / "shared" / "data" / "broad"
MAGNET_TRIAL = BROAD / "32_disturbed_attached_magnet_1cm.mat"
BASE = ["t_s", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg", "compass_deg"]
OFFS = ["gyro_offset_x_dps", "gyro_offset_y_dps", "gyro_offset_z_dps"]


# ------------------------------------------------------------------------- the libraries, run directly
def vqf_direct(ts, acc_g, gyr_dps, mag_ut, six: bool):
    """vqf.VQF as its docs say to use it (rad/s, m/s²), on the same arrays; (quat, bias rad/s)."""
    from vqf import VQF

    v = VQF(ts)
    gyr = np.ascontiguousarray(np.radians(gyr_dps))
    acc = np.ascontiguousarray(acc_g * G)
    out = v.updateBatch(gyr, acc) if six else v.updateBatch(gyr, acc, np.ascontiguousarray(mag_ut))
    return out["quat6D" if six else "quat9D"], out["bias"]


def fusion_direct(dt, acc_g, gyr_dps, mag_ut, rate_hz, six: bool):
    """imufusion's Bias then Ahrs (ENU, the settings ReferenceParams documents), each sample's own period."""
    import imufusion

    s = imufusion.AhrsSettings()
    s.convention = imufusion.CONVENTION_ENU
    s.gain = 0.5
    s.gyroscope_range = 2000.0
    s.acceleration_rejection = 10.0
    s.magnetic_rejection = 10.0
    s.rejection_timeout = 5.0
    s.sample_rate = rate_hz
    ahrs = imufusion.Ahrs()
    ahrs.set_settings(s)
    bs = imufusion.BiasSettings()
    bs.sample_rate = rate_hz
    bias = imufusion.Bias()
    bias.set_settings(bs)
    n = len(dt)
    q = np.empty((n, 4))
    off = np.empty((n, 3))
    for i in range(n):
        g = bias.update(np.array(gyr_dps[i]))
        off[i] = bias.get_offset()
        ahrs.set_sample_period(float(dt[i]))
        if six:
            ahrs.update_no_magnetometer(g, np.array(acc_g[i]))
        else:
            ahrs.update(g, np.array(acc_g[i]), np.array(mag_ut[i]))
        q[i] = ahrs.get_quaternion()
    return q, off


def to_enu(frame, q):
    return np.array([enu_quat_from_frame(frame, tuple(r)) for r in q])


def qdist(a, b):
    """|Δq| up to the sign of q (both are the same rotation)."""
    s = np.where(np.sum(a * b, axis=1, keepdims=True) < 0, -1.0, 1.0)
    return np.linalg.norm(a - s * b, axis=1)


def library_output(alg, t, acc, gyr, mag, period_s):
    """The library's quaternion and offset (board axes, °/s) for studio algorithm `alg` on these arrays."""
    six = alg.endswith("6d")
    if alg.startswith("vqf"):
        q, b = vqf_direct(period_s, acc, gyr, mag, six)
        return q, np.degrees(b)
    dt = np.diff(t, prepend=t[0])
    dt[0] = period_s  # the documented first step: the sample period
    return fusion_direct(dt, acc, gyr, mag, 1.0 / period_s, six)


def median_period(t):
    """The documented batch period: the median spacing, to the nanosecond."""
    return round(float(np.median(np.diff(t))), 9)


_LIBRARY: dict = {}


def check_equal(alg, frame, t, acc, gyr, mag, period_s, params=None):
    est = make_estimator(alg, frame, params=params)
    res = est.update_batch(t, acc, gyr, mag)
    key = (alg, period_s, t.tobytes(), acc.tobytes())  # the library's run does not depend on the frame
    if key not in _LIBRARY:
        _LIBRARY.clear()
        _LIBRARY[key] = library_output(alg, t, acc, gyr, mag, period_s)
    want_q, want_off = _LIBRARY[key]
    assert est.sample_period_s == period_s
    assert np.isfinite(res.quat_wxyz).all()
    assert qdist(to_enu(frame, res.quat_wxyz), want_q).max() < 1e-6
    want_dev = np.array([device_vec(frame, tuple(r)) for r in want_off])
    assert np.abs(res.gyro_offset_dps - want_dev).max() < 1e-6
    return res, want_q


# ------------------------------------------------------------------------- equal to the libraries
def load_broad(path):
    scipy_io = pytest.importorskip("scipy.io")
    if not path.exists():
        pytest.skip(f"{path} is not there (../shared/data/broad)")
    d = scipy_io.loadmat(path)
    fs = float(d["sampling_rate"].squeeze())
    n = len(d["imu_acc"])
    return {"fs": fs, "t": np.arange(n) / fs, "acc": np.asarray(d["imu_acc"], float) / G,
            "gyr": np.degrees(np.asarray(d["imu_gyr"], float)), "mag": np.asarray(d["imu_mag"], float)}


@pytest.mark.parametrize("alg", REFERENCE_ALGORITHMS)
def test_broad_trial_equals_the_library_in_every_frame(alg):
    tr = load_broad(MAGNET_TRIAL)
    period = median_period(tr["t"])
    assert period == pytest.approx(1.0 / tr["fs"], rel=1e-9)
    for frame in FRAMES:
        # no rate given: the batch takes the median spacing of t_s
        check_equal(alg, frame, tr["t"], tr["acc"], tr["gyr"], tr["mag"], period)
    # the trial's stated rate, given: the library with exactly 1/fs
    check_equal(alg, "Android", tr["t"], tr["acc"], tr["gyr"], tr["mag"], 1.0 / tr["fs"],
                ReferenceParams(sample_rate_hz=tr["fs"]))


@pytest.mark.parametrize("alg", REFERENCE_ALGORITHMS)
def test_simulated_board_with_jitter_equals_the_library_in_every_frame(alg):
    board = SimBoard(BoardParams(profile="tumble", seed=3, jitter_us=200.0))
    rs = board.readings(3000)
    t = np.array([r.t_us for r in rs]) / 1e6  # the board's clock, with its jitter
    acc = np.array([r.accel_g for r in rs])
    gyr = np.array([r.gyro_dps for r in rs])
    mag = np.array([r.mag_ut for r in rs])
    assert np.std(np.diff(t)) > 1e-4  # Fusion gets each of these steps, VQF one Ts
    for frame in FRAMES:
        check_equal(alg, frame, t, acc, gyr, mag, median_period(t))
    # the frame conversion is the right one: the library's estimate follows the simulator's truth
    if alg == "vqf":
        t, acc, gyr, mag, rs = sim_arrays(30.0, profile="clean")  # an ideal part: no iron, no offsets
        res = make_estimator(alg, "NED").update_batch(t, acc, gyr, mag)
        truth = np.array([r.truth_quat_wxyz for r in rs])
        err = angle_deg(to_enu("NED", res.quat_wxyz), truth)
        assert np.median(err[1000:]) < 2.0


def test_names_aliases_and_registry():
    for name in REFERENCE_ALGORITHMS:
        assert name in ALGORITHMS and canonical_algorithm(name.upper()) == name
    assert canonical_algorithm("vqf9d") == "vqf" and canonical_algorithm("imufusion") == "fusion"
    assert canonical_algorithm("imufusion6d") == "fusion6d"
    for name in REFERENCE_ALGORITHMS:
        est = make_estimator(name, "Android")
        assert est.name == name and est.has_gyro_offset
    assert not make_estimator("fusion", params=ReferenceParams(fusion_bias=False)).has_gyro_offset
    with pytest.raises(ValueError):
        ReferenceParams(sample_rate_hz=0.0)
    with pytest.raises(ValueError):
        ReferenceParams(rate_samples=1)


def test_the_libraries_are_imported_only_with_the_first_sample():
    code = ("import sys, studio.cli, studio.pipeline\n"
            "from studio.fusion import ALGORITHMS, make_estimator\n"
            "ests = [make_estimator(n) for n in ALGORITHMS]\n"
            "print('vqf' in sys.modules, 'imufusion' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# ------------------------------------------------------------------------- live equals batch
def sim_arrays(seconds=20.0, jitter_us=0.0, seed=4, profile="tumble"):
    rs = SimBoard(BoardParams(profile=profile, seed=seed, jitter_us=jitter_us)).readings(int(seconds * 100))
    return (np.array([r.t_s for r in rs]), np.array([r.accel_g for r in rs]), np.array([r.gyro_dps for r in rs]),
            np.array([r.mag_ut for r in rs]), rs)


def live(est, t, acc, gyr, mag):
    q = np.full((len(t), 4), np.nan)
    off = np.full((len(t), 3), np.nan)
    outs = []
    for i in range(len(t)):
        def v(a):
            return None if a is None or np.isnan(a[i]).all() else tuple(float(c) for c in a[i])
        o = est.update(Sample(t_s=float(t[i]), accel_g=v(acc), gyro_dps=v(gyr), mag_ut=v(mag)))
        outs.append(o)
        if o is not None:
            q[i] = o.quat_wxyz
            off[i] = o.gyro_offset_dps
    return q, off, outs


def damage(t, acc, gyr, mag):
    """NaN and inf readings, missing readings (NaN rows), a NaN time, a backwards time and a gap."""
    t, acc, gyr, mag = t.copy(), acc.copy(), gyr.copy(), mag.copy()
    acc[30] = (math.nan, 0.0, 1.0)  # non-finite: dropped and counted
    gyr[31] = (math.inf, 0.0, 0.0)
    mag[32] = (0.0, -math.inf, math.nan)
    t[33] = math.nan
    acc[40:45] = np.nan  # no reading: not counted
    gyr[50:52] = np.nan
    mag[1::2] = np.nan  # the magnetometer at half the rate: 6-D updates in between
    t[300] = t[299] - 0.5  # backwards
    t[600:] += 1.0  # a 1 s gap
    return t, acc, gyr, mag


@pytest.mark.parametrize("alg", REFERENCE_ALGORITHMS)
def test_live_equals_batch_with_a_given_rate_and_damaged_input(alg):
    t, acc, gyr, mag = damage(*sim_arrays()[:4])
    p = ReferenceParams(sample_rate_hz=100.0)
    a, b = make_estimator(alg, "NED", params=p), make_estimator(alg, "NED", params=p)
    q_live, off_live, outs = live(a, t, acc, gyr, mag)
    res = b.update_batch(t, acc, gyr, mag)
    np.testing.assert_array_equal(np.isnan(q_live), np.isnan(res.quat_wxyz))
    assert np.nanmax(np.abs(q_live - res.quat_wxyz)) < 1e-12
    assert np.nanmax(np.abs(off_live - res.gyro_offset_dps)) < 1e-12
    assert a.dropped == b.dropped
    want = {"time": 1, "accel": 1, "gyro": 1, "mag": 1 if alg in ("vqf", "fusion") else 0, "pressure": 0}
    assert a.dropped == want
    # the backwards step, the step after it (0.52 s) and the 1 s gap: clamped the same way
    assert a.clock.backwards == b.clock.backwards == 1 and a.clock.gaps == b.clock.gaps == 2
    assert np.isnan(res.quat_wxyz[33]).all() and outs[33] is None  # the NaN time: the sample is dropped whole
    ok = [o for o in outs if o is not None]
    assert len(ok) == len(t) - 1
    for o in ok:
        assert all(math.isfinite(c) for c in o.quat_wxyz)
        assert all(math.isfinite(v) for v in (o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg))
    assert ok[-1].dropped == a.skipped == 3 + want["mag"]


@pytest.mark.parametrize("alg", REFERENCE_ALGORITHMS)
def test_live_rate_from_the_first_samples_and_batch_from_the_median(alg):
    t, acc, gyr, mag, _ = sim_arrays(10.0)
    a, b = make_estimator(alg, "Win8"), make_estimator(alg, "Win8")
    q_live, _, outs = live(a, t, acc, gyr, mag)
    res = b.update_batch(t, acc, gyr, mag)
    k = ReferenceParams().rate_samples
    assert all(o is None for o in outs[:k - 1]) and all(o is not None for o in outs[k - 1:])
    assert np.isfinite(res.quat_wxyz).all()  # the batch knows its rate at once: every row
    assert a.sample_rate_hz == pytest.approx(100.0, rel=1e-9) and b.sample_rate_hz == pytest.approx(100.0, rel=1e-9)
    assert outs[-1].reference.sample_rate_hz == a.sample_rate_hz
    assert qdist(q_live[k - 1:], res.quat_wxyz[k - 1:]).max() < 1e-6


@pytest.mark.parametrize("alg", REFERENCE_ALGORITHMS)
def test_a_batch_then_live_samples_carry_on_from_the_same_state(alg):
    t, acc, gyr, mag, _ = sim_arrays(8.0)
    whole = make_estimator(alg, "Android").update_batch(t, acc, gyr, mag)
    est = make_estimator(alg, "Android")
    half = len(t) // 2
    first = est.update_batch(t[:half], acc[:half], gyr[:half], mag[:half])
    q_live, _, _ = live(est, t[half:], acc[half:], gyr[half:], mag[half:])
    # the first half's batch set the rate from its own median spacing: the same 100 Hz to the last bits
    assert qdist(first.quat_wxyz, whole.quat_wxyz[:half]).max() < 1e-6
    assert qdist(q_live, whole.quat_wxyz[half:]).max() < 1e-6
    est.reset()
    assert est.sample_rate_hz is None and est.update(Sample(t_s=0.0, accel_g=(0, 0, 1.0))) is None


def test_missing_magnetometer_is_a_6d_update_of_the_library():
    """A sample without magnetometer reading: VQF's update(gyr, acc) for that sample."""
    from vqf import VQF

    t, acc, gyr, mag, _ = sim_arrays(6.0)
    mag[::3] = np.nan
    res = make_estimator("vqf", "Android", params=ReferenceParams(sample_rate_hz=100.0)).update_batch(t, acc, gyr, mag)
    v = VQF(0.01)
    want = np.empty((len(t), 4))
    for i in range(len(t)):
        g, a = np.radians(gyr[i]), acc[i] * G
        if np.isnan(mag[i]).all():
            v.update(g, a)
        else:
            v.update(g, a, mag[i].copy())
        want[i] = v.getQuat9D()
    assert qdist(res.quat_wxyz, want).max() < 1e-12


def test_no_accelerometer_yet_no_orientation():
    est = make_estimator("vqf6d", params=ReferenceParams(sample_rate_hz=100.0))
    assert est.update(Sample(t_s=0.0, gyro_dps=(1.0, 0.0, 0.0))) is None
    assert est.update(Sample(t_s=0.01, gyro_dps=(1.0, 0.0, 0.0), accel_g=(0.0, 0.0, 1.0))) is not None
    assert est.update(Sample(t_s=0.02, gyro_dps=(1.0, 0.0, 0.0))) is not None  # a gyro-only step after that


# ------------------------------------------------------------------------- the state: why the page says so
def test_the_state_says_rest_and_magnetic_disturbance():
    # VQF at rest: rest detected, and no magnetic reference (it takes one only while the board turns)
    t, acc, gyr, mag, _ = sim_arrays(20.0, profile="still")
    _, _, outs = live(make_estimator("vqf", "NED"), t, acc, gyr, mag)
    o = outs[1500]
    assert o.flags.at_rest and o.mag_status.disturbed and "no magnetic reference" in o.mag_status.reason
    assert len(o.gyro_offset_dps) == 3 and o.reference.gyro_offset_sigma_dps > 0
    # VQF tumbling: it takes the field, then a magnet next to the board after 40 s changes its strength
    t, acc, gyr, mag, _ = sim_arrays(50.0, profile="clean")
    mag[4000:] *= 1.6
    _, _, outs = live(make_estimator("vqf", "NED"), t, acc, gyr, mag)
    o = outs[3900]
    assert not o.mag_status.disturbed and o.mag_status.reason == "" and not o.flags.at_rest
    assert o.mag_status.reference_field_ut > 10 and 0 < o.mag_status.reference_dip_deg < 90
    late = outs[4300].mag_status
    assert late.disturbed and "disturbance" in late.reason
    # x-io Fusion: the magnetometer is ignored when the field turns (the magnet pulls it sideways)
    t, acc, gyr, mag, _ = sim_arrays(30.0, profile="still")
    mag2 = mag.copy()
    mag2[2000:] = mag[2000:] @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).T
    _, _, fouts = live(make_estimator("fusion", "NED"), t, acc, gyr, mag2)
    assert not fouts[1900].mag_status.disturbed and not fouts[1900].flags.startup
    ms = fouts[2050].mag_status
    assert ms.disturbed and "ignores the magnetometer" in ms.reason
    assert fouts[2050].reference.mag_error_deg > 10


# ------------------------------------------------------------------------- the CLI and the exports
@pytest.mark.parametrize("alg", REFERENCE_ALGORITHMS)
def test_studio_fuse_writes_the_csv(sample_csv, tmp_path, alg):
    path, samples = sample_csv
    out = tmp_path / "out.csv"
    assert main(["fuse", str(path), "--algorithm", alg, "--frame", "Android", "-o", str(out)]) == 0
    rows = read(out)
    assert rows[0] == BASE + OFFS
    assert len(rows) - 1 == len(samples)
    for r in rows[1:]:
        q = [float(c) for c in r[1:5]]
        assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-6)
    # the same numbers as the estimator's batch on the same rows (the CSV round trip is exact)
    from studio.fusion.table import fusion_arrays
    from studio.sources import load_sample_arrays

    _, t, acc, gyr, mag, _, _ = fusion_arrays(load_sample_arrays(path))
    res = make_estimator(alg, "Android").update_batch(t, acc, gyr, mag)
    np.testing.assert_array_equal(np.array([[float(c) for c in r[1:5]] for r in rows[1:]]), res.quat_wxyz)


def make_rec(tmp_path):
    from tests.test_export_csv import make_recording

    return make_recording(tmp_path / "s.sfr", reads=60)


def test_every_export_format_takes_them(tmp_path):
    from studio.export.rerun_export import read_rrd

    rec = make_rec(tmp_path)
    out = tmp_path / "e.csv"
    assert main(["export", str(rec), "--to", "csv", "-o", str(out), "-a", ",".join(REFERENCE_ALGORITHMS)]) == 0
    header = read(out)[0]
    for alg in REFERENCE_ALGORITHMS:
        assert {f"{alg}_qw", f"{alg}_gyro_offset_x_dps"} <= set(header)
    for alg, name in (("vqf", "Acc+Mag+Gyro"), ("fusion6d", "Acc+Gyro")):
        nxp = tmp_path / f"{alg}.csv"
        assert main(["export", str(rec), "--to", "nxp-csv", "-o", str(nxp), "-a", alg, "--frame", "NED"]) == 0
        lines = nxp.read_bytes().decode("utf-8").split("\r")[:-1]
        assert len(lines) > 2 and all(line.split(",")[1] == name for line in lines[1:])
    rrd = tmp_path / "s.rrd"
    assert main(["export", str(rec), "--to", "rrd", "-o", str(rrd), "-a", "vqf,fusion"]) == 0
    data = read_rrd(rrd)
    assert {"/world/vqf", "/world/fusion", "/orientation/vqf/gyro_offset_dps"} <= set(data)
    assert main(["export", str(rec), "--to", "rrd", "-o", str(rrd), "--force"]) == 0  # the default: the studio's own
    data = read_rrd(rrd)
    assert "/world/kalman9" in data and not any(f"/world/{a}" in data for a in REFERENCE_ALGORITHMS)


def test_the_pipeline_runs_them_live():
    from studio.pipeline import Pipeline
    from tests.test_pipeline import ScriptedDevice
    from tests.waiting import wait_until
    import time

    samples = [Sample(i * 0.01, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 0.0), mag_ut=(0.0, 20.0, -40.0),
                      host_t_s=time.monotonic()) for i in range(60)]
    device = ScriptedDevice([samples], close_at_end=False)
    pipe = Pipeline(algorithm="vqf", frame="Android", opener=lambda url, dialect: device)
    pipe.start("test://")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total == 60, 60)
        snap = pipe.snapshot()
        assert set(REFERENCE_ALGORITHMS) <= set(snap.orientations)
        for name in REFERENCE_ALGORITHMS:
            assert snap.orientations[name].quat_wxyz == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-3)
        assert snap.algorithm == "vqf" and math.isfinite(snap.chart[-1][1])
    finally:
        pipe.stop()


def test_a_missing_library_leaves_the_live_pipeline_running(monkeypatch):
    est = make_estimator("vqf", params=ReferenceParams(sample_rate_hz=100.0))

    def broken(period_s):
        raise ImportError("No module named 'vqf'")

    monkeypatch.setattr(est, "_make_library", broken)
    for i in range(3):
        assert est.update(Sample(t_s=i * 0.01, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 0.0))) is None
    assert "needs its library" in est.unavailable
