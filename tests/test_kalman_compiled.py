"""The compiled Kalman kernel computes what the Python filter does, and `studio fuse --mag-calibration live` on a real phone walk (tyrex)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.tyrex_livecal import error_from
from studio.calibration.live_pass import live_calibration_pass
from studio.cli import main
from studio.fusion import kalman_compiled
from studio.fusion.kalman import Kalman6, Kalman9, KalmanParams
from studio.samples import Sample
from tests.test_fusion_algorithms import synth

SEQUENCE = "Jakob_Nexus5_NoDist_BackPocket"  # a walk the live calibration fits early (≈ 7 s)
CUT_S = 45.0

pytestmark = pytest.mark.skipif(not kalman_compiled.HAS_NUMBA, reason="numba is a dependency; the kernel needs it")


@pytest.fixture(scope="module")
def walk(tyrex_walk, tmp_path_factory) -> dict:
    folder, seq = tyrex_walk(SEQUENCE)
    out = tmp_path_factory.mktemp("walk")
    keep = seq["t_s"] < seq["t_s"][0] + CUT_S
    for k in ("t_s", "accel_g", "gyro_dps", "mag_raw_ut", "mag_ut"):
        seq[k] = seq[k][keep]
    lines = (folder / SEQUENCE / "imu.csv").read_text().splitlines()
    seq["csv"] = out / "walk.csv"
    seq["csv"].write_text("\n".join(lines[:1 + int(keep.sum())]) + "\n")
    return seq


def _same_state(a, b) -> None:
    sa, pa = kalman_compiled.pack(a.core)
    sb, pb = kalman_compiled.pack(b.core)
    np.testing.assert_allclose(sa, sb, rtol=1e-9, atol=1e-12, equal_nan=True)
    np.testing.assert_allclose(pa, pb, rtol=1e-9, atol=1e-18)


@pytest.mark.parametrize("cls, params", [(Kalman9, None), (Kalman6, None),
                                         (Kalman9, KalmanParams(kalman9_lag_lpf_s=3.0)),
                                         (Kalman6, KalmanParams(kalman6_lag_lpf_s=3.0))])
def test_compiled_periods_equal_close_block_on_a_phone_walk(walk, cls, params):
    # the defaults, and each filter with the tilt lag model at a τ other than the defaults' (`kalman_lag`)
    args = (walk["t_s"], walk["accel_g"], walk["gyro_dps"], walk["mag_ut"])
    fast, slow = cls("Android", params, compiled=True), cls("Android", params, compiled=False)
    rf, rs = fast.update_batch(*args), slow.update_batch(*args)
    assert np.isfinite(rf.quat_wxyz).all(axis=1).mean() > 0.99
    np.testing.assert_allclose(rf.quat_wxyz, rs.quat_wxyz, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rf.gyro_offset_dps, rs.gyro_offset_dps, rtol=0, atol=1e-9)
    if cls is Kalman9:
        np.testing.assert_array_equal(rf.mag_status.disturbed, rs.mag_status.disturbed)
        np.testing.assert_array_equal(rf.mag_status.reason, rs.mag_status.reason)
    _same_state(fast, slow)
    # and the live path continues from the same place
    s = Sample(t_s=float(walk["t_s"][-1]) + 0.005, accel_g=tuple(walk["accel_g"][-1]),
               gyro_dps=tuple(walk["gyro_dps"][-1]), mag_ut=tuple(walk["mag_ut"][-1]))
    assert fast.update(s).quat_wxyz == pytest.approx(slow.update(s).quat_wxyz, abs=1e-9)


def test_the_first_field_rule_runs_compiled_as_in_python():
    # the reference is learnt from a disturbed first reading; the kernel must replace it after
    # mag_first_field_s of turning, as MagneticGate.judge does (tests/test_mag_first_field.py)
    d = synth(16.0, seed=7, rest_s=0.0)
    d["mag"][d["t"] < 0.3] *= 1.4
    fast, slow = Kalman9("Android", compiled=True), Kalman9("Android", compiled=False)
    rf, rs = (e.update_batch(d["t"], d["acc"], d["gyr"], d["mag"]) for e in (fast, slow))
    np.testing.assert_allclose(rf.quat_wxyz, rs.quat_wxyz, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(rf.mag_status.disturbed, rs.mag_status.disturbed)
    _same_state(fast, slow)
    assert fast.core.mag.field_ut == pytest.approx(math.hypot(20, 40), rel=0.05)  # replaced well before 20 s
    assert not rf.mag_status.disturbed[-1] and rf.mag_status.disturbed.any()


def test_relocks_in_the_batch_equal_the_live_path(walk):
    # the raw field through the live calibration: several calibrations come into use, each a re-lock
    live = live_calibration_pass(walk["t_s"], walk["accel_g"], walk["mag_raw_ut"])
    assert len(live.relock_rows) >= 2
    batch = Kalman9("Android", compiled=True)
    rb = batch.update_batch(walk["t_s"], walk["accel_g"], walk["gyro_dps"], live.mag_ut, relock_rows=live.relock_rows)
    per_sample = Kalman9("Android")
    relock = set(live.relock_rows.tolist())
    q = np.full((len(walk["t_s"]), 4), np.nan)
    for i in range(len(walk["t_s"])):
        if i in relock:
            per_sample.magnetic_calibration_changed()
        o = per_sample.update(Sample(t_s=float(walk["t_s"][i]), accel_g=tuple(walk["accel_g"][i]),
                                     gyro_dps=tuple(walk["gyro_dps"][i]), mag_ut=tuple(live.mag_ut[i])))
        if o is not None:
            q[i] = o.quat_wxyz
    assert batch.core.locks == per_sample.core.locks >= 2
    np.testing.assert_allclose(rb.quat_wxyz, q, rtol=0, atol=1e-9)


def test_fuse_with_the_live_magnetic_calibration_on_a_raw_phone_walk(walk, tmp_path, capsys):
    out = tmp_path / "out.csv"
    assert main(["fuse", str(walk["csv"]), "-a", "kalman9", "--frame", "Android", "--mag-calibration", "live",
                 "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "live magnetic calibration: first fit in use at" in err
    table = np.genfromtxt(out, delimiter=",", names=True)
    q = np.column_stack([table[c] for c in ("qw", "qx", "qy", "qz")])
    assert len(q) == len(walk["t_s"])
    live = live_calibration_pass(walk["t_s"], walk["accel_g"], walk["mag_raw_ut"])
    # the oracle for the hard iron: Android's own estimate (about (60, −70, 410) µT on this phone)
    android = walk["mag_raw_ut"][-1] - walk["mag_ut"][-1]
    assert math.dist(live.calibration.hard_iron_ut, android) < 15.0  # a third of the field: 10 µT on this cut
    assert 35.0 < live.calibration.field_ut < 60.0  # the earth field there is ≈ 47 µT
    # once calibrated, the attitude against the motion capture: near kalman9 on Android's calibration
    start = live.first_in_use_s + 5.0
    mine = error_from(q, walk, start)
    android_cal = Kalman9("Android").update_batch(walk["t_s"], walk["accel_g"], walk["gyro_dps"], walk["mag_ut"])
    assert mine < 1.5 * error_from(android_cal.quat_wxyz, walk, start) + 2.0


@pytest.mark.parametrize("extra, message", [(["-a", "Q9"], "NXP's algorithms"),
                                            (["-a", "kalman9", "--calibration", "CAL"], "leave out --calibration")])
def test_live_calibration_refuses_a_second_calibration(walk, tmp_path, capsys, extra, message):
    cal = tmp_path / "cal.json"
    cal.write_text('{"hard_iron_ut": [0, 0, 0], "soft_iron_inv": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], '
                   '"field_ut": 47.0, "model": 4, "fit_error_pct": 2.0}')
    extra = [str(cal) if a == "CAL" else a for a in extra]
    assert main(["fuse", str(walk["csv"]), *extra, "--mag-calibration", "live"]) != 0
    assert message in capsys.readouterr().err
