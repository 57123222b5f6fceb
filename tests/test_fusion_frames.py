"""Frames: device axes from board axes, Euler sequences/ranges, compass, gimbal lock, output quaternions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio.fusion import FRAMES, frames, make_estimator
from studio.samples import Sample
from tests.rotation_oracle import about, angle_diff_deg, frame_angles_deg, global_to_device, rotation, wxyz

B_H, B_V = 20.0, 40.0  # horizontal (north) and vertical (down) earth field, µT


def rot(axis: str, deg: float):
    """(w, x, y, z) of an active right-handed rotation about a board/ENU axis (scipy's, converted)."""
    return tuple(wxyz(about(axis, deg)))


def then(*rotations_wxyz):
    """The composition q1 ⊗ q2 ⊗ … (the last applied first), computed by scipy."""
    r = rotation(rotations_wxyz[0])
    for q in rotations_wxyz[1:]:
        r = r * rotation(q)
    return tuple(wxyz(r))


def readings(q_board_to_enu):
    """Board-axis specific force (g) and field (µT) of a board at rest in pose q (board → ENU)."""
    m = global_to_device(q_board_to_enu)  # ENU → board
    acc = m @ np.array([0.0, 0.0, 1.0])
    mag = m @ np.array([0.0, B_H, -B_V])
    return tuple(acc), tuple(mag)


def run(alg, frame, q, n=400, rate=100.0):
    est = make_estimator(alg, frame)
    acc, mag = readings(q)
    o = None
    for i in range(n):
        o = est.update(Sample(t_s=i / rate, accel_g=acc, gyro_dps=(0.0, 0.0, 0.0), mag_ut=mag)) or o
    return o


def qclose(a, b, tol=1e-6):
    return min(np.abs(np.subtract(a, b)).max(), np.abs(np.add(a, b)).max()) < tol


@pytest.mark.parametrize("alg", ["ecompass", "kalman9"])
@pytest.mark.parametrize("frame", FRAMES)
def test_flat_facing_north_is_identity_in_every_frame(alg, frame):
    o = run(alg, frame, (1.0, 0.0, 0.0, 0.0))
    assert qclose(o.quat_wxyz, (1, 0, 0, 0), 1e-6)
    assert (o.roll_deg, o.pitch_deg) == pytest.approx((0, 0), abs=1e-4)
    assert min(o.yaw_deg, 360 - o.yaw_deg) == pytest.approx(0, abs=1e-4)
    assert min(o.compass_deg, 360 - o.compass_deg) == pytest.approx(0, abs=1e-4)


@pytest.mark.parametrize("alg", ["ecompass", "kalman9"])
def test_heading_30_east(alg):
    q = rot("z", -30)  # turned clockwise seen from above: the board's y axis points 30° east of north
    ned, andr, win = (run(alg, f, q) for f in FRAMES)
    assert ned.yaw_deg == pytest.approx(30, abs=1e-3) and ned.compass_deg == pytest.approx(30, abs=1e-3)
    assert andr.yaw_deg == pytest.approx(30, abs=1e-3) and andr.compass_deg == pytest.approx(30, abs=1e-3)
    # Win8: yaw is anticlockwise, compass = 360 - yaw
    assert win.yaw_deg == pytest.approx(330, abs=1e-3) and win.compass_deg == pytest.approx(30, abs=1e-3)
    assert andr.android_get_orientation_deg["azimuth"] == pytest.approx(30, abs=1e-3)


def test_nose_up_pitch_signs():
    # top edge (board y = NED device x) raised by 20°: a right-handed rotation about board x
    q = rot("x", 20)
    ned, andr, win = (run("ecompass", f, q) for f in FRAMES)
    assert ned.pitch_deg == pytest.approx(20, abs=1e-3) and ned.roll_deg == pytest.approx(0, abs=1e-3)
    # Android (legacy orientation sensor): pitch positive when z moves toward y, i.e. top edge down
    assert andr.pitch_deg == pytest.approx(-20, abs=1e-3)
    assert win.pitch_deg == pytest.approx(20, abs=1e-3)
    go = andr.android_get_orientation_deg
    assert go["pitch"] == pytest.approx(-20, abs=1e-3) and go["roll"] == pytest.approx(0, abs=1e-3)


def test_roll_signs_and_get_orientation_flip():
    # right edge (board x) lowered by 25°: right-handed rotation about board y by +25°
    q = rot("y", 25)
    ned, andr, win = (run("ecompass", f, q) for f in FRAMES)
    assert ned.roll_deg == pytest.approx(25, abs=1e-3)  # NED: right wing down is positive roll
    # Android: roll positive when x moves toward z (here x moves toward -z)
    assert andr.roll_deg == pytest.approx(-25, abs=1e-3)
    assert andr.android_get_orientation_deg["roll"] == pytest.approx(25, abs=1e-3)
    assert win.roll_deg == pytest.approx(25, abs=1e-3)  # Win8 rotations are clockwise (normal) again


def test_android_ranges_differ_from_get_orientation():
    # top edge raised to 120° (past vertical): NXP Android pitch covers ±180, getOrientation's ±90
    q = rot("x", 120)
    o = run("ecompass", "Android", q)
    assert o.pitch_deg == pytest.approx(-120, abs=1e-3)
    go = o.android_get_orientation_deg
    assert abs(go["pitch"]) <= 90.0 + 1e-9
    assert go["pitch"] == pytest.approx(-60, abs=1e-3)


def _active(axis, a):
    c, s = math.cos(a), math.sin(a)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _rebuild(frame, roll, pitch, yaw):
    """NXP R (global → device) from the frame's Euler angles and documented sequence (§3.8)."""
    r, p, y = (math.radians(v) for v in (roll, pitch, yaw))
    if frame == "NED":  # R = Rx(φ)Ry(θ)Rz(ψ), clockwise (frame rotations)
        return _active("x", r).T @ _active("y", p).T @ _active("z", y).T
    if frame == "Android":  # R = Rx(θ)Ry(φ)Rz(ψ), anticlockwise
        return _active("x", p) @ _active("y", r) @ _active("z", y)
    return _active("y", r).T @ _active("x", p).T @ _active("z", y).T  # Win8: Ry(φ)Rx(θ)Rz(ψ)


@pytest.mark.parametrize("frame", FRAMES)
def test_angles_rebuild_the_matrix_and_respect_ranges(frame):
    rng = np.random.default_rng(7)
    qs = rng.normal(size=(300, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    vec = frames.angles_from_quat_np(frame, qs)
    for q, v in zip(qs, vec):
        roll, pitch, yaw, compass = frames.angles_from_quat(frame, tuple(q))
        assert np.allclose(v, (roll, pitch, yaw, compass), atol=1e-9)
        assert np.allclose(_rebuild(frame, roll, pitch, yaw), global_to_device(q), atol=1e-9)
        assert 0.0 <= yaw < 360.0 and 0.0 <= compass < 360.0
        if frame == "NED":
            assert -90 <= pitch <= 90 and -180 <= roll < 180
        else:
            assert -90 <= roll <= 90 and -180 <= pitch < 180
        expected_compass = yaw if frame != "Win8" else (360.0 - yaw) % 360.0
        assert compass == pytest.approx(expected_compass, abs=1e-9)


@pytest.mark.parametrize("frame,axis,deg", [("NED", "x", 90), ("NED", "x", -90), ("Android", "y", 90),
                                            ("Android", "y", -90), ("Win8", "x", 90), ("Win8", "x", -90)])
def test_gimbal_lock_poses_give_consistent_angles(frame, axis, deg):
    # the locked angle of each frame at exactly ±90°, then a heading of 40° on top
    q = then(rot("z", -40), rot(axis, deg))
    fq = frames.frame_quat_from_enu(frame, q)
    roll, pitch, yaw, _ = frames.angles_from_quat(frame, fq)
    locked = pitch if frame != "Android" else roll
    assert abs(locked) == pytest.approx(90.0, abs=1e-9)
    assert all(math.isfinite(v) for v in (roll, pitch, yaw))
    assert np.allclose(_rebuild(frame, roll, pitch, yaw), global_to_device(fq), atol=1e-7)
    vec = frames.angles_from_quat_np(frame, np.array([fq]))[0]
    assert np.allclose(vec[:3], (roll, pitch, yaw), atol=1e-7)


def test_near_gimbal_lock_is_continuous():
    prev = None
    for d in (89.9, 89.99, 89.999, 90.0):
        q = frames.frame_quat_from_enu("NED", then(rot("z", -40), rot("x", d)))
        roll, pitch, yaw, _ = frames.angles_from_quat("NED", q)
        assert pitch == pytest.approx(d, abs=1e-6)
        if prev is not None:
            assert np.allclose(_rebuild("NED", roll, pitch, yaw), global_to_device(q), atol=1e-7)
        prev = yaw


def test_device_axes_and_accelerometer_sign():
    flat = (0.0, 0.0, 1.0)  # board flat, face up: +1 g on board z
    assert frames.device_accel("NED", flat) == (-0.0, -0.0, 1.0)  # gravity-positive, z down: +1 g
    assert frames.device_accel("Android", flat) == (0.0, 0.0, 1.0)  # acceleration-positive: +1 g
    assert frames.device_accel("Win8", flat) == (-0.0, -0.0, -1.0)  # gravity-positive, z up: -1 g
    # NED x is board y (north when the board's y points north)
    assert frames.device_vec("NED", (1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)


def test_row_wise_swaps_equal_the_one_sample_ones():
    rng = np.random.default_rng(3)
    qs, vs = rng.normal(size=(20, 4)), rng.normal(size=(20, 3))
    qs[4], vs[7] = np.nan, np.nan  # a missing row stays missing
    for frame in FRAMES:
        want_q = [frames.frame_quat_from_enu(frame, tuple(q)) for q in qs]
        np.testing.assert_array_equal(frames.frame_quat_from_enu_np(frame, qs), want_q)
        np.testing.assert_array_equal(frames.enu_quat_from_frame_np(frame, np.array(want_q)), qs)
        np.testing.assert_array_equal(frames.device_vec_np(frame, vs), [frames.device_vec(frame, tuple(v)) for v in vs])
    assert frames.frame_quat_from_enu_np("NED", np.array([[1.0, 2.0, 3.0, 4.0]])).tolist() == [[1.0, 3.0, 2.0, -4.0]]
    assert frames.device_vec_np("NED", np.array([[1.0, 2.0, 3.0]])).tolist() == [[2.0, 1.0, -3.0]]


@pytest.mark.parametrize("pose", [rot("x", 33), rot("y", -50), then(rot("z", 70), rot("x", 20))])
def test_ned_quaternion_is_the_enu_one_with_axes_mapped(pose):
    ned = run("kalman9", "NED", pose)
    andr = run("kalman9", "Android", pose)
    w, x, y, z = andr.quat_wxyz
    assert qclose(ned.quat_wxyz, (w, y, x, -z), 1e-9)
    assert qclose(frames.enu_quat_from_frame("NED", ned.quat_wxyz), andr.quat_wxyz, 1e-9)
    # the NED quaternion takes the NED-device gravity reading into NED down
    acc, _ = readings(pose)
    g = np.array(frames.device_accel("NED", acc))
    m = global_to_device(ned.quat_wxyz).T
    assert np.allclose(m @ g, (0, 0, 1), atol=1e-4)
    # the Android quaternion recovers the pose (board → ENU)
    assert qclose(andr.quat_wxyz, pose, 1e-4)


def test_win8_and_android_share_the_quaternion():
    pose = then(rot("z", 15), rot("y", 40))
    assert qclose(run("ecompass", "Win8", pose, 50).quat_wxyz, run("ecompass", "Android", pose, 50).quat_wxyz)
    assert qclose(run("ecompass", "Android", pose, 50).quat_wxyz, pose, 1e-9)


def _random_poses(n, seed):
    """Board → ENU poses spread over the sphere, none within 2° of a frame's gimbal lock (where the
    Euler angles are not unique and only the rebuilt matrix can be compared)."""
    out = []
    for r in Rotation.random(n * 2, random_state=seed):
        m = r.as_matrix()
        # NED locks when board y is vertical, Android and Win8 when board x or y is
        if max(abs(m[2, 0]), abs(m[2, 1])) < math.cos(math.radians(2.0)):
            out.append(r)
    return out[:n]


@pytest.mark.parametrize("frame", FRAMES)
def test_angles_equal_an_independent_euler_derivation(frame):
    poses = _random_poses(300, seed=11)
    qs = np.array([frames.frame_quat_from_enu(frame, tuple(wxyz(r))) for r in poses])
    vec = frames.angles_from_quat_np(frame, qs)
    for r, q, v in zip(poses, qs, vec):
        want = frame_angles_deg(frame, r)
        got = frames.angles_from_quat(frame, tuple(q))
        assert np.abs(angle_diff_deg(got, want)).max() < 1e-7, (got, want)
        assert np.abs(angle_diff_deg(v, want)).max() < 1e-7


@pytest.mark.parametrize("alg", ["ecompass", "kalman9"])
@pytest.mark.parametrize("frame", FRAMES)
def test_estimators_report_the_independent_euler_angles_of_a_still_pose(alg, frame):
    for r in _random_poses(4, seed=23):
        o = run(alg, frame, tuple(wxyz(r)))
        want = frame_angles_deg(frame, r)
        got = (o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg)
        assert np.abs(angle_diff_deg(got, want)).max() < 1e-3, (got, want)
