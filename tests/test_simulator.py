"""The simulated board's truth is self-consistent, seeded and deterministic."""

import math

import numpy as np
import pytest

from studio import quaternion as quat
from studio.simulator import BoardParams, SimBoard
from studio.simulator.sensors import earth_field_enu_ut


def _board(**kw):
    return SimBoard(BoardParams(**kw))


def test_accelerometer_reads_one_g_up_at_rest():
    board = _board(profile="still", seed=3)
    readings = board.readings(500)
    accel = np.array([r.accel_g for r in readings])
    offset = np.array(board.sensor_params.accel_offset_g)
    mean = accel.mean(axis=0) - offset
    assert np.linalg.norm(mean) == pytest.approx(1.0, abs=2e-3)
    assert mean[2] == pytest.approx(1.0, abs=2e-3)  # flat, face up: +1 g on board z


def test_accelerometer_magnitude_is_one_g_whenever_still_while_tumbling():
    board = _board(profile="clean", seed=5)
    readings = board.readings(board.duration_samples(30))
    still = [r for r in readings if max(abs(c) for c in r.truth_gyro_dps) < 1e-9]
    assert len(still) > 100, "the tumble must pause"
    norms = np.linalg.norm([r.accel_g for r in still], axis=1)
    assert np.mean(norms) == pytest.approx(1.0, abs=1e-3)


def test_magnetometer_after_inverse_distortion_equals_configured_field():
    board = _board(profile="tumble", seed=7)
    p = board.sensor_params
    inv_w = np.linalg.inv(np.array(p.soft_iron))
    mag = np.array([r.mag_ut for r in board.readings(3000)])
    corrected = (inv_w @ (mag - np.array(p.hard_iron_ut)).T).T
    norms = np.linalg.norm(corrected, axis=1)
    assert norms.mean() == pytest.approx(p.field_ut, abs=0.1)
    assert norms.std() < 1.5  # 100 nT/√Hz at 100 Hz is ≈0.7 µT per axis


def test_phone_profile_has_a_thousand_microtesla_hard_iron():
    board = _board(profile="phone")
    assert np.linalg.norm(board.sensor_params.hard_iron_ut) == pytest.approx(1000, rel=0.05)
    r = board.step()
    assert max(abs(c) for c in r.mag_counts) < 32768


def test_earth_field_has_the_configured_inclination():
    b = earth_field_enu_ut(48.0, 65.0)
    assert np.linalg.norm(b) == pytest.approx(48.0)
    assert math.degrees(math.atan2(-b[2], math.hypot(b[0], b[1]))) == pytest.approx(65.0)
    assert b[1] > 0 and abs(b[0]) < 1e-9  # north, no declination


def test_same_seed_same_stream_other_seed_other_stream():
    a = [r.accel_counts + r.mag_counts for r in _board(seed=11).readings(200)]
    b = [r.accel_counts + r.mag_counts for r in _board(seed=11).readings(200)]
    c = [r.accel_counts + r.mag_counts for r in _board(seed=12).readings(200)]
    assert a == b
    assert a != c


def test_physical_values_are_exactly_counts_over_scale():
    r = _board(seed=1).step()
    assert r.accel_g == tuple(c / r.scales.accel_counts_per_g for c in r.accel_counts)
    assert r.mag_ut == tuple(c / r.scales.mag_counts_per_ut for c in r.mag_counts)
    assert r.gyro_dps == tuple(c / r.scales.gyro_counts_per_dps for c in r.gyro_counts)


def test_gyro_truth_integrates_to_the_truth_orientation():
    board = _board(profile="clean", seed=2, jitter_us=0.0)
    readings = board.readings(1000)
    q = readings[0].truth_quat_wxyz
    for prev, cur in zip(readings, readings[1:]):
        mid = [(a + b) / 2 for a, b in zip(prev.truth_gyro_dps, cur.truth_gyro_dps)]
        q = quat.normalise(quat.multiply(q, quat.from_rotation_vector(tuple(math.radians(w) * 0.01 for w in mid))))
    assert quat.angle_between_deg(q, readings[-1].truth_quat_wxyz) < 0.5


def test_tumble_covers_all_directions():
    board = _board(profile="clean", seed=4)
    ups = np.array([r.truth_accel_g for r in board.readings(board.duration_samples(90))])
    ups /= np.linalg.norm(ups, axis=1, keepdims=True)
    octants = {tuple(np.sign(u)) for u in ups}
    assert len(octants) == 8


def test_timestamps_follow_the_rate_with_jitter():
    board = _board(rate_hz=200.0, jitter_us=20.0, seed=9)
    t = np.array([r.t_us for r in board.readings(2000)], dtype=float)
    period = np.diff(t)
    assert np.median(period) == pytest.approx(5000, abs=5)
    assert 15 < period.std() < 45  # difference of two 20 µs jitters: ≈28 µs


def test_saturation_clips_at_the_part_range():
    from studio.simulator.motion import MotionState
    from studio.simulator.sensors import SensorModel, SensorModelParams

    model = SensorModel(SensorModelParams(), 100.0, np.random.default_rng(0))
    state = MotionState(0.0, quat.IDENTITY, (5000.0, -5000.0, 0.0), (0.0, 0.0, 9.0))
    r = model.read(state, 0, 0)
    assert r.gyro_counts[0] == 2000 * 16 and r.gyro_counts[1] == -2000 * 16  # ±2000 °/s part
    assert r.accel_counts[2] == 4 * 8192 - 1  # ±4 g part: int16 tops out one count short


def test_unknown_profile_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown simulator profile"):
        _board(profile="bogus")
