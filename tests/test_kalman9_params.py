"""kalman9's own parameters: its accelerometer floor and motion variance leave kalman6 alone (and the reverse), in Python and compiled; its motion variance (off by default) holds a walking phone's tilt and offset, and a lock keeps its tilt; the phone grid offers only points the studio ships."""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np
import pytest

from benchmarks import phone_cv
from studio.fusion import KalmanParams
from studio.fusion.kalman import Kalman6, Kalman9
from studio.fusion.kalman_mag import heading_agrees, predicted_heading_var
from tests.test_fusion_algorithms import _linear_burst, synth


@pytest.fixture(scope="module")
def tumbling() -> dict:
    d = synth(25.0, seed=5, rest_s=2.0)
    _linear_burst(d, 12.0, 1.5, 0.1)  # a push, so that the motion measure is not 0 (accel_motion_inflation_9d)
    return d


def _run(cls, d, params, compiled):
    return cls("Android", params=params, compiled=compiled).update_batch(d["t"], d["acc"], d["gyr"], d["mag"]).quat_wxyz


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("field9, field6, value", [("accel_noise_9d_g", "accel_noise_g", 0.1),
                                                   ("accel_motion_inflation_9d", "offset_motion_g", 100.0)])
def test_each_filter_reads_its_own_accelerometer_floor_and_motion_variance(tumbling, compiled, field9, field6, value):
    base = KalmanParams()
    nine, six = replace(base, **{field9: value}), replace(base, **{field6: value})
    # the other filter's field changes nothing
    np.testing.assert_array_equal(_run(Kalman6, tumbling, nine, compiled), _run(Kalman6, tumbling, base, compiled))
    np.testing.assert_array_equal(_run(Kalman9, tumbling, six, compiled), _run(Kalman9, tumbling, base, compiled))
    # its own does: a slower tilt correction moves the estimate
    assert np.nanmax(np.abs(_run(Kalman9, tumbling, nine, compiled) - _run(Kalman9, tumbling, base, compiled))) > 1e-4
    assert np.nanmax(np.abs(_run(Kalman6, tumbling, six, compiled) - _run(Kalman6, tumbling, base, compiled))) > 1e-4


def test_kalman9s_motion_variance_holds_a_walking_phones_tilt_and_offset(tyrex_walk):
    # a phone in a back pocket, walking: its tilt reads a degree or two off for seconds, and the tilt rows
    # took that for a tilt error and a gyro offset (the input is Android's bias-compensated gyro: the true
    # offset is about 0). Without the motion variance (the default: BROAD's hand-moved trials lose more
    # than the walks gain, docs/fusion.md) the offset walks to 1.3 °/s and kalman9 scores 6.3° (tilt 2.35°)
    # against VQF 9D's 4.0° (1.97°); with accel_motion_inflation_9d 1, 3.5° (1.68°), the offset within 0.75 °/s
    from benchmarks import tyrex

    walk = tyrex_walk("Jakob_Nexus5_NoDist_BackPocket")[1]
    vqf = tyrex.score(tyrex.run_vqf(walk, None)["vqf9d"], walk, six_d=False)  # the independent oracle
    params = replace(KalmanParams(), accel_motion_inflation_9d=1.0, mag_noise_deg=28.0, mag_ref_tau_s=9.0)
    q, offset_dps = tyrex.run_studio("kalman9", walk, params)
    mine = tyrex.score(q, walk, six_d=False)
    assert mine["error"] < vqf["error"] and mine["tilt"] < vqf["tilt"]
    assert np.nanmax(np.abs(offset_dps)) < 0.9
    q, offset_dps = tyrex.run_studio("kalman9", walk)
    former = tyrex.score(q, walk, six_d=False)
    assert former["error"] > 1.3 * vqf["error"] and former["tilt"] > vqf["tilt"]
    assert np.nanmax(np.abs(offset_dps)) > 1.2


def test_a_lock_keeps_kalman9s_tilt_on_a_walking_phone(tyrex_walk):
    # a new magnetic calibration re-locks the heading to the eCompass; the tilt it had from one period's
    # reading of a walking phone was 4–7° off for the next 10 s (against ≈ 1.9° without the lock)
    from benchmarks import tyrex
    from studio.fusion.frames import enu_quat_from_frame_np

    walk = tyrex_walk("Jakob_Nexus5_NoDist_BackPocket")[1]
    t = walk["t_s"]
    q_ref, ok, _ = tyrex.reference_at(walk)  # the motion capture
    tilt = {True: [], False: []}
    for lock_s in (20.0, 30.0, 40.0):
        row = int(np.searchsorted(t, t[0] + lock_s))
        after = ok & (t >= t[row]) & (t < t[row] + 10.0)
        for locked in tilt:
            res = Kalman9("Android").update_batch(t, walk["accel_g"], walk["gyro_dps"], walk["mag_ut"],
                                                  relock_rows=[row] if locked else None)
            q = enu_quat_from_frame_np("Android", res.quat_wxyz)
            tilt[locked].append(tyrex.tilt_deg(q[after], q_ref[after]).mean())
    assert np.mean(tilt[True]) < np.mean(tilt[False]) + 1.0


def test_the_predicted_heading_variance_is_the_predict_step():
    # oracle: the predict written as matrices, F = [[I, −M·T], [0, I]], P' = F·P·Fᵀ + Q
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 6))
    P = a @ a.T
    M = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    T, q = 0.025, 3e-6
    F = np.eye(6)
    F[0:3, 3:6] = -M * T
    want = (F @ P @ F.T)[2, 2] + q * T
    assert predicted_heading_var(P, tuple(M[2]), T, q) == pytest.approx(want, rel=1e-12)
    # and the check against it: 3 σ of σ² = noise² + prior
    s = math.sqrt(math.radians(24.0) ** 2 + want)
    assert heading_agrees(2.99 * s, want, 24.0, 3.0) and not heading_agrees(3.01 * s, want, 24.0, 3.0)
    assert heading_agrees(-math.pi, want, 24.0, 0.0)  # 0: off


def test_the_phone_grid_offers_only_points_the_studio_ships():
    names = {f.name for f in fields(KalmanParams)}
    base = KalmanParams()
    for alg, grid in phone_cv.GRIDS.items():
        assert all(set(point) <= names for point in grid)
        pts = [replace(base, **point) for point in grid]
        assert base in pts  # the shipped defaults are a point: the folds can pick what ships
        assert len(set(pts)) == len(pts)
    # kalman9's points vary only what kalman9 alone reads (or kalman6 would ship another value)
    assert all("accel_noise_g" not in point and "offset_motion_g" not in point for point in phone_cv.GRIDS["kalman9"])
    assert all(p.mag_innovation_sigmas >= 0.0 and p.accel_noise_9d_g > 0.0 for p in
               (replace(base, **point) for point in phone_cv.GRIDS["kalman9"]))
