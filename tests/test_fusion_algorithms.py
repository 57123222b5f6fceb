"""Fusion algorithms on synthetic motion with known truth: tracking, gyro offset, disturbance rejection,
NaN/inf screening, variable rates and missing sensors, and the batch path equal to the live one."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio.fusion import ALGORITHMS, FRAMES, ReferenceParams, canonical_algorithm, make_estimator
from studio.fusion.altitude import pressure_altitude_m
from studio.fusion.frames import enu_quat_from_frame
from studio.samples import Sample
from tests.rotation_oracle import angle_deg, global_to_device, wxyz

EARTH_UT = np.array([0.0, 20.0, -40.0])  # ENU: north and down components


def synth(duration_s=60.0, rate_hz=100.0, seed=0, bias_dps=(0.8, -0.5, 0.3), rest_s=5.0, jitter=0.0,
          omega=None):
    """Truth (board → ENU quaternions) and board-axis sensor readings for a smooth tumbling motion."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * rate_hz)
    dt = np.full(n, 1.0 / rate_hz) * (1 + jitter * rng.uniform(-1, 1, n))
    dt[0] = 0.0
    t = np.cumsum(dt)
    if omega is None:
        w = np.column_stack([40 * np.sin(0.5 * t), 30 * np.sin(0.31 * t + 1), 60 * np.sin(0.17 * t + 2)])
    else:
        w = omega(t)
    w[t < rest_s] = 0.0
    # the truth is scipy's: each step turns the board by ω·dt about its own axes (right-multiplied)
    inc = Rotation.from_rotvec(np.radians(w) * dt[:, None])
    poses = [Rotation.identity()]
    for i in range(1, n):
        poses.append(poses[-1] * inc[i])
    truth = Rotation.concatenate(poses)
    q = wxyz(truth)
    m = np.swapaxes(truth.as_matrix(), 1, 2)  # ENU → board
    acc = np.einsum("nij,j->ni", m, [0.0, 0.0, 1.0]) + rng.normal(0, 0.003, (n, 3))
    mag = np.einsum("nij,j->ni", m, EARTH_UT) + rng.normal(0, 0.3, (n, 3))
    gyr = w + np.asarray(bias_dps) + rng.normal(0, 0.1, (n, 3))
    return {"t": t, "q": q, "acc": acc, "gyr": gyr, "mag": mag, "m": m}


def angle_err_deg(q_est, q_true):
    """Per row, the angle (degrees) between estimate and truth (scipy's); NaN before the estimate exists."""
    return angle_deg(q_est, q_true)


def run_live(alg, d, frame="Android", **kw):
    est = make_estimator(alg, frame, **kw)
    out = np.full((len(d["t"]), 4), np.nan)
    last = None
    for i in range(len(d["t"])):
        o = est.update(Sample(t_s=float(d["t"][i]), accel_g=tuple(d["acc"][i]), gyro_dps=tuple(d["gyr"][i]),
                              mag_ut=tuple(d["mag"][i])))
        if o is not None:
            out[i] = enu_quat_from_frame(frame, o.quat_wxyz)
            last = o
    return est, out, last


def test_aliases_and_names():
    # the studio's filters go by their own names; NXP's names are NXP's algorithms (studio.fusion.nxp_v7), #31
    assert canonical_algorithm("KALMAN9") == "kalman9"
    assert canonical_algorithm("kalman6") == "kalman6"
    assert canonical_algorithm("ecompass") == "ecompass"
    assert canonical_algorithm("tilt") == "tilt" and canonical_algorithm("compass2d") == "compass2d"
    assert canonical_algorithm("gyro") == "gyro" and canonical_algorithm("altitude") == "altitude"
    for nxp_name, code in (("Q9", "Q9"), ("q6ag", "Q6AG"), ("Q6MA", "Q6MA"), ("Q3", "Q3"), ("Q3M", "Q3M"),
                           ("Q3G", "Q3G"), ("9DOF_GBY_KALMAN", "Q9")):
        assert canonical_algorithm(nxp_name) == code  # NXP's own algorithm, not a studio filter's alias
    with pytest.raises(ValueError):
        canonical_algorithm("madgwick")
    with pytest.raises(ValueError):
        make_estimator("kalman9", "ENU")
    for name in ALGORITHMS:
        est = make_estimator(name, "win8")
        assert est.name == name and est.frame == "Win8"


def test_kalman9_tracks_tumbling_motion_and_learns_gyro_offset():
    d = synth(90.0)
    est = make_estimator("kalman9", "Android")
    res = est.update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    err = angle_err_deg(res.quat_wxyz, d["q"])
    assert np.isnan(err[0])  # nothing before the first fusion period closes
    assert np.nanmax(err[d["t"] > 10]) < 3.0
    assert np.sqrt(np.nanmean(err[d["t"] > 10] ** 2)) < 1.2
    assert np.allclose(res.gyro_offset_dps[-1], (0.8, -0.5, 0.3), atol=0.1)
    # a gyro-only integrator drifts with the uncorrected offset
    g = make_estimator("gyro", "Android").update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    assert angle_err_deg(g.quat_wxyz, d["q"])[-1] > 20


def test_kalman6_tilt_is_absolute_heading_relative():
    d = synth(60.0)
    res = make_estimator("kalman6", "Android").update_batch(d["t"], d["acc"], d["gyr"], None)
    q = res.quat_wxyz
    # inclination error: angle between estimated and true "up" in board axes
    up_est = global_to_device(np.nan_to_num(q, nan=0.0) + [[1e-12, 0, 0, 0]])[:, :, 2]
    up_true = d["m"][:, :, 2]
    inc = np.degrees(np.arccos(np.clip(np.sum(up_est * up_true, axis=1), -1, 1)))
    assert np.max(inc[d["t"] > 10]) < 2.5
    assert res.gyro_offset_dps is not None


@pytest.mark.parametrize("alg", ["kalman9", "kalman6"])
@pytest.mark.parametrize("frame", FRAMES)
def test_batch_equals_live(alg, frame):
    d = synth(12.0, seed=3, jitter=0.3, rest_s=2.0)
    d["mag"][::3] = np.nan  # magnetometer at a third of the rate
    d["gyr"][5::7] = np.nan  # some samples without gyro
    est_live, live, last = run_live(alg, d, frame)
    est = make_estimator(alg, frame)
    res = est.update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    batch = np.array([enu_quat_from_frame(frame, tuple(r)) for r in res.quat_wxyz])
    assert np.array_equal(np.isnan(live[:, 0]), np.isnan(batch[:, 0]))
    ok = ~np.isnan(live[:, 0])
    assert ok.sum() > 0.9 * len(ok)
    assert np.abs(live[ok] - batch[ok]).max() < 1e-9
    assert np.allclose(res.gyro_offset_dps[-1], last.gyro_offset_dps, atol=1e-9)
    assert res.angles_deg[-1] == pytest.approx((last.roll_deg, last.pitch_deg, last.yaw_deg, last.compass_deg),
                                               abs=1e-6)
    # after a batch, live updates continue from the same state
    s = Sample(t_s=float(d["t"][-1] + 0.01), accel_g=tuple(d["acc"][-1]), gyro_dps=tuple(d["gyr"][-2]),
               mag_ut=tuple(d["mag"][-2]))
    a, b = est_live.update(s), est.update(s)
    assert np.allclose(a.quat_wxyz, b.quat_wxyz, atol=1e-9)


def _linear_burst(d, start_s, dur_s, g):
    m = (d["t"] > start_s) & (d["t"] < start_s + dur_s)
    d["acc"][m] += np.einsum("nij,j->ni", d["m"][m], [g, 0.0, 0.0])  # along ENU east, in board axes
    return m


def test_linear_acceleration_does_not_tilt_the_kalman_filter():
    d = synth(40.0, seed=1)
    m = _linear_burst(d, 20.0, 1.5, 0.6)
    res = make_estimator("kalman9", "Android").update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    err = angle_err_deg(res.quat_wxyz, d["q"])
    tilt = make_estimator("tilt", "Android", ).update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    # 0.6 g for 1.5 s (a hard shove): the filter leans by under 4°, less than VQF on the same samples (6°)
    assert np.nanmax(err[m]) < 4.0
    assert np.sqrt(np.nanmean(err[m] ** 2)) < 2.5
    vqf = make_estimator("vqf", "Android", params=ReferenceParams(sample_rate_hz=100.0))
    err_vqf = angle_err_deg(vqf.update_batch(d["t"], d["acc"], d["gyr"], d["mag"]).quat_wxyz, d["q"])
    assert np.nanmax(err[m]) < np.nanmax(err_vqf[m])
    after = (d["t"] > 21.5) & (d["t"] < 30)  # and it comes back upright no slower than VQF
    assert np.nanmax(err[after]) < np.nanmax(err_vqf[after])
    # the plain accelerometer tilt swings by tens of degrees (atan 0.6 = 31°, low-passed)
    up_t = global_to_device(tilt.quat_wxyz)[:, :, 2]
    inc = np.degrees(np.arccos(np.clip(np.sum(up_t * d["m"][:, :, 2], axis=1), -1, 1)))
    assert inc[m].max() > 10.0


def test_magnetic_disturbance_is_detected_coasted_and_recovered():
    d = synth(70.0, seed=2)
    dist = (d["t"] > 30) & (d["t"] < 40)
    d["mag"][dist] += [35.0, -20.0, 10.0]  # a magnet near the board (body-fixed offset)
    est, q, last = run_live("kalman9", d)
    err = angle_err_deg(q, d["q"])
    assert np.nanmax(err[dist]) < 3.0
    assert np.nanmax(err[d["t"] > 45]) < 3.0
    # the flag was raised during the disturbance and is down at the end
    flags = []
    est2 = make_estimator("kalman9", "Android")
    for i in range(len(d["t"])):
        o = est2.update(Sample(t_s=float(d["t"][i]), accel_g=tuple(d["acc"][i]), gyro_dps=tuple(d["gyr"][i]),
                               mag_ut=tuple(d["mag"][i])))
        if o is not None and 31 < d["t"][i] < 39:
            flags.append(o.mag_status.disturbed)
    assert np.mean(flags) > 0.9
    assert last.mag_status.disturbed is False
    assert last.mag_status.reference_field_ut == pytest.approx(math.hypot(20, 40), rel=0.03)
    assert last.mag_status.reference_dip_deg == pytest.approx(math.degrees(math.atan2(40, 20)), abs=1.5)
    # the eCompass, which has no gyro to coast on, is pulled off
    e = make_estimator("ecompass", "Android").update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    assert np.nanmax(angle_err_deg(e.quat_wxyz, d["q"])[dist]) > 10


def test_a_new_steady_field_becomes_the_reference():
    d = synth(80.0, seed=4)
    later = d["t"] > 30
    # the board moved to a place with a different earth-like field (same direction, 30 % stronger)
    d["mag"][later] *= 1.3
    est, q, last = run_live("kalman9", d)
    assert last.mag_status.disturbed is False
    assert last.mag_status.reference_field_ut == pytest.approx(1.3 * math.hypot(20, 40), rel=0.05)
    assert np.nanmax(angle_err_deg(q, d["q"])[d["t"] > 60]) < 3.0


def test_a_field_steady_only_at_rest_is_not_adopted():
    # the board lies still from 20 s on, next to a magnet that adds a constant field (body-fixed, still):
    # |B| and dip stay steady, but only while nothing turns, so it is not a new place's field (VQF's rule)
    d = synth(70.0, seed=4, omega=lambda t: np.column_stack([40 * np.sin(0.5 * t), 30 * np.sin(0.31 * t + 1),
                                                             60 * np.sin(0.17 * t + 2)]) * (t < 20)[:, None])
    still = d["t"] > 20
    d["mag"][still] += [25.0, -15.0, 10.0]
    est, q, last = run_live("kalman9", d)
    # 50 s still in the new field, far beyond mag_new_field_s (20 s): still coasting on the learned field
    assert last.mag_status.disturbed is True
    assert last.mag_status.reference_field_ut == pytest.approx(math.hypot(20, 40), rel=0.05)
    assert np.nanmax(angle_err_deg(q, d["q"])[still]) < 3.0
    # the same numbers while turning: the new field is adopted once it has been steady for 20 s of rotation
    d2 = synth(70.0, seed=4)
    d2["mag"][d2["t"] > 20] *= 1.3
    _, _, last2 = run_live("kalman9", d2)
    assert last2.mag_status.disturbed is False
    assert last2.mag_status.reference_field_ut == pytest.approx(1.3 * math.hypot(20, 40), rel=0.05)


def test_non_finite_inputs_are_skipped_and_counted():
    d = synth(20.0, seed=5)
    nan_times = sum(1 for i in range(len(d["t"])) if i % 40 == 25)
    for alg in ALGORITHMS:
        est = make_estimator(alg, "NED")
        outs = []
        for i in range(len(d["t"])):
            acc, gyr, mag = tuple(d["acc"][i]), tuple(d["gyr"][i]), tuple(d["mag"][i])
            t = float(d["t"][i])
            k = i % 40
            if k == 3:
                acc = (math.nan, 0.0, 1.0)
            elif k == 10:
                gyr = (math.inf, 0.0, 0.0)
            elif k == 17:
                mag = (0.0, -math.inf, math.nan)
            elif k == 25:
                t = math.nan
            p = math.nan if k == 30 else 101325.0 - float(d["t"][i])
            o = est.update(Sample(t_s=t, accel_g=acc, gyro_dps=gyr, mag_ut=mag, pressure_pa=p, temperature_c=20.0))
            if o is not None:
                outs.append(o)
        assert outs, alg
        for o in outs:
            assert all(math.isfinite(c) for c in o.quat_wxyz), alg
            assert all(math.isfinite(v) for v in (o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg)), alg
        assert est.dropped["time"] > 0, alg
        assert est.dropped["time"] == nan_times, alg  # every NaN time counted once, nothing else taken for one
        assert est.skipped >= est.dropped["time"] + 1, alg


@pytest.mark.parametrize("alg", ["kalman9", "kalman6", "vqf", "fusion"])
def test_the_batch_path_counts_what_the_live_path_counts(alg):
    # rows with a NaN time and a non-finite reading together: the live path counts both, so must the batch
    d = synth(20.0, seed=5)
    acc, gyr, mag, t = d["acc"].copy(), d["gyr"].copy(), d["mag"].copy(), d["t"].copy()
    n = len(t)
    acc[3::40] = (math.inf, 0.0, 1.0)
    gyr[10::40, 0] = math.nan
    mag[17::40] = (0.0, -math.inf, math.nan)
    t[25::40] = math.nan
    acc[25::80] = (math.nan, math.inf, 0.0)  # on rows whose time is NaN too
    t[300] = t[299] - 0.02  # a step backwards
    t[600:] += 2.0  # a gap
    live = make_estimator(alg, "NED")
    for i in range(n):
        live.update(Sample(t_s=float(t[i]), accel_g=tuple(acc[i]), gyro_dps=tuple(gyr[i]), mag_ut=tuple(mag[i])))
    batch = make_estimator(alg, "NED")
    batch.update_batch(t, acc, gyr, mag)
    assert batch.dropped == live.dropped, alg
    assert (batch.clock.backwards, batch.clock.gaps) == (live.clock.backwards, live.clock.gaps) == (1, 1), alg


def test_variable_rates_and_separate_sensors():
    d = synth(60.0, seed=6, jitter=0.5)
    n = len(d["t"])
    est = make_estimator("kalman9", "Android")
    out = np.full((n, 4), np.nan)
    for i in range(n):
        # mag at a quarter of the rate in its own samples, accel on even rows, gyro on every row
        if i % 4 == 1:
            s = Sample(t_s=float(d["t"][i]), mag_ut=tuple(d["mag"][i]), gyro_dps=tuple(d["gyr"][i]))
        elif i % 2 == 0:
            s = Sample(t_s=float(d["t"][i]), accel_g=tuple(d["acc"][i]), gyro_dps=tuple(d["gyr"][i]))
        else:
            s = Sample(t_s=float(d["t"][i]), gyro_dps=tuple(d["gyr"][i]))
        o = est.update(s)
        if o is not None:
            out[i] = o.quat_wxyz
    err = angle_err_deg(out, d["q"])
    assert np.nanmax(err[d["t"] > 10]) < 3.0


def test_gaps_are_clamped_not_integrated_on_a_stale_rate():
    est = make_estimator("gyro", "Android")
    est.update(Sample(t_s=0.0, gyro_dps=(0.0, 0.0, 90.0)))
    o = est.update(Sample(t_s=100.0, gyro_dps=(0.0, 0.0, 90.0)))  # a 100 s hole
    assert est.clock.gaps == 1
    assert 360 - o.yaw_deg == pytest.approx(90 * 0.2, abs=1e-6)  # clamped to max_dt_s = 0.2 s


def test_gyro_integrator_turns_by_rate_times_time():
    est = make_estimator("gyro", "NED")
    o = None
    for i in range(101):
        o = est.update(Sample(t_s=i * 0.01, gyro_dps=(0.0, 0.0, 90.0)))  # about board z (up): anticlockwise
    assert o.yaw_deg == pytest.approx(270.0, abs=1e-6)  # NED yaw is clockwise about down


def _step_response(alg, tau, step_deg, steps):
    est = make_estimator(alg, "NED")
    ang = math.radians(step_deg)
    if alg == "tilt":
        a0, a1, m0, m1 = (0, 0, 1), (0, math.sin(ang), math.cos(ang)), None, None
    else:
        a0 = a1 = (0, 0, 1)
        m0, m1 = (0, 20, -40), (20 * math.sin(ang), 20 * math.cos(ang), -40)
    est.update(Sample(t_s=0.0, accel_g=a0, mag_ut=m0))
    o = None
    for i in range(1, steps + 1):
        o = est.update(Sample(t_s=i * 0.01, accel_g=a1, mag_ut=m1))
    moved = max(abs(o.roll_deg), abs(o.pitch_deg)) if alg == "tilt" else (360 - o.yaw_deg) % 360 if o.yaw_deg > 180 else o.yaw_deg
    return abs(moved) / step_deg


@pytest.mark.parametrize("alg,tau", [("tilt", 1.0), ("ecompass", 7.0), ("compass2d", 7.0)])
def test_orientation_low_pass_time_constant(alg, tau):
    # a tiny step is smoothed exponentially with NXP's time constant
    assert _step_response(alg, tau, 0.02, int(tau * 100)) == pytest.approx(1 - math.exp(-1), rel=0.05)
    # a large rotation passes much faster than tau (the |vector| term of NXP's coefficient)
    assert _step_response(alg, tau, 60.0, int(tau * 10)) > 0.8


def test_tilt_forces_yaw_and_compass_to_zero():
    est = make_estimator("tilt", "Android")
    o = est.update(Sample(t_s=0.0, accel_g=(0.3, 0.2, 0.9)))
    assert o.yaw_deg == 0.0 and o.compass_deg == 0.0
    assert abs(o.roll_deg) > 1 and abs(o.pitch_deg) > 1


def test_altitude_formula_and_low_pass():
    assert pressure_altitude_m(101325.0) == pytest.approx(0.0, abs=1e-9)
    assert pressure_altitude_m(89874.6) == pytest.approx(1000.0, abs=1.0)  # ISA table value
    est = make_estimator("altitude")
    o = est.update(Sample(t_s=0.0, pressure_pa=101325.0, temperature_c=20.0))
    assert o.quat_wxyz == (1.0, 0.0, 0.0, 0.0) and o.altitude_m == pytest.approx(0.0, abs=1e-9)
    for i in range(1, 151):
        o = est.update(Sample(t_s=i * 0.01, pressure_pa=89874.6, temperature_c=10.0))
    assert o.altitude_m == pytest.approx(1000 * (1 - (1 - 0.01 / 1.5) ** 150), rel=0.01)
    assert 10.0 < o.temperature_c < 20.0


def test_kalman_state_is_inspectable():
    d = synth(10.0, rest_s=10.0)
    _, _, last = run_live("kalman9", d, "NED")
    ms, ks = last.mag_status, last.kalman
    for value in (last.gyro_offset_dps, last.flags.accel_rejected, ms.disturbed, last.flags.at_rest, ks.error_deg,
                  ks.sigma_deg, ms.reference_field_ut, ms.reference_dip_deg, ms.disturbed_s, last.dropped):
        assert value is not None
    assert last.flags.at_rest is True
    # NED device axes: x = board y, y = board x, z = -board z
    assert last.gyro_offset_dps == pytest.approx((-0.5, 0.8, -0.3), abs=0.1)


def test_reset_starts_over():
    d = synth(5.0)
    est, _, _ = run_live("kalman9", d)
    est.reset()
    assert est.update(Sample(t_s=0.0, accel_g=(0, 0, 1), gyro_dps=(0, 0, 0), mag_ut=(0, 20, -40))) is None
    assert est.skipped == 0


def test_kalman_reused_step_matrices_are_right_every_period():
    """F and Q are kept between periods and rewritten in place: each step must still see the matrices
    of its own period (F = [[I, −M·T], [0, I]], diagonal Q) and unit-row measurements with positive
    variances, whatever mix of measurements came before, and the batch path must agree with the live
    one over such a mix."""
    d = synth(30.0, seed=5, rest_s=4.0)
    _linear_burst(d, 10.0, 1.5, 0.5)  # tilt rows rejected for a while
    far = (d["t"] > 15.0) & (d["t"] < 18.0)
    d["mag"][far] *= 1.6  # heading rows rejected for a while
    est = make_estimator("kalman9", "Android")
    kf = est.core.kf
    seen = []
    predict, update = kf.predict, kf.update

    def rec_predict(F, Q):
        top = F[0:3, 3:6].copy()
        rest = F.copy()
        rest[0:3, 3:6] = 0.0
        assert np.array_equal(rest, np.eye(6)) and np.all(top != 0.0)
        assert np.array_equal(Q, np.diag(np.diag(Q))) and np.all(np.diag(Q) > 0.0)
        predict(F, Q)

    def rec_update(idx, z, r_var, gain_map=None, coupling=None):
        assert len(set(idx)) == len(idx) and set(idx) <= set(range(6))
        assert len(z) == len(r_var) == len(idx) and all(v > 0.0 for v in r_var)
        seen.append(idx)
        update(idx, z, r_var, gain_map, coupling)

    kf.predict, kf.update = rec_predict, rec_update
    out = np.full((len(d["t"]), 4), np.nan)
    for i in range(len(d["t"])):
        o = est.update(Sample(t_s=float(d["t"][i]), accel_g=tuple(d["acc"][i]), gyro_dps=tuple(d["gyr"][i]),
                              mag_ut=tuple(d["mag"][i])))
        if o is not None:
            out[i] = o.quat_wxyz
    # rest + tilt + heading, tilt + heading, and periods with rows rejected all occurred
    assert {(3, 4, 5, 0, 1, 2), (0, 1, 2)} <= set(seen) and len(set(seen)) >= 3
    res = make_estimator("kalman9", "Android").update_batch(d["t"], d["acc"], d["gyr"], d["mag"])
    ok = ~np.isnan(out[:, 0])
    assert np.array_equal(ok, ~np.isnan(res.quat_wxyz[:, 0]))
    assert np.abs(res.quat_wxyz[ok] - out[ok]).max() < 1e-12


@pytest.mark.parametrize("alg", ["kalman9", "kalman6"])
def test_batch_slices_change_no_bit(alg, monkeypatch):
    """The batch path's elementwise maths runs in row slices; their edges (and a stuck clock that makes
    one fusion period longer than a slice) must not change a single output bit."""
    from studio.fusion import kalman_batch

    d = synth(30.0, rate_hz=200.0, seed=6, rest_s=2.0)
    d["t"][3000:5600] = d["t"][3000]  # the board clock stuck for 13 s: one period of 2600 rows
    d["mag"][::4] = np.nan

    def run(chunk_rows):
        monkeypatch.setattr(kalman_batch, "_CHUNK_ROWS", chunk_rows)
        return make_estimator(alg, "NED").update_batch(d["t"], d["acc"], d["gyr"], d["mag"])

    whole, sliced = run(10 ** 9), run(997)
    for a, b in ((whole.quat_wxyz, sliced.quat_wxyz), (whole.angles_deg, sliced.angles_deg),
                 (whole.gyro_offset_dps, sliced.gyro_offset_dps)):
        assert np.array_equal(a, b, equal_nan=True)
    assert np.isfinite(whole.quat_wxyz[-1]).all()


def test_kalman9_relocks_to_the_field_when_a_magnetic_calibration_arrives():
    # still board, uncalibrated readings (a large hard iron) for 10 s, then calibrated ones
    d = synth(25.0, rate_hz=100.0, seed=2, rest_s=25.0)
    raw = d["mag"] + np.array([22.0, -31.0, 45.0])
    switch = int(np.searchsorted(d["t"], 10.0))

    def run(tell):
        est = make_estimator("kalman9", "Android")
        out = np.full((len(d["t"]), 4), np.nan)
        for i in range(len(d["t"])):
            if tell and i == switch:
                est.magnetic_calibration_changed()
            mag = d["mag"][i] if i >= switch else raw[i]
            o = est.update(Sample(t_s=float(d["t"][i]), accel_g=tuple(d["acc"][i]), gyro_dps=tuple(d["gyr"][i]),
                                  mag_ut=tuple(mag)))
            if o is not None:
                out[i] = enu_quat_from_frame("Android", o.quat_wxyz)
        return est, angle_err_deg(out, d["q"])

    told, err_told = run(True)
    untold, err_untold = run(False)
    before = slice(switch - 100, switch)
    after = (d["t"] > 10.5) & (d["t"] < 20.0)
    assert err_told[before].min() > 20  # the hard iron turned the heading
    assert err_told[after].max() < 3.0  # locked to the eCompass of the calibrated field at once
    assert err_untold[after].min() > 20  # without it, the new field looks like a disturbance: coasting
    state = told.update(Sample(t_s=25.01, accel_g=tuple(d["acc"][-1]), gyro_dps=tuple(d["gyr"][-1]),
                               mag_ut=tuple(d["mag"][-1])))
    assert state.kalman.orientation_locks == 1 and not state.mag_status.disturbed
    assert np.allclose(state.gyro_offset_dps, (0.8, -0.5, 0.3), atol=0.2)  # kept across the lock
    # the filters without magnetic memory accept the call and carry on
    for name in ALGORITHMS:
        make_estimator(name, "NED").magnetic_calibration_changed()
