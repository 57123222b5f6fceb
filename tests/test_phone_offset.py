"""kalman6's gyro offset on a real phone walk (tyrex) and under linear acceleration: it stays near the true ≈ 0, the heading holds, the bound is reported."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks import tyrex
from studio.fusion import KalmanParams, make_estimator
from studio.samples import Sample
from tests.test_fusion_algorithms import synth

SEQUENCE = "Jakob_Nexus5_NoDist_Texting"


@pytest.fixture(scope="module")
def texting(tyrex_walk) -> dict:
    return tyrex_walk(SEQUENCE)[1]


@pytest.mark.parametrize("params", [KalmanParams(), KalmanParams(init_offset_dps=0.05)], ids=["defaults", "narrow prior"])
def test_kalman6_offset_stays_near_zero_and_heading_holds_on_a_walk(texting, params):
    # the input is Android's bias-compensated gyro: the true offset is about 0. The offset about z is
    # the one tilt barely sees (the phone is held within ~10° of flat), and it used to walk to 2 °/s;
    # the tilt rows' gain map holds it with the shipped prior on the offset, as with the phone protocol's pick
    q, offset_dps = tyrex.run_studio("kalman6", texting, params)
    assert np.nanmax(np.abs(offset_dps)) < 1.0
    mine = tyrex.score(q, texting, six_d=True)
    vqf = tyrex.score(tyrex.run_vqf(texting, None)["vqf6d"], texting, six_d=True)  # the independent oracle
    # one heading offset fitted over the window for both; before the fix kalman6 scored 63.5° to VQF's 2.8°
    assert mine["error"] < 1.5 * vqf["error"]
    assert mine["tilt"] < 1.5 * vqf["tilt"]


def test_the_offset_bound_holds_and_says_why():
    # a board standing still on its edge (z horizontal, where tilt sees it) whose gyro reads 10 °/s about
    # z: the tilt corrections drive the estimate to the ±7 °/s bound, where it is held, and the state
    # says so; a 2 °/s offset is learnt within the bound
    for reading_dps, held in ((10.0, True), (2.0, False)):
        est = make_estimator("kalman6", "Android", params=KalmanParams(init_offset_dps=5.0))
        last = None
        for k in range(40 * 60):
            last = est.update(Sample(t_s=k / 40.0, accel_g=(1.0, 0.0, 0.0), gyro_dps=(0.0, 0.0, reading_dps))) or last
        reason = last.kalman.offset_limit_reason
        if held:
            assert math.isclose(last.gyro_offset_dps[2], 7.0) and "±7 °/s" in reason and "axis z" in reason
        else:
            assert reason == "" and abs(last.gyro_offset_dps[2] - 2.0) < 0.1


def test_a_mapped_gain_leaves_the_unobservable_part_alone_and_keeps_the_joseph_covariance():
    # the derivation: K' = M·K with K = P·Hᵀ·S⁻¹, x = K'·z, P = (I − K'H)·P·(I − K'H)ᵀ + K'·R·K'ᵀ (numpy)
    from studio.fusion.error_state import ErrorStateFilter

    rng = np.random.default_rng(5)
    A = rng.normal(size=(6, 6))
    P0 = A @ A.T * 1e-4 + np.eye(6) * 1e-6
    v = rng.normal(size=3)
    v /= np.linalg.norm(v)
    M = np.eye(6)
    M[2, 2] = 0.0
    M[3:6, 3:6] -= np.outer(v, v)
    z, r_var = [0.01, -0.02], [1e-4, 2e-4]
    kf = ErrorStateFilter(6)
    kf.reset(P0.copy())
    kf.update((0, 1), z, r_var, ((0, 1), M))
    H = np.eye(6)[:2]
    K = M @ P0 @ H.T @ np.linalg.inv(H @ P0 @ H.T + np.diag(r_var))
    I_KH = np.eye(6) - K @ H
    assert np.allclose(kf.x, K @ z, rtol=1e-12, atol=1e-18)
    assert np.allclose(kf.P, I_KH @ P0 @ I_KH.T + K @ np.diag(r_var) @ K.T, rtol=1e-12, atol=1e-20)
    assert kf.x[2] == 0.0 and abs(kf.x[3:6] @ v) < 1e-18


def carried(d: dict) -> np.ndarray:
    """The synthetic board's accelerometer readings (g) as if carried: a 2 Hz bounce of 0.2 g and slow 0.1 g
    sways in the world frame."""
    t = d["t"]
    push_g = np.column_stack([0.1 * np.sin(2 * np.pi * 0.3 * t), 0.1 * np.cos(2 * np.pi * 0.23 * t),
                              0.2 * np.sin(2 * np.pi * 2.0 * t)])
    return d["acc"] + np.einsum("nij,nj->ni", d["m"], push_g)


def test_linear_acceleration_does_not_teach_kalman6_an_offset():
    # a board tumbling with a true offset of 0 and never at rest, carried: a 2 Hz bounce of 0.2 g and slow
    # 0.1 g sways in the world frame. Linear acceleration reads as a tilt error for seconds; without the
    # motion share (offset_motion_g 0) the tilt rows drive the offset estimate to ≈ 3.6 °/s, with it the
    # estimate stays within hundredths of a °/s. The truth (0) is the oracle.
    d = synth(60.0, seed=3, bias_dps=(0.0, 0.0, 0.0), rest_s=0.0)
    t = d["t"]
    acc = carried(d)
    worst = {}
    for motion_g in (KalmanParams().offset_motion_g, 0.0):
        est = make_estimator("kalman6", "Android", params=KalmanParams(offset_motion_g=motion_g))
        worst[motion_g] = np.nanmax(np.abs(est.update_batch(t, acc, d["gyr"], d["mag"]).gyro_offset_dps))
    assert KalmanParams().offset_motion_g > 0.0
    assert worst[KalmanParams().offset_motion_g] < 0.1 and worst[0.0] > 1.0


def test_an_offset_that_is_there_is_still_learnt_in_motion():
    # the same carried bounce and sways, never at rest, over a gyro that really reads 1 °/s about board x.
    # The motion share alone leaves a walk ≈ 1/800 of the tilt rows' offset correction, so the estimate
    # barely moves in 3 minutes (error 0.94 °/s of the 1 °/s at the end); offset_motion_min_share keeps
    # learning it, slowly (0.85 °/s). The truth (the synthetic offset) is the oracle
    bias = np.array([1.0, 0.0, 0.0])
    d = synth(180.0, seed=3, bias_dps=tuple(bias), rest_s=0.0)
    t = d["t"]
    acc = carried(d)
    last_20_s = t > t[-1] - 20.0
    err = {}
    for floor in (KalmanParams().offset_motion_min_share, 0.0):
        est = make_estimator("kalman6", "Android", params=KalmanParams(offset_motion_min_share=floor))
        b = est.update_batch(t, acc, d["gyr"], d["mag"]).gyro_offset_dps
        err[floor] = float(np.mean(np.linalg.norm(b[last_20_s] - bias, axis=1)))
    assert KalmanParams().offset_motion_min_share > 0.0
    assert err[0.0] > 0.93 and err[KalmanParams().offset_motion_min_share] < 0.9


def test_the_motion_floor_is_a_share():
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="offset_motion_min_share"):
            KalmanParams(offset_motion_min_share=bad)


def test_kalman6s_slower_tilt_with_a_larger_floor_beats_vqf_on_a_walk_where_the_former_pair_trailed(tyrex_walk):
    # accel_noise_g 0.015 with offset_motion_min_share 0.0075 (phone_cv's pick in 12 of 13 folds) against the
    # former 0.0075 / 0.005: on Jakob_Nexus5_NoDist_AR (held in front, 128 s) the slower tilt follows the walk's
    # accelerations less and the larger floor still learns the offset: 2.92° against 3.15° before, VQF 6D 3.02°.
    # VQF 6D on the same samples and the motion-capture truth are the oracles
    # The filter's own pose: the output tilt stage (tilt_stage_6d_s) is off in both, as it was when this was chosen
    # (with it the shipped pose scores 3.017° here: the stage costs the hand-held modes a little; docs/fusion.md)
    seq = tyrex_walk("Jakob_Nexus5_NoDist_AR")[1]
    vqf = tyrex.score(tyrex.run_vqf(seq, None)["vqf6d"], seq, six_d=True)["error"]
    shipped = KalmanParams(tilt_stage_6d_s=0.0)
    former = KalmanParams(accel_noise_g=0.0075, offset_motion_min_share=0.005, tilt_stage_6d_s=0.0)
    err = {p: tyrex.score(tyrex.run_studio("kalman6", seq, p)[0], seq, six_d=True)["error"]
           for p in (shipped, former)}
    assert err[shipped] <= vqf < err[former]
