"""The simulated board's truth is self-consistent, seeded and deterministic."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio.rotations import IDENTITY
from studio.simulator import BoardParams, SimBoard
from studio.simulator.sensors import earth_field_enu_ut
from tests.rotation_oracle import about, angle_deg, rotation, wxyz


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
    # integrated by scipy, not by the simulator's own quaternion code: body-axis steps, right-multiplied
    r = rotation(readings[0].truth_quat_wxyz)
    for prev, cur in zip(readings, readings[1:]):
        mid = [(a + b) / 2 for a, b in zip(prev.truth_gyro_dps, cur.truth_gyro_dps)]
        r = r * Rotation.from_rotvec(np.radians(mid) * 0.01)
    assert angle_deg(wxyz(r), readings[-1].truth_quat_wxyz) < 0.5
    assert max(angle_deg(readings[0].truth_quat_wxyz, x.truth_quat_wxyz) for x in readings) > 20  # it moved


@pytest.mark.parametrize("mount", [None, about("z", 40) * about("x", -15)], ids=["rig", "mounted"])
def test_spin_truth_is_the_closed_form_rotation(mount):
    """A constant body rate ω from pose q0 is q0·exp(ω·t) (scipy's); a board mounted on the rig by m
    sees pose·m and the rate m⁻¹·ω. Gravity and field truths are those vectors in board axes."""
    from studio.simulator.motion import Spin

    start, axis, rate_dps = about("x", 30), np.array([1.0, 2.0, 3.0]), 45.0
    kw = {} if mount is None else {"mount_wxyz": tuple(wxyz(mount))}
    board = _board(profile="clean", seed=3, jitter_us=0.0, **kw)
    board.motion = Spin(tuple(axis), rate_dps, start=tuple(wxyz(start)))
    omega_rad_s = np.radians(rate_dps) * axis / np.linalg.norm(axis)
    field = board.sensors.earth_field_enu_ut
    m = Rotation.identity() if mount is None else mount
    readings = board.readings(2000)  # 20 s: 900° about the axis
    for i, r in enumerate(readings):
        want = start * Rotation.from_rotvec(omega_rad_s * (i + 1) * board.period_s) * m
        assert angle_deg(r.truth_quat_wxyz, wxyz(want)) < 1e-6, i
        enu_to_board = want.inv().as_matrix()
        assert np.allclose(r.truth_accel_g, enu_to_board @ (0.0, 0.0, 1.0), atol=1e-6)
        assert np.allclose(r.truth_mag_ut, enu_to_board @ field, atol=1e-4)
        assert np.allclose(r.truth_gyro_dps, m.inv().apply(np.degrees(omega_rad_s)), atol=1e-9)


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
    state = MotionState(0.0, IDENTITY, (5000.0, -5000.0, 0.0), (0.0, 0.0, 9.0))
    r = model.read(state, 0, 0)
    assert r.gyro_counts[0] == 2000 * 16 and r.gyro_counts[1] == -2000 * 16  # ±2000 °/s part
    assert r.accel_counts[2] == 4 * 8192 - 1  # ±4 g part: int16 tops out one count short


def test_unknown_profile_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown simulator profile"):
        _board(profile="bogus")
