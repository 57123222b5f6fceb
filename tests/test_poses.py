"""Static-pose detection and the streaming stillness detector."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from benchmarks.accelcal import simulate_robot
from studio.calibration.poses import PoseParams, StillnessDetector, detect_poses, detect_poses_in_samples
from studio.samples import Sample


def test_finds_every_pose_of_a_robot_run_and_averages_it():
    t, accel, gyro, truth = simulate_robot(n_positions=20, seed=5)
    det = detect_poses(accel, gyro, t)
    assert len(det.poses) == 20
    period = 1.5 + 0.8
    for k, p in enumerate(det.poses):
        # Each pose lies inside its hold, away from the turns on either side.
        assert k * period <= p.start_s and p.end_s <= k * period + 1.5
        assert p.n_samples >= 80
        expected = truth.w @ truth.up_dirs[k] + truth.offset_g
        assert np.abs(np.array(p.mean_g) - expected).max() < 0.0006  # 1.3 mg / √100 noise, 4.5σ
        assert not p.saturated


def test_gyro_mean_per_pose_is_the_offset():
    t, accel, gyro, truth = simulate_robot(n_positions=8, seed=6)
    det = detect_poses(accel, gyro, t)
    for p in det.poses:
        assert np.allclose(p.gyro_mean_dps, truth.gyro_offset_dps, atol=0.05)


def test_continuous_motion_gives_no_pose_and_says_so():
    n = 2000
    t = np.arange(n) / 100.0
    ang = 0.6 * t  # a steady 34 deg/s tumble
    accel = np.column_stack([np.sin(ang), np.zeros(n), np.cos(ang)])
    det = detect_poses(accel, None, t)
    assert det.poses == ()
    # A 3 Hz, 20 mg shake while lying flat is motion too.
    det2 = detect_poses(np.column_stack([np.zeros(n), 0.02 * np.sin(2 * np.pi * 3 * t), np.ones(n)]), None, t)
    assert det2.poses == ()


def test_motion_during_poses_splits_them_into_short_runs():
    rng = np.random.default_rng(1)
    t = np.arange(600) / 100.0
    accel = np.tile([0.0, 0.0, 1.0], (600, 1)) + rng.normal(0, 0.001, (600, 3))
    for k in range(0, 600, 60):  # a knock every 0.6 s
        accel[k:k + 5] += [0.2, -0.1, 0.05]
    det = detect_poses(accel, None, t)
    assert det.poses == ()
    assert det.short_runs >= 5
    assert any("moved" in n for n in det.notes())


def test_slow_drift_within_the_std_limit_is_rejected_as_a_move():
    n = 300
    t = np.arange(n) / 100.0
    tilt = np.radians(0.8) * t  # 0.8 deg/s: too slow for the window std, not for the halves
    accel = np.column_stack([np.sin(tilt), np.zeros(n), np.cos(tilt)])
    det = detect_poses(accel, None, t, PoseParams(min_pose_s=1.0))
    assert det.poses == ()
    assert det.rejected and "drifted" in det.rejected[0].reason


def test_a_turn_about_the_vertical_is_caught_by_the_gyro():
    rng = np.random.default_rng(2)
    n = 600
    t = np.arange(n) / 100.0
    accel = np.tile([0.0, 0.0, 1.0], (n, 1)) + rng.normal(0, 0.001, (n, 3))
    gyro = np.tile([0.5, -0.3, 0.2], (n, 1)) + rng.normal(0, 0.05, (n, 3))
    gyro[200:400, 2] += 10.0  # yawing: invisible to the accelerometer
    det = detect_poses(accel, gyro, t)
    assert len(det.poses) == 2
    for p in det.poses:
        assert p.end_s < 2.0 or p.start_s > 4.0
    det_no_gyro = detect_poses(accel, None, t)
    assert len(det_no_gyro.poses) == 1


def test_clipped_axis_marks_the_pose_saturated():
    rng = np.random.default_rng(3)
    parts, ts = [], []
    ups = [(0, 0, 1), (1, 0, 0), (0, 1, 0), (0, 0, -1)]
    for k, u in enumerate(ups):
        seg = np.tile(np.array(u, float) * 1.02, (150, 1)) + rng.normal(0, 0.002, (150, 3))
        parts.append(seg)
        parts.append(np.tile([0.5, 0.5, 0.5], (40, 1)) + rng.normal(0, 0.3, (40, 3)))
    accel = np.vstack(parts)
    accel = np.clip(accel, -1.0, 1.0)  # a ±1 g part: every face pose clips
    det = detect_poses(accel, None, None)
    assert len(det.poses) == 4
    assert all(p.saturated for p in det.poses)
    assert any("saturated" in n for n in det.notes())
    # Unclipped data in the same shape is not flagged.
    det2 = detect_poses(np.vstack(parts) * 0.9, None, None)
    assert len(det2.poses) == 4 and not any(p.saturated for p in det2.poses)
    # An explicit full scale flags readings at or beyond it.
    det3 = detect_poses(np.vstack(parts) * 0.9, None, None, PoseParams(saturation_g=0.9))
    assert all(p.saturated for p in det3.poses)


def test_nan_rows_are_counted_and_skipped():
    t, accel, gyro, _ = simulate_robot(n_positions=5, seed=7)
    accel = accel.copy()
    accel[::97] = np.nan
    det = detect_poses(accel, gyro, t)
    assert det.n_bad_samples == len(accel[::97])
    assert len(det.poses) >= 3
    assert all(np.isfinite(p.mean_g).all() for p in det.poses)


def test_samples_front_end_and_missing_time():
    _, accel, gyro, _ = simulate_robot(n_positions=6, seed=8)
    samples = [Sample(t_s=None, accel_g=tuple(a), gyro_dps=tuple(g)) for a, g in zip(accel, gyro)]
    det = detect_poses_in_samples(samples)
    assert det.rate_hz == 100.0
    assert len(det.poses) == 6
    assert detect_poses_in_samples([]).poses == ()
    assert detect_poses_in_samples([Sample(t_s=0.0)]).poses == ()


@settings(max_examples=40, deadline=None)
@given(hnp.arrays(np.float64, st.tuples(st.integers(0, 300), st.just(3)),
                  elements=st.floats(allow_nan=True, allow_infinity=True, width=32)))
def test_any_array_never_crashes(accel):
    det = detect_poses(accel, None, None)
    for p in det.poses:
        assert p.n_samples > 0


def test_stillness_detector_streaming():
    rng = np.random.default_rng(4)
    det = StillnessDetector()
    verdicts = []
    for k in range(200):
        a = (0.0, 0.0, 1.0) + rng.normal(0, 0.001, 3)
        verdicts.append(det.add(Sample(t_s=k / 100, accel_g=tuple(a), gyro_dps=(0.1, 0.0, 0.0))))
    assert not verdicts[0].still and verdicts[0].reason == "collecting"
    assert verdicts[-1].still and verdicts[-1].accel_std_g < 0.002
    moving = det.add(Sample(t_s=2.0, accel_g=(0.3, 0.2, 0.8), gyro_dps=(0.0, 0.0, 0.0)))
    assert not moving.still and "moving" in moving.reason
    gone = det.add(Sample(t_s=2.01, accel_g=(math.nan, 0.0, 1.0)))
    assert not gone.still
    # Turning: quiet accelerometer, gyro std high.
    det.reset()
    for k in range(100):
        v = det.add(Sample(t_s=k / 100, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 20.0 * (k % 2))))
    assert not v.still and "turning" in v.reason
