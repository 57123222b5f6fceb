"""Precision accelerometer calibration: fits, model choice, the flat reference, rejection, persistence, export."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmarks.accelcal import fibonacci_sphere, simulate_robot
from studio.calibration.accel import (
    AccelCalibration,
    AccelFitParams,
    calibrate_detection,
    calibrate_poses,
    firmware_offsets,
    fit_sphere,
    flat_rotation_for,
    polar_symmetric,
)
from studio.calibration.poses import detect_poses

S = 2 ** -0.5
SIX = np.array([(0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)], float)
TWELVE = np.vstack([SIX, [(S, 0, S), (0, S, S), (0.5, 0.5, S), (-S, 0, S), (0, -S, S), (0.5, -0.5, -S)]])

# IMU-TK (A. Pretto, BSD licence) xsens_acc.mat: the 38 static-pose means found by detect_poses
# (min_pose_s 1.0), in raw counts minus 32768. Real data: the check is |a| = 1 g after calibration.
IMU_TK_POSE_MEANS_COUNTS = np.array([
    (334.22, 562.55, 3665.75), (-3712.81, 480.66, -451.99), (350.89, -3538.68, -489.04),
    (351.69, 521.29, 3665.12), (405.62, 4550.20, -487.07), (-3709.96, 464.65, -597.58),
    (230.46, 1241.58, -4388.98), (383.46, -3533.12, -686.31), (-2035.73, -2774.28, -454.54),
    (-2150.86, 3684.75, -422.18), (-3521.79, 1718.58, -368.02), (491.99, -3169.42, 1212.18),
    (343.36, 3871.24, 1929.45), (-3406.72, -831.17, 325.15), (4253.77, -274.49, 465.39),
    (-1813.20, 3919.33, -496.18), (326.14, 534.21, 3666.59), (472.62, -3534.93, -618.15),
    (349.06, 4551.69, -404.90), (314.47, 1269.55, -4383.56), (361.17, 528.53, 3667.19),
    (335.94, -3529.50, -214.24), (334.93, -3131.83, -2260.80), (307.51, 537.75, 3666.29),
    (262.19, 3946.74, 1809.70), (-3702.15, 773.34, -534.29), (3091.58, 3330.01, -1349.99),
    (-3712.52, 470.51, -474.70), (313.80, 565.35, 3666.24), (347.20, 4549.15, -496.67),
    (341.78, 562.58, 3665.90), (-3712.11, 465.14, -510.02), (241.96, 1280.34, -4380.35),
    (438.46, -3535.70, -631.05), (-3710.06, 453.55, -579.39), (402.94, -3001.65, 1546.39),
    (274.47, 1273.10, -4383.05), (-2060.01, 3753.07, -420.89),
])


def _rot(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = math.radians(deg)
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * (k @ k)


def _distort(dirs, w, v):
    return dirs @ np.asarray(w).T + v


@pytest.mark.parametrize("model, w", [
    (4, np.eye(3) * 1.02),
    (7, np.diag([0.98, 1.03, 1.01])),
    (10, polar_symmetric(np.linalg.inv(_rot([1, 2, 3], 2.0) @ np.diag([0.98, 1.03, 1.01]) @ (np.eye(3) + 0.004 * np.array([[0, 1, -1], [1, 0, 1], [-1, 1, 0]]))))),
])
def test_each_model_recovers_its_own_kind_of_distortion_exactly(model, w):
    w = np.linalg.inv(w) if model == 10 else w
    v = np.array([0.03, -0.02, 0.04])
    pts = _distort(TWELVE, w, v)
    fit = fit_sphere(pts, model)
    assert np.allclose(fit.offset, v, atol=1e-9)
    assert np.allclose(fit.gain_inv, polar_symmetric(np.linalg.inv(w)), atol=1e-9)
    assert np.abs(fit.residuals).max() < 1e-9


def test_robot_recovers_offsets_and_symmetric_invw():
    t, accel, gyro, truth = simulate_robot(n_positions=120, seed=11)
    fit = calibrate_detection(detect_poses(accel, gyro, t))
    assert fit.accepted and fit.model == 10 and fit.positions_used == 120
    off_err = np.abs(np.array(fit.calibration.offset_g) - truth.offset_g).max()
    assert off_err < 0.0001  # 0.1 mg
    assert np.linalg.norm(np.array(fit.calibration.gain_inv) - truth.gain_inv_symmetric) < 2e-4
    assert fit.residual_mg < 0.3  # 1.3 mg noise averaged over ~100 samples per pose
    assert len(fit.pose_residuals_mg) == 120


def test_apply_is_r0t_invw_raw_minus_v_and_flat_pose_reads_flat():
    w = _rot([0.3, -1, 0.2], 1.5) @ np.diag([1.02, 0.99, 1.01])
    v = np.array([0.01, 0.02, -0.03])
    dirs = np.vstack([_rot([1, 0, 0], 3) @ [0, 0, 1], TWELVE[1:]])  # pose 0: flat but on a 3° bench
    fit = calibrate_poses(_distort(dirs, w, v))
    cal = fit.calibration
    assert cal.flat_rotation is not None
    r0 = np.array(cal.flat_rotation)
    assert np.allclose(r0 @ r0.T, np.eye(3), atol=1e-12) and np.linalg.det(r0) > 0
    raw = np.array([0.3, -0.5, 0.8])
    manual = r0.T @ np.array(cal.gain_inv) @ (raw - v)
    assert np.allclose(cal.apply(raw), manual, atol=1e-12)
    assert np.allclose(cal.apply_array(raw[None, :])[0], manual, atol=1e-12)
    flat = cal.apply(_distort(dirs[:1], w, v)[0])
    assert np.allclose(flat, [0, 0, 1], atol=1e-9)
    # Without a flat pose, apply is invW·(raw − V).
    nf = calibrate_poses(_distort(dirs, w, v), AccelFitParams(flat_pose=None)).calibration
    assert nf.flat_rotation is None
    assert np.allclose(nf.apply(raw), np.array(nf.gain_inv) @ (raw - v), atol=1e-12)


def test_flat_pose_too_tilted_is_not_used():
    pts = _distort(np.vstack([TWELVE[2:], TWELVE[:2]]), np.eye(3), np.zeros(3))  # pose 0 is +X up
    fit = calibrate_poses(pts)
    assert fit.calibration.flat_rotation is None
    assert any("from flat" in r for r in fit.reasons)


def test_shortest_arc():
    for u in ([0, 0, 1], [0.2, -0.1, 0.97], [1, 0, 0], [0, 0, -1], [0.1, 0.1, -1]):
        r = flat_rotation_for(np.array(u, float))
        assert np.allclose(r @ [0, 0, 1], np.array(u) / np.linalg.norm(u), atol=1e-12)
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("n, model", [(4, 4), (5, 4), (6, 7), (8, 7), (9, 10), (12, 10)])
def test_model_follows_the_count_of_poses_as_nxp(n, model):
    dirs = fibonacci_sphere(n)
    fit = calibrate_poses(_distort(dirs, np.diag([1.01, 0.99, 1.0]), [0.01, 0.0, -0.01]))
    assert fit.model == model
    if model < 10:
        assert any("9 poses" in r for r in fit.reasons)


def test_too_few_poses_is_rejected_with_a_reason():
    fit = calibrate_poses(SIX[:3])
    assert not fit.accepted and fit.model is None and fit.residual_mg is None
    assert any("too few" in r for r in fit.reasons)
    fit0 = calibrate_poses(np.zeros((0, 3)))
    assert not fit0.accepted and fit0.positions_used == 0


def test_fixed_model_needs_its_poses():
    fit = calibrate_poses(_distort(SIX, np.eye(3), np.zeros(3)), AccelFitParams(model=10))
    assert not fit.accepted and any("needs at least 9" in r for r in fit.reasons)
    assert calibrate_poses(_distort(SIX, np.eye(3), np.zeros(3)), AccelFitParams(model=4)).model == 4


def test_all_poses_in_one_plane_are_rejected():
    ang = np.radians(np.arange(0, 360, 30))
    dirs = np.column_stack([np.zeros_like(ang), np.cos(ang), np.sin(ang)])  # turned about X only
    fit = calibrate_poses(_distort(dirs, np.eye(3), [0.01, 0.02, 0.0]))
    assert not fit.accepted
    assert any("one plane" in r for r in fit.reasons)


def test_poses_bunched_in_one_cap_step_down_and_say_which_axis():
    rng = np.random.default_rng(3)
    theta = np.radians(rng.uniform(0, 35, 12))
    phi = rng.uniform(0, 2 * np.pi, 12)
    dirs = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    pts = _distort(dirs, np.diag([1.01, 0.99, 1.0]), [0.01, 0.0, -0.01]) + rng.normal(0, 1e-4, (12, 3))
    fit = calibrate_poses(pts)
    assert fit.model != 10
    assert any("do not pin down the 10-element" in r for r in fit.reasons)
    assert any("Z axis pointing down" in r for r in fit.reasons)


def test_motion_in_a_pose_shows_as_a_large_residual_and_rejects():
    pts = _distort(fibonacci_sphere(40), np.eye(3), np.zeros(3))
    clean = calibrate_poses(pts)
    assert clean.accepted and clean.residual_mg < 1e-6
    pts[4] *= 1.1  # one pose averaged while the board was being pushed along its up axis
    fit = calibrate_poses(pts)
    assert not fit.accepted
    assert any("residual" in r and "pose 4" in r for r in fit.reasons)


def test_implausible_units_are_rejected():
    fit = calibrate_poses(_distort(TWELVE, np.eye(3) * 9.81, np.zeros(3)))  # m/s² given as g
    assert not fit.accepted and any("gains" in r for r in fit.reasons)


def test_saturated_poses_are_left_out_by_detection_front_end():
    rng = np.random.default_rng(9)
    parts = []
    for u in TWELVE:
        parts.append(np.tile(u * 1.02 + [0.0, 0.0, 0.01], (120, 1)) + rng.normal(0, 0.001, (120, 3)))
        parts.append(rng.normal(0, 0.4, (40, 3)))
    accel = np.clip(np.vstack(parts), -1.0, 1.0)
    fit = calibrate_detection(detect_poses(accel, None, None))
    assert sum("saturated" in r for r in fit.reasons) >= 5
    assert fit.positions_used <= 7


def test_real_imu_tk_poses_reach_the_reference_residual():
    pts = IMU_TK_POSE_MEANS_COUNTS / 3778.0  # approximate scale for conditioning; the fit finds the rest
    full = calibrate_poses(pts, AccelFitParams(model=10))
    diag = calibrate_poses(pts, AccelFitParams(model=7))
    assert full.accepted and full.residual_mg < 0.15  # reference: 0.12 mg (9-parameter fit)
    assert 2.5 < diag.residual_mg < 4.5  # reference: bias+scale alone leave about 3.4 mg
    assert calibrate_poses(pts).model == 10


def test_json_round_trip_and_bad_json():
    fit = calibrate_poses(_distort(TWELVE, np.diag([1.01, 0.99, 1.0]), [0.01, 0.0, -0.01]))
    cal = fit.calibration
    obj = cal.to_json()
    assert "R0^T * invW * (accel_raw - V)" in obj["convention"]
    assert AccelCalibration.from_json(obj) == cal
    with pytest.raises(ValueError):
        AccelCalibration.from_json({"offset_g": [0, 0]})
    with pytest.raises(ValueError):
        AccelCalibration.from_json({"offset_g": [0, 0, float("nan")], "gain_inv": np.eye(3).tolist()})
    out = fit.to_json()
    assert list(out) == ["accepted", "model", "offset_g", "gain_inv", "flat_rotation", "positions_used",
                         "residual_mg", "reasons"]
    g = np.array(out["gain_inv"])
    assert np.allclose(g, g.T)


def test_firmware_offsets_units():
    cal = AccelCalibration(10, (0.01, -0.02, 0.03), ((1.01, 0, 0), (0, 1, 0), (0, 0, 1)), None)
    nxp = firmware_offsets("NXPMotionSense", cal, (1.0, -2.0, 0.5))
    assert nxp.accel_offsets == pytest.approx((0.01, -0.02, 0.03)) and nxp.accel_unit == "g"
    assert nxp.gyro_offsets == pytest.approx((1.0, -2.0, 0.5)) and nxp.gyro_unit == "dps"
    assert any("offsets only" in n for n in nxp.notes)
    ada = firmware_offsets("adafruit", cal, (1.0, -2.0, 0.5))
    assert ada.accel_offsets == pytest.approx((0.0980665, -0.196133, 0.2941995))
    assert ada.gyro_offsets == pytest.approx((math.radians(1.0), math.radians(-2.0), math.radians(0.5)))
    assert ada.accel_offset_g == pytest.approx((0.01, -0.02, 0.03)) and ada.gyro_offset_dps == pytest.approx((1.0, -2.0, 0.5))
    assert firmware_offsets("adafruit").accel_offsets == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        firmware_offsets("motioncal-9000")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-5, 5) | st.sampled_from([math.nan, math.inf, 0.0, 1.0])] * 3), max_size=15))
def test_any_pose_list_never_crashes(points):
    fit = calibrate_poses(np.array(points, dtype=float).reshape(-1, 3))
    assert isinstance(fit.reasons, tuple)
    if not fit.accepted:
        assert fit.reasons


# ---- the guided 12-position capture ---------------------------------------------------------------

from studio.calibration.guided import GUIDED_POSES, GuidedCapture, GuidedParams, Phase, closest_pose  # noqa: E402
from studio.samples import Sample  # noqa: E402

W_TRUE = _rot([1, -2, 0.5], 1.0) @ np.diag([1.02, 0.985, 1.01]) @ (np.eye(3) + 0.003 * np.array([[0, 1, 0], [0, 0, -1], [1, 0, 0]]))
V_TRUE = np.array([0.025, -0.032, 0.018])


class _Board:
    """Streams raw samples at 100 Hz for a board held in given poses, with moves in between."""

    def __init__(self, seed=0):
        self.rng = np.random.default_rng(seed)
        self.t = 0.0

    def hold(self, up, seconds):
        up = np.asarray(up, float) / np.linalg.norm(up)
        for _ in range(int(seconds * 100)):
            a = W_TRUE @ up + V_TRUE + self.rng.normal(0, 0.0013, 3)
            yield Sample(t_s=self.t, accel_g=tuple(a), gyro_dps=tuple(self.rng.normal(0, 0.1, 3)))
            self.t += 0.01

    def move(self, seconds=0.6):
        for _ in range(int(seconds * 100)):
            a = self.rng.normal(0, 0.5, 3)
            yield Sample(t_s=self.t, accel_g=tuple(a), gyro_dps=tuple(self.rng.normal(0, 50, 3)))
            self.t += 0.01


def _feed(gc, samples):
    state = gc.state
    for s in samples:
        state = gc.add(s)
    return state


def test_guided_poses_are_twelve_distinct_unit_faces_with_nxp_commands():
    assert len(GUIDED_POSES) == 12
    ups = np.array([p.expected_up for p in GUIDED_POSES])
    assert np.allclose(np.linalg.norm(ups, axis=1), 1.0)
    cos = ups @ ups.T
    np.fill_diagonal(cos, -1)
    assert np.degrees(np.arccos(cos.max())) > 30  # no two poses can be confused within 15°
    assert GUIDED_POSES[0].expected_up == (0.0, 0.0, 1.0)
    assert GUIDED_POSES[0].gravity_board == (-0.0, -0.0, -1.0)
    assert [p.nxp_command for p in GUIDED_POSES][:2] == ["PA00", "PA01"] and GUIDED_POSES[11].nxp_command == "PA11"
    assert all(p.instruction for p in GUIDED_POSES)
    assert closest_pose((0.0, 0.05, -1.0))[0].name == "upside down"


def test_guided_capture_walks_through_twelve_poses_and_calibrates():
    gc = GuidedCapture()
    board = _Board(1)
    assert gc.state.phase == Phase.WAITING and gc.state.step == 0
    for k, pose in enumerate(GUIDED_POSES):
        state = _feed(gc, board.move())
        state = _feed(gc, board.hold(pose.expected_up, 3.2))
        assert state.captured[k], f"pose {k} not captured: {state.message}"
    assert state.phase == Phase.DONE and state.step is None
    fit = gc.result()
    assert fit.accepted and fit.model == 10 and fit.positions_used == 12
    assert np.abs(np.array(fit.calibration.offset_g) - V_TRUE).max() < 0.0003
    sym = polar_symmetric(np.linalg.inv(W_TRUE))
    assert np.linalg.norm(np.array(fit.calibration.gain_inv) - sym) < 1e-3
    # Pose 0 is the flat reference: it now reads flat.
    flat = fit.calibration.apply(W_TRUE @ [0, 0, 1] + V_TRUE)
    assert np.allclose(flat, [0, 0, 1], atol=3e-4)
    assert state.fit is not None and state.fit.model == 10


def test_guided_capture_restarts_when_the_board_moves_during_averaging():
    gc = GuidedCapture()
    board = _Board(2)
    _feed(gc, board.hold((0, 0, 1), 1.5))
    assert gc.state.phase == Phase.AVERAGING and 0 < gc.state.progress < 1
    state = _feed(gc, board.move(0.3))
    assert state.phase == Phase.WAITING and "moved" in state.message
    assert not state.captured[0]
    state = _feed(gc, board.hold((0, 0, 1), 3.2))
    assert state.captured[0] and state.step == 1


def test_guided_capture_says_when_the_board_is_in_the_wrong_pose():
    gc = GuidedCapture()
    board = _Board(3)
    state = _feed(gc, board.hold((1, 0, 0), 2.0))  # asked for flat, got +X up
    assert state.phase == Phase.WRONG_POSE and not any(state.captured)
    assert "+X up" in state.message and GUIDED_POSES[0].instruction in state.message
    assert 85 < state.angle_to_expected_deg < 95
    state = _feed(gc, board.hold((0, 0, 1), 3.2))
    assert state.captured[0]
    state = _feed(gc, board.hold((0, 0, 1), 1.0))  # still lying flat: pose 1 asks for +X up
    assert state.phase == Phase.WRONG_POSE and "done" in state.message


def test_every_phase_has_plain_words_for_the_page():
    """The page shows the phase in words, never its token ("waiting:", "wrong_pose:" leaked before)."""
    for phase in Phase:
        words = phase.words
        assert words and "_" not in words and words.lower() != phase.value
        assert words[0].isupper()
    assert len({p.words for p in Phase}) == len(Phase)
    source = (Path(__file__).resolve().parents[1] / "web" / "tabs" / "accelgyro.py").read_text(encoding="utf-8")
    assert "phase.value" not in source, "the panel must show phase.words, not the token"


def test_guided_capture_skip_go_to_reset_and_external():
    gc = GuidedCapture()
    assert gc.skip().step == 1
    assert gc.go_to(5).step == 5
    with pytest.raises(ValueError):
        gc.go_to(12)
    gc.record_external(0, tuple(W_TRUE @ [0, 0, 1] + V_TRUE))
    assert gc.state.captured[0] and gc.state.fit is None
    for p in GUIDED_POSES[1:4]:
        gc.record_external(p.index, tuple(W_TRUE @ p.expected_up + V_TRUE))
    assert gc.state.fit is not None and gc.state.fit.model == 4
    assert set(gc.captured_means) == {0, 1, 2, 3}
    gc.reset()
    assert not any(gc.state.captured) and gc.state.step == 0
    r = gc.result()
    assert not r.accepted and any("too few" in x for x in r.reasons)


def test_guided_capture_ignores_samples_without_accel():
    gc = GuidedCapture(GuidedParams(averaging_s=0.5, settle_s=0.1))
    for k in range(100):
        state = gc.add(Sample(t_s=k / 100, gyro_dps=(0.0, 0.0, 0.0)))
    assert state.phase == Phase.WAITING and not any(state.captured)


def test_store_round_trip_in_the_shared_board_file(tmp_path):
    from studio.calibration.accel import load_accel, save_accel
    from studio.calibration.gyro import GyroOffset, load_gyro, save_gyro
    from studio.calibration.store import load_section, save_section

    save_section("board-1", "magnetic", {"note": "someone else's section"}, tmp_path)
    fit = calibrate_poses(_distort(TWELVE, np.diag([1.01, 0.99, 1.0]), [0.01, 0.0, -0.01]))
    path = save_accel("board-1", fit.calibration, fit, tmp_path)
    save_gyro("board-1", GyroOffset((1.0, 2.0, 3.0), (0.1, 0.1, 0.1), 300, 3.0), tmp_path)
    assert load_accel("board-1", tmp_path) == (fit.calibration, None)
    assert load_gyro("board-1", tmp_path)[0].offset_dps == (1.0, 2.0, 3.0)
    assert load_section("board-1", "magnetic", tmp_path)[0]["note"] == "someone else's section"
    assert "R0^T * invW" in path.read_text()
    assert load_accel("other-board", tmp_path) == (None, None)
    path.write_text("{not json")
    cal, err = load_accel("board-1", tmp_path)
    assert cal is None and "unreadable" in err
