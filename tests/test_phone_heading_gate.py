"""kalman9's heading after a magnetic coast: a field back whose heading disagrees with the filter's counts as disturbed (tyrex, and an escape when the filter is the one that is wrong)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from benchmarks import tyrex
from studio.fusion import KalmanParams, make_estimator
from studio.fusion.frames import enu_quat_from_frame_np
from studio.rotations import quat_from_rotvec, quat_mul
from studio.samples import Sample
from tests.test_fusion_algorithms import angle_err_deg, synth

SEQUENCE = "Guillaume_Nexus5_Dist_Phoning"  # the disturbed building: the heading coasts from the start
CUT_S = 50.0


@pytest.fixture(scope="module")
def phoning(tyrex_walk) -> dict:
    seq = tyrex_walk(SEQUENCE)[1]
    return tyrex.first_seconds(seq, CUT_S)


def _errors(seq: dict, params: KalmanParams, compiled: bool):
    est = make_estimator("kalman9", "Android", params=params, compiled=compiled)
    res = est.update_batch(seq["t_s"], seq["accel_g"], seq["gyro_dps"], seq["mag_ut"])
    q = enu_quat_from_frame_np("Android", res.quat_wxyz)
    q_ref, ok, t_ref = tyrex.reference_at(seq)
    turn = np.repeat(tyrex._about_up(-tyrex.DECLINATION_RAD), len(q), axis=0)  # the data's declination
    err = tyrex.angle_deg(tyrex.quat_mul_np(turn, q), q_ref)  # against the motion capture (the oracle)
    return res, err, ok & (t_ref > 27.0) & (t_ref < 45.0)


def test_a_field_swept_through_after_a_coast_does_not_turn_the_heading(phoning):
    # 25 s into the walk, 18 s into a coast, the field sweeps from 15 µT to 52 µT and passes the |B| and
    # dip gate for two periods with a heading innovation of −150°: the 24° noise let each period turn the
    # heading 5°, and the heading stayed off for the next 20 s (mean error over 27–45 s: 32.9° with the
    # shipped defaults otherwise). With the innovation checked against its σ (≈ 25°) those periods
    # count as disturbed: 4.2°
    p = KalmanParams()
    assert p.mag_innovation_sigmas == 3.0
    res, err, window = _errors(phoning, p, compiled=True)
    assert err[window].mean() < 8.0
    assert any("points more than 3 σ away from the heading" in r for r in res.mag_status.reason)
    _, off, _ = _errors(phoning, replace(p, mag_innovation_sigmas=0.0), compiled=True)
    assert off[window].mean() > 20.0
    # the Python filter judges alike (the compiled kernel is checked against it)
    slow, _, _ = _errors(phoning, p, compiled=False)
    np.testing.assert_allclose(res.quat_wxyz, slow.quat_wxyz, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(res.mag_status.reason, slow.mag_status.reason)


def test_a_heading_that_is_really_wrong_is_still_corrected():
    # a board whose heading estimate is 120° off when a disturbance ends: the returning field (the true
    # one) disagrees with it, and this time it is the filter that is wrong. The field holds while the
    # board turns, so after mag_new_field_s it becomes the reference and the heading is corrected from
    # it again, at the filter's usual pace (without the check: 19° at 50 s, 7° at 85 s)
    p = KalmanParams()
    d = synth(90.0, seed=3, rest_s=0.0)
    d["mag"][(d["t"] > 10.0) & (d["t"] < 12.0)] *= 1.4  # a magnet: the heading coasts
    est = make_estimator("kalman9", "Android", params=p)
    q = np.full((len(d["t"]), 4), np.nan)
    reasons = {}
    for i, t in enumerate(d["t"].tolist()):
        if i > 0 and d["t"][i - 1] < 11.0 <= t:  # the estimate turned 120° about the vertical (ENU)
            est.core.q = quat_mul(quat_from_rotvec(0.0, 0.0, math.radians(120.0)), est.core.q)
        o = est.update(Sample(t_s=t, accel_g=tuple(d["acc"][i]), gyro_dps=tuple(d["gyr"][i]), mag_ut=tuple(d["mag"][i])))
        if o is not None:
            q[i] = enu_quat_from_frame_np("Android", np.array([o.quat_wxyz]))[0]
            reasons[round(t, 2)] = o.mag_status.reason
    err = angle_err_deg(q, d["q"])
    t = d["t"]
    assert np.nanmin(err[(t > 12.5) & (t < 12.0 + p.mag_new_field_s - 2.0)]) > 90.0  # held: the field disagrees
    assert "points more than 3 σ away from the heading" in reasons[13.0]
    assert np.nanmax(err[t > 80.0]) < 15.0
