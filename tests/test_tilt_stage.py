"""The Kalman filters' output tilt stage (studio/fusion/tilt_stage.py) on synthetic motion, scipy's rotations as the truth."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio.fusion import KalmanParams, make_estimator
from studio.fusion.tilt_stage import TiltStage

RATE_HZ = 100.0
BODY_RATE_DPS = np.array([20.0, -15.0, 30.0])


def _wxyz(r: Rotation) -> np.ndarray:
    return np.roll(r.as_quat(), 1, axis=-1)


def _rot(q_wxyz: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.roll(q_wxyz, -1, axis=-1))


def _turning(duration_s: float):
    """A board turning at a constant body rate from a tilted start: exact truth, true gyro, clean accelerometer."""
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    start = Rotation.from_euler("xyz", [25.0, -10.0, 70.0], degrees=True)
    truth = start * Rotation.from_rotvec(np.radians(BODY_RATE_DPS)[None, :] * t[:, None])
    acc = truth.inv().apply([0.0, 0.0, 1.0])  # at rest in the world: 1 g up, seen in the board's axes
    gyr = np.tile(BODY_RATE_DPS, (len(t), 1))
    return t, truth, acc, gyr


def _tilt_deg(q_wxyz: np.ndarray, truth: Rotation) -> np.ndarray:
    """Angle between the world vertical seen in the board by the estimate and by the truth."""
    a = _rot(q_wxyz).inv().apply([0.0, 0.0, 1.0])
    b = truth.inv().apply([0.0, 0.0, 1.0])
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1)))


def _rows(stage: TiltStage, t, acc, gyr, q_filter, offset_dps=None):
    ok = np.ones(len(t), dtype=bool)
    off = np.zeros((len(t), 3)) if offset_dps is None else np.radians(offset_dps)
    return stage.rows(np.diff(t, prepend=t[0]), (acc, ok), (gyr, ok), off, q_filter)


def test_the_tilt_relaxes_to_the_truth_with_the_stated_time_constant():
    t, truth, acc, gyr = _turning(12.0)
    tau_s = 2.0
    q_filter = _wxyz(truth)
    q_filter[0] = _wxyz(Rotation.from_rotvec([math.radians(10.0), 0.0, 0.0]) * truth[0])  # the stage starts 10° off
    err = _tilt_deg(_rows(TiltStage(tau_s, 3.0, 0.0), t, acc, gyr, q_filter), truth)
    assert abs(err[0] - 10.0) < 1e-6
    # first order: 10°·exp(−t/τ), whatever the low-pass (gravity stands still in the low-pass's frame)
    for s in (1.0, 2.0, 4.0, 8.0):
        i = int(round(s * RATE_HZ))
        assert abs(err[i] - 10.0 * math.exp(-t[i] / tau_s)) < 0.01, (s, err[i])


def test_the_filters_offset_estimate_is_taken_off_the_gyro():
    t, truth, acc, gyr = _turning(6.0)
    off = np.tile([1.5, -0.8, 2.0], (len(t), 1))
    q = _wxyz(truth)
    clean = _rows(TiltStage(3.0, 3.0, 0.15), t, acc, gyr, q)
    offset = _rows(TiltStage(3.0, 3.0, 0.15), t, acc, gyr + off, q, off)
    np.testing.assert_allclose(offset, clean, atol=1e-9)
    assert np.max(_tilt_deg(clean, truth)) < 1e-6
    # not told about the offset, the strapdown frame turns away and the tilt is pulled off the truth
    blind = _rows(TiltStage(3.0, 3.0, 0.15), t, acc, gyr + off, q)
    assert np.max(_tilt_deg(blind, truth)) > 0.5


def test_the_output_keeps_the_filters_heading_and_takes_the_stages_tilt():
    t, truth, acc, gyr = _turning(20.0)
    heading = Rotation.from_rotvec(np.column_stack([np.zeros_like(t), np.zeros_like(t), np.radians(40.0 + 2.0 * t)]))
    tilt_off = Rotation.from_rotvec([math.radians(4.0), math.radians(-3.0), 0.0])
    q_filter = _wxyz(heading * tilt_off * truth)  # a filter with a heading error and a tilt error
    q_filter[0] = _wxyz(heading[0] * truth[0])  # the stage starts on the truth's tilt
    out = _rows(TiltStage(1.5, 1.5, 0.15), t, acc, gyr, q_filter)
    # out and the filter differ by a rotation about a horizontal axis only: no heading between them
    d = (_rot(out) * _rot(q_filter).inv()).as_rotvec()
    assert np.max(np.abs(d[:, 2])) < 1e-9
    # the stage's tilt is the truth's here, so the output is the truth turned by the filter's heading error alone
    e = (_rot(out) * (heading * truth).inv()).magnitude()
    assert np.degrees(np.max(e)) < 1e-5


def test_a_shaking_board_is_low_passed():
    t, truth, acc, gyr = _turning(30.0)
    shake_g = 0.3 * np.column_stack([np.sin(2 * np.pi * 1.0 * t), np.zeros_like(t), np.zeros_like(t)])  # 1 Hz, world x
    acc = acc + truth.inv().apply(shake_g)
    late = t > 20.0
    slow = _tilt_deg(_rows(TiltStage(3.0, 3.0, 0.0), t, acc, gyr, _wxyz(truth)), truth)
    fast = _tilt_deg(_rows(TiltStage(0.1, 0.1, 0.0), t, acc, gyr, _wxyz(truth)), truth)
    # two first-order lags at 1 Hz: 0.3 g / |1 + jωτ|² ≈ 0.048° at τ = 3 s; ≈ 12° at τ = 0.1 s
    assert np.max(slow[late]) < 0.1
    assert np.max(fast[late]) > 5.0


def test_a_push_the_low_pass_cannot_average_out_hands_the_tilt_to_the_filter():
    t, truth, acc, gyr = _turning(20.0)
    push = (t > 8.0) & (t < 9.5)
    acc = acc + truth.inv().apply(np.column_stack([0.6 * push, 0 * t, 0 * t]))  # 0.6 g along world x for 1.5 s
    q_filter = _wxyz(truth)  # a filter that holds the push off perfectly
    near = (t > 8.0) & (t < 12.0)
    leans = _tilt_deg(_rows(TiltStage(2.0, 1.5, 0.0), t, acc, gyr, q_filter), truth)
    held = _tilt_deg(_rows(TiltStage(2.0, 1.5, 0.15), t, acc, gyr, q_filter), truth)
    assert np.max(leans[near]) > 4.0  # followed, the push leans the stage (atan 0.6 = 31°, low-passed)
    # 0.15 g off its vertical is a push: the stage takes the filter's tilt; what is left is the lean before
    # that and the low-pass's tail after the push (it decays below 0.15 g while still tilted)
    assert np.max(held[near]) < min(3.0, 0.5 * np.max(leans[near]))
    assert np.max(held[t < 8.0]) < 1e-6


@pytest.mark.parametrize("compiled", [True, False])
def test_live_follow_equals_the_batch_rows_with_readings_missing(compiled):
    t, truth, acc, gyr = _turning(8.0)
    rng = np.random.default_rng(5)
    acc = acc + 0.05 * rng.standard_normal(acc.shape)
    q_filter = _wxyz(Rotation.from_rotvec(0.02 * rng.standard_normal((len(t), 3))) * truth)
    off_dps = 0.3 * rng.standard_normal((len(t), 3))
    acc_ok, gyr_ok = rng.random(len(t)) > 0.3, rng.random(len(t)) > 0.2
    gyr_ok[0] = False  # no rate before the first gyro reading
    dt = np.diff(t, prepend=t[0])
    batch = TiltStage(2.0, 1.5, 0.15)
    out = batch.rows(dt, (np.where(acc_ok[:, None], acc, np.nan), acc_ok), (np.where(gyr_ok[:, None], gyr, np.nan), gyr_ok),
                     np.radians(off_dps), q_filter, compiled)
    live = TiltStage(2.0, 1.5, 0.15)
    rate = None
    for i in range(len(t)):
        if gyr_ok[i]:
            rate = tuple(np.radians(gyr[i]))
        q = live.follow(float(dt[i]), tuple(acc[i]) if acc_ok[i] else None, rate, tuple(np.radians(off_dps[i])),
                        tuple(q_filter[i]))
        np.testing.assert_allclose(q, out[i], atol=1e-12)
    np.testing.assert_allclose(live.state, batch.state, atol=1e-12)


def test_absurd_readings_neither_raise_nor_poison_the_stage():
    t, truth, acc, gyr = _turning(10.0)
    acc, gyr = acc.copy(), gyr.copy()
    acc[300] = 1e300
    gyr[400] = [1e300, -1e300, 1e300]
    acc[500] = np.inf
    stage = TiltStage(2.0, 1.5, 0.15)
    out = _rows(stage, t, acc, gyr, _wxyz(truth))
    assert np.isfinite(out).all() and np.isfinite(stage.state).all()
    # the skipped rate costs its 10 ms of turn (0.3°), which the accelerometer then takes back
    err = _tilt_deg(out, truth)
    assert np.max(err) < 0.5 and err[-1] < 0.2 * np.max(err)
    live = TiltStage(2.0, 1.5, 0.15)
    for i in (0, 300, 400, 500):
        q = live.follow(0.01, tuple(acc[i]), tuple(np.radians(gyr[i])), (0.0, 0.0, 0.0), tuple(_wxyz(truth[i])))
        assert np.isfinite(q).all()


def test_the_filters_report_the_stages_pose_and_its_heading_is_the_filters():
    t, truth, acc, gyr = _turning(20.0)
    rng = np.random.default_rng(2)
    acc = acc + 0.1 * rng.standard_normal(acc.shape)
    for alg, field in (("kalman6", "tilt_stage_6d_s"), ("kalman9", "tilt_stage_9d_s")):
        mag = truth.inv().apply([0.0, 20.0, -40.0])
        on = make_estimator(alg, "Android").update_batch(t, acc, gyr, mag).quat_wxyz
        off = make_estimator(alg, "Android", params=KalmanParams(**{field: 0.0})).update_batch(t, acc, gyr, mag).quat_wxyz
        good = np.isfinite(on[:, 0])
        assert good.mean() > 0.9 and np.array_equal(good, np.isfinite(off[:, 0]))
        # the stage moved the pose, by a turn about an axis across the (Android) frame's vertical only
        d = (_rot(on[good]) * _rot(off[good]).inv()).as_rotvec()
        assert np.max(np.linalg.norm(d, axis=1)) > 1e-4
        assert np.max(np.abs(d[:, 2])) < 1e-9


@pytest.mark.parametrize("field", ["tilt_stage_6d_s", "tilt_stage_9d_s", "tilt_stage_lpf_s", "tilt_stage_push_g"])
def test_the_stages_time_constants_are_checked(field):
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=field):
            KalmanParams(**{field: bad})
    with pytest.raises(ValueError, match="tilt_stage_lpf_s"):
        KalmanParams(tilt_stage_lpf_s=0.0)
