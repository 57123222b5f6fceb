"""The guided capture's pictures and target ghost: grid and gyro cell states, escaping, words, the target rotation."""

from __future__ import annotations

import dataclasses
import html
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio.calibration.guided import GUIDED_POSES, GuidedPose, GuidedState, Phase
from studio.calibration.gyro import GyroOffset
from studio.calibration.session import CalibrationSession
from studio.rotations import shortest_arc
from tests.rotation_oracle import rotation, wxyz
from web.capture_view import (VIEW_BOX, capture_html, cell_state, gyro_state, picture_points, pose_grid_html,
                              pose_picture_svg, pose_quat)
from web.target_pose import TARGET_LABEL_NODE, TARGET_NODE, TargetPoseView, target_board_to_enu

Z = np.array([0.0, 0.0, 1.0])
HOSTILE = "<script>alert('x')</script>\"'&<img src=x onerror=alert(1)>"


@pytest.fixture
def base_view(tmp_path):
    return CalibrationSession(store_dir=tmp_path).view()


def _guided(captured_idx, step, phase=Phase.WAITING, progress=0.0, message="Pose 4 of 12 (upside down): ...",
            poses=GUIDED_POSES) -> GuidedState:
    return GuidedState(phase=phase, step=step, pose=poses[step] if step is not None else None,
                       captured=tuple(i in captured_idx for i in range(len(poses))), progress=progress,
                       message=message, fit=None)


def _cells(page_html: str) -> dict[int, str]:
    return {int(i): s for i, s in re.findall(r"data-capture-cell='(\d+)' data-state='(\w+)'", page_html)}


def _visible_text(page_html: str) -> str:
    return html.unescape(re.sub(r"<[^>]+>", " ", page_html))


def test_the_grid_marks_done_current_and_left_poses(base_view):
    g = _guided({0, 1, 2}, 3, Phase.AVERAGING, 0.4)
    out = pose_grid_html(dataclasses.replace(base_view, guided=g))
    states = _cells(out)
    assert sorted(states) == list(range(12))
    assert [i for i, s in states.items() if s == "done"] == [0, 1, 2]
    assert [i for i, s in states.items() if s == "current"] == [3]
    assert [i for i, s in states.items() if s == "left"] == list(range(4, 12))
    text = _visible_text(out)
    assert "3 captured · 1 asked now · 8 to do" in text
    assert f"{Phase.AVERAGING.words} · 40 %" in text
    assert text.count("✓") == 3 and text.count("captured") >= 3
    for pose in GUIDED_POSES:
        assert pose.name in text


def test_the_grid_before_a_capture_and_after_every_pose(base_view):
    before = pose_grid_html(base_view)
    assert set(_cells(before).values()) == {"left"}
    assert "not started" in _visible_text(before)
    assert [cell_state(None, i) for i in range(12)] == ["left"] * 12
    done = _guided(set(range(12)), None, Phase.DONE, message="All 12 poses are done.")
    after = pose_grid_html(dataclasses.replace(base_view, guided=done))
    assert set(_cells(after).values()) == {"done"}
    assert "12 captured · none asked · 0 to do" in _visible_text(after)


def test_the_gyro_cell_says_not_measured_measuring_measured_or_in_use(base_view):
    offset = GyroOffset((0.1234, -0.5, 0.0), (0.01, 0.01, 0.01), 300, 3.0)
    assert gyro_state(base_view) == ("left", "Not measured")
    measuring = dataclasses.replace(base_view, gyro_measuring=True, gyro_progress=0.42, gyro_reason="")
    assert gyro_state(measuring) == ("current", "Measuring 42 %, keep the board still")
    moving = dataclasses.replace(measuring, gyro_reason="moving")
    assert gyro_state(moving)[1].endswith("(moving)")
    measured = dataclasses.replace(measuring, gyro_measured=offset, gyro_progress=1.0)
    assert gyro_state(measured) == ("done", "Measured 0.123, -0.500, 0.000 °/s: accept it to use it")
    in_use = dataclasses.replace(base_view, gyro=offset)
    assert gyro_state(in_use) == ("done", "In use: 0.123, -0.500, 0.000 °/s")
    assert "data-capture-gyro data-state='done'" in capture_html(in_use)


def test_hostile_text_is_escaped_everywhere(base_view):
    poses = tuple(dataclasses.replace(p, name=HOSTILE if p.index == 3 else p.name) for p in GUIDED_POSES)
    g = _guided({0}, 3, Phase.WRONG_POSE, message=HOSTILE, poses=poses)
    view = dataclasses.replace(base_view, guided=g, gyro_measuring=True, gyro_reason=HOSTILE)
    out = pose_grid_html(view, poses) + capture_html(view)
    assert "<script" not in out and "<img" not in out and "onerror=alert(1)>" not in out
    assert "&lt;script&gt;" in out
    # the message is the current cell's tooltip: a quote in it must not end the attribute
    title = re.search(r"data-state='current' title='([^']*)'", out)
    assert title is not None and html.unescape(title.group(1)) == HOSTILE
    assert HOSTILE in _visible_text(out)


@pytest.mark.parametrize("phase", list(Phase))
def test_no_internal_token_reaches_the_page(base_view, phase):
    step = None if phase is Phase.DONE else 5
    g = _guided({0, 1} if step is not None else set(range(12)), step, phase, 0.5 if phase is Phase.AVERAGING else 0.0,
                message="Good.")
    for view in (dataclasses.replace(base_view, guided=g),
                 dataclasses.replace(base_view, guided=g, gyro_measuring=True, gyro_reason="collecting")):
        out = capture_html(view)
        assert "wrong_pose" not in out and "waiting:" not in out and "phase" not in out.lower()
        text = _visible_text(out)
        for token in Phase:
            assert not re.search(rf"\b{token.value}\b", text), (token.value, text)
        if step is not None:
            assert phase.words in text


def test_each_picture_is_drawn_from_the_poses_expected_reading():
    pictures = {pose_picture_svg(p) for p in GUIDED_POSES}
    assert len(pictures) == 12  # no two poses look alike
    x0, y0, w, h = VIEW_BOX
    for pose in GUIDED_POSES:
        up = rotation(pose_quat(pose)).apply(pose.expected_up)
        np.testing.assert_allclose(up, Z, atol=1e-9, err_msg=pose.name)  # the reading points up in the picture
        shapes = picture_points(pose)
        (ax, ay), (bx, by) = shapes["up"]
        assert ax == pytest.approx(bx, abs=1e-9) and by < ay  # "up" is straight up on the screen
        assert ("chip" in shapes) == (pose.expected_up[2] >= 0), pose.name  # component side seen iff it is up
        for pts in shapes.values():
            for x, y in pts:
                assert x0 < x < x0 + w and y0 < y < y0 + h, pose.name
        svg = pose_picture_svg(pose)
        assert svg.startswith("<svg") and svg.endswith("</svg>") and "<script" not in svg


def _random_unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _check_target(current: Rotation, expected_up) -> None:
    q = target_board_to_enu(tuple(wxyz(current)), tuple(float(c) for c in expected_up))
    target = rotation(q)
    np.testing.assert_allclose(target.apply(expected_up), Z, atol=1e-9)
    up_now = current.apply(expected_up)
    tilt_rad = np.arccos(np.clip(up_now @ Z / np.linalg.norm(up_now), -1.0, 1.0))
    assert (target * current.inv()).magnitude() == pytest.approx(tilt_rad, abs=1e-7)


def test_the_target_is_the_nearest_pose_with_the_reading_up_against_scipy():
    rng = np.random.default_rng(7)
    currents = Rotation.random(40, random_state=rng)
    for i, current in enumerate(currents):
        up = np.asarray(GUIDED_POSES[i % 12].expected_up) if i < 24 else _random_unit(rng)
        _check_target(current, up)
        if i % 5 == 0:  # scipy's own minimal rotation for one vector pair is the same turn
            align, _ = Rotation.align_vectors([Z], [current.apply(up)])
            q = target_board_to_enu(tuple(wxyz(current)), tuple(float(c) for c in up))
            assert (rotation(q) * (align * current).inv()).magnitude() < 1e-7


def test_the_target_when_the_reading_points_down_or_already_up():
    flat = Rotation.identity()
    _check_target(flat, np.array([0.0, 0.0, -1.0]))  # exactly opposite: a half turn about a horizontal axis
    _check_target(Rotation.from_euler("x", 180, degrees=True), np.array([0.0, 0.0, 1.0]))
    _check_target(Rotation.from_rotvec([1e-8, 0.0, 0.0]), np.array([0.0, 0.0, -1.0]))  # almost opposite
    tilted = Rotation.from_euler("zyx", [30, 10, -5], degrees=True)
    _check_target(tilted, tilted.inv().apply(Z))  # already up: no turn
    arc = rotation(shortest_arc((0.0, 0.0, -1.0), (0.0, 0.0, 1.0)))
    assert abs(arc.as_rotvec()[2]) < 1e-12  # the half turn is about a horizontal axis
    with pytest.raises(ValueError):
        shortest_arc((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))


class _Handle:
    def __init__(self, scene, name, kwargs):
        self.scene, self.name, self.kwargs, self.wxyz_sent = scene, name, kwargs, []

    @property
    def wxyz(self):
        return self.wxyz_sent[-1]

    @wxyz.setter
    def wxyz(self, value):
        self.wxyz_sent.append(np.asarray(value))

    def remove(self):
        self.scene.nodes.pop(self.name)


class _Scene:
    """Records what a view adds to and removes from the scene."""

    def __init__(self):
        self.nodes: dict[str, _Handle] = {}

    def _add(self, name, **kwargs):
        self.nodes[name] = _Handle(self, name, kwargs)
        return self.nodes[name]

    def add_frame(self, name, **kwargs):
        return self._add(name, **kwargs)

    def add_mesh_simple(self, name, **kwargs):
        return self._add(name, **kwargs)

    def add_label(self, name, **kwargs):
        return self._add(name, **kwargs)


def test_the_ghost_is_shown_only_while_a_pose_is_asked_and_resent_only_when_it_moves(base_view):
    scene = _Scene()
    view = TargetPoseView(scene)
    view.ask(base_view)
    assert scene.nodes == {}
    asking = dataclasses.replace(base_view, guided=_guided({0}, 1))
    view.ask(asking)
    assert TARGET_NODE in scene.nodes and scene.nodes[TARGET_LABEL_NODE].kwargs["text"] == "target: pose 2 of 12, +X up"
    assert all(h.kwargs.get("opacity") == pytest.approx(0.35) for n, h in scene.nodes.items() if "/model/" in n)
    frame = scene.nodes[TARGET_NODE]
    view.follow(tuple(wxyz(Rotation.identity())))
    assert len(frame.wxyz_sent) == 1
    np.testing.assert_allclose(rotation(frame.wxyz).apply([1.0, 0.0, 0.0]), Z, atol=1e-9)
    view.follow(tuple(wxyz(Rotation.from_euler("z", 0.5, degrees=True))))  # a small turn: nothing re-sent
    view.ask(asking)
    assert len(frame.wxyz_sent) == 1 and scene.nodes[TARGET_NODE] is frame
    view.follow(tuple(wxyz(Rotation.from_euler("z", 20, degrees=True))))
    assert len(frame.wxyz_sent) == 2
    view.ask(dataclasses.replace(base_view, guided=_guided({0, 1}, 2)))  # the next pose: a new label
    assert scene.nodes[TARGET_LABEL_NODE].kwargs["text"] == "target: pose 3 of 12, +Y up"
    np.testing.assert_allclose(rotation(scene.nodes[TARGET_NODE].wxyz).apply([0.0, 1.0, 0.0]), Z, atol=1e-9)
    view.ask(dataclasses.replace(base_view, guided=_guided(set(range(12)), None, Phase.DONE)))
    assert scene.nodes == {}
    view.ask(asking)
    view.ask(None)
    assert scene.nodes == {}


def test_a_pose_outside_the_twelve_draws_too():
    odd = GuidedPose(0, "tilted", "Tilt it.", (0.3, -0.2, 0.93))
    assert "aria-label='tilted'" in pose_picture_svg(odd)
