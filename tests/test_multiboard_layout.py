"""The boards' comparison, without a browser: the difference's honesty near gimbal lock, side-by-side spacing, the
alignment record and the figures table."""

from __future__ import annotations

import contextlib
import json
import math
import re
import struct
import types

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from studio.compare import MountingEstimate
from studio.fusion.frames import angles_from_quat, frame_quat_from_enu
from studio.rotations import IDENTITY
from tests.rotation_oracle import angle_deg, rotation, wxyz
from web import multiboard as mb
from web.models import MeshPart, board_parts, normalise_parts

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # scipy: gimbal lock warnings from as_euler


def _euler_difference_deg(frame: str, q_a_enu, q_b_enu) -> np.ndarray:
    """What the chart used to draw: Δyaw, Δpitch, Δroll of the frame's Euler angles, each the short way round."""
    ra, pa, ya, _ = angles_from_quat(frame, frame_quat_from_enu(frame, tuple(q_a_enu)))
    rb, pb, yb, _ = angles_from_quat(frame, frame_quat_from_enu(frame, tuple(q_b_enu)))
    d = (np.array([yb - ya, pb - pa, rb - ra])) % 360.0
    return np.where(d > 180.0, d - 360.0, d)


# -- the spike, reproduced -------------------------------------------------------------------------------------------

def _near_lock_pair(yaw_deg=72.6, pitch_deg=89.76, roll_deg=12.3, turn_deg=1.0):
    """Two board-to-ENU poses 1° apart, the first at NED pitch 89.76° (its device axes: NED_SWAP of the board's)."""
    a_ned = Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True)
    b_ned = a_ned * Rotation.from_rotvec(np.radians(turn_deg) * np.array([0.48, 0.6, 0.64]))
    q_a = frame_quat_from_enu("NED", tuple(wxyz(a_ned)))
    q_b = frame_quat_from_enu("NED", tuple(wxyz(b_ned)))
    return q_a, q_b


def test_euler_differences_of_two_poses_a_degree_apart_near_pitch_90_are_huge():
    q_a, q_b = _near_lock_pair()
    truth_deg = angle_deg(q_a, q_b)
    assert truth_deg == pytest.approx(1.0, abs=1e-9)
    assert np.max(np.abs(_euler_difference_deg("NED", q_a, q_b))) > 100.0  # the ~130° spike, from one degree


def test_the_difference_drawn_is_the_true_rotation_between_them():
    q_a, q_b = _near_lock_pair()
    d = mb.Differences()
    d.add(0.0, q_a, q_b)
    d.add(0.1, q_a, q_b)
    _t, angle, x, y, z = d.arrays()
    rel = rotation(q_a).inv() * rotation(q_b)
    assert angle[-1] == pytest.approx(1.0, abs=1e-9)
    assert np.allclose([x[-1], y[-1], z[-1]], np.degrees(rel.as_rotvec()), atol=1e-9)


@pytest.mark.parametrize("frame", ["NED", "Android", "Win8"])
def test_on_a_tumble_a_fixed_one_degree_misfit_always_reads_one_degree(frame):
    """Every orientation of a random tumble, through each frame's singularities: the Euler differences spike,
    the relative rotation does not."""
    rng = np.random.default_rng(7)
    # random poses, and poses with some board axis within 0.3° of straight up or down: every frame's lock
    near_lock = []
    for axis in np.eye(3):
        for sign in (1.0, -1.0):
            onto = Rotation.align_vectors([[0.0, 0.0, sign]], [axis])[0]
            for yaw in rng.uniform(0, 360, 40):
                tilt = Rotation.from_rotvec(np.radians(0.3) * rng.uniform(0, 1) * np.array([1.0, 0.0, 0.0]))
                near_lock.append(Rotation.from_euler("Z", yaw, degrees=True) * tilt * onto)
    poses = Rotation.concatenate([Rotation.random(300, random_state=11), Rotation.concatenate(near_lock)])
    misfit = Rotation.from_rotvec(np.radians(1.0) * np.array([0.3, 0.9, 0.3]) / np.linalg.norm([0.3, 0.9, 0.3]))
    d = mb.Differences(history=len(poses))
    euler_worst = 0.0
    for k, r in enumerate(poses):
        q_a, q_b = wxyz(r), wxyz(r * misfit)
        d.add(float(k), q_a, q_b)
        euler_worst = max(euler_worst, float(np.max(np.abs(_euler_difference_deg(frame, q_a, q_b)))))
    _t, angle, x, y, z = d.arrays()
    assert np.allclose(angle, 1.0, atol=1e-9)
    assert np.allclose(np.column_stack((x, y, z)), np.degrees(misfit.as_rotvec()), atol=1e-9)  # board axes
    assert euler_worst > 30.0  # what the old chart drew on the same poses


def test_the_difference_passes_heading_and_roll_wraps_smoothly():
    """Yaw 0…720° and roll through ±180°: the 4° between the boards stays 4° about the same board axis."""
    d = mb.Differences(history=2000)
    for k, heading in enumerate(np.arange(0.0, 720.0, 1.0)):
        a = Rotation.from_euler("ZX", [heading, 2.5 * heading], degrees=True)
        b = a * Rotation.from_euler("Z", 4.0, degrees=True)
        d.add(float(k), wxyz(a), wxyz(b))
    _t, angle, x, y, z = d.arrays()
    assert np.allclose(angle, 4.0, atol=1e-9)
    assert np.allclose(z, 4.0, atol=1e-9) and np.allclose(x, 0.0, atol=1e-9) and np.allclose(y, 0.0, atol=1e-9)
    assert np.max(np.abs(np.diff(angle))) < 1e-9


def test_a_sign_flipped_quaternion_is_the_same_pose():
    r = Rotation.from_euler("ZYX", [30, 60, -20], degrees=True)
    q = wxyz(r)
    assert mb.relative_rotvec_deg(q, -q) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


# -- side by side: spacing from the models' extents --------------------------------------------------------------------

def _cube_parts(side: float) -> list[MeshPart]:
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float32) * side / 2
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.uint32)
    return [MeshPart("model", v, faces, (150, 160, 170))]


def _glb(nodes: list[dict], lo, hi) -> bytes:
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": nodes,
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
           "accessors": [{"componentType": 5126, "count": 8, "type": "VEC3", "min": list(lo), "max": list(hi)}]}
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    return b"glTF" + struct.pack("<II", 2, 20 + len(text)) + struct.pack("<II", len(text), 0x4E4F534A) + text


def test_the_bundled_board_radius_holds_every_vertex():
    v = np.concatenate([p.vertices for p in board_parts()])
    assert mb.BOARD_RADIUS_M == pytest.approx(np.linalg.norm(v, axis=1).max())
    assert 0.4 < mb.BOARD_RADIUS_M < 0.5  # 0.8 × 0.5 board: half its diagonal


def test_glb_radius_follows_node_scale_and_translation():
    plain = _glb([{"mesh": 0}], (-1, -1, -1), (1, 1, 1))
    assert mb.glb_radius_m(plain) == pytest.approx(math.sqrt(3.0))
    moved = _glb([{"children": [1], "scale": [2, 2, 2]}, {"mesh": 0, "translation": [1, 0, 0]}], (0, 0, 0), (1, 1, 1))
    assert mb.glb_radius_m(moved) == pytest.approx(2 * math.sqrt(4 + 1 + 1))
    assert mb.glb_radius_m(b"glTF" + b"\0" * 30) is None
    assert mb.model_radius_m(b"glTF" + b"\0" * 30) == mb.UNKNOWN_GLB_RADIUS_M


@pytest.mark.parametrize("primary", ["pcb", "cube", "glb"])
def test_side_by_side_boards_never_meet_in_any_orientation(primary):
    """Up to MAX_BOARDS, every board turned at random many times: the vertex clouds never come within the gap."""
    from web.app import MAX_BOARDS

    board = np.concatenate([p.vertices for p in board_parts()]).astype(float)
    if primary == "pcb":
        first, radius = board, mb.BOARD_RADIUS_M
    elif primary == "cube":  # a user's model, scaled to the board's extent: fatter than the PCB
        parts = normalise_parts(_cube_parts(1.0))
        first, radius = np.concatenate([p.vertices for p in parts]).astype(float), mb.model_radius_m(parts)
        assert radius > mb.BOARD_RADIUS_M + 0.2
    else:  # a GLB is drawn as it comes: here 1.5 units across
        glb = _glb([{"mesh": 0}], (-0.75, -0.75, -0.1), (0.75, 0.75, 0.1))
        corners = np.array([[x, y, z] for x in (-0.75, 0.75) for y in (-0.75, 0.75) for z in (-0.1, 0.1)])
        first, radius = corners, mb.model_radius_m(glb)
    radius = max(radius, mb.PRIMARY_AXES_REACH_M)
    places = mb.side_by_side_positions(MAX_BOARDS - 1, radius)
    rng = np.random.default_rng(5)
    for trial in range(25):
        turns = Rotation.random(MAX_BOARDS, random_state=rng.integers(1 << 31))
        clouds = [turns[0].apply(first)] + [turns[k].apply(board) + places[k - 1] for k in range(1, MAX_BOARDS)]
        radii = [radius] + [mb.BOARD_RADIUS_M] * (MAX_BOARDS - 1)
        centres = [np.zeros(3)] + [np.array(p) for p in places]
        for i in range(MAX_BOARDS):
            assert np.linalg.norm(clouds[i] - centres[i], axis=1).max() <= radii[i] + 1e-6
            for j in range(i + 1, MAX_BOARDS):
                assert np.linalg.norm(centres[j] - centres[i]) >= radii[i] + radii[j] + mb.SIDE_BY_SIDE_GAP_M - 1e-9
                gap = cKDTree(clouds[i]).query(clouds[j])[0].min()
                assert gap >= mb.SIDE_BY_SIDE_GAP_M - 1e-6, (trial, i, j, gap)


def test_a_bigger_model_pushes_the_row_out():
    small = mb.side_by_side_positions(3, mb.BOARD_RADIUS_M)
    big = mb.side_by_side_positions(3, 1.2)
    assert np.linalg.norm(big[0]) == pytest.approx(np.linalg.norm(small[0]) + 1.2 - mb.BOARD_RADIUS_M)
    assert np.allclose(np.diff([np.linalg.norm(p) for p in big]), 2 * mb.BOARD_RADIUS_M + mb.SIDE_BY_SIDE_GAP_M)


def test_the_tab_measures_the_model_it_shows():
    shown = {"model": None}
    tab = mb.BoardsTab.__new__(mb.BoardsTab)  # the measuring alone, without a viser client
    tab.user_model = lambda: shown["model"]
    tab._radius_for = (id(None), mb.BOARD_RADIUS_M)
    assert tab.primary_radius_m() == pytest.approx(mb.PRIMARY_AXES_REACH_M)  # the axes reach past the PCB
    shown["model"] = normalise_parts(_cube_parts(3.0))
    assert tab.primary_radius_m() == pytest.approx(0.4 * math.sqrt(3.0), rel=1e-5)


# -- the alignment's record and the figures table ----------------------------------------------------------------------

def _snap(url: str, algorithm="kalman9"):
    progress = types.SimpleNamespace(fit_error_pct=3.14159, model=10, gaps_pct=12.4)
    cal = types.SimpleNamespace(progress=progress, magnetic=types.SimpleNamespace(field_ut=48.123))
    return types.SimpleNamespace(calibration=cal, device_url=url, rate_hz=100.2, algorithm=algorithm)


def test_the_alignment_record_says_angle_quality_and_time_and_escapes_reasons():
    model = mb.BoardsModel(primary=None)
    assert "Not aligned yet" in mb.alignment_html({}, {})
    good = MountingEstimate(IDENTITY, 40.3, 0.8, 1200)
    bad = MountingEstimate(IDENTITY, 0.0, math.nan, 3, ("only 3 <pairs>",))
    model.mounts = {1: good}
    model.alignments = {1: mb.Alignment(1, good, 0.0), 2: mb.Alignment(2, bad, 0.0)}
    text = mb.alignment_html(model.alignments, model.mounts)
    assert "board 2: mounted 40.3° from board 1 (residual 0.80°, good, 1200 pairs)" in text
    assert "only 3 &lt;pairs&gt;" in text and "<pairs>" not in text and "(not aligned)" in text
    assert len(re.findall(r">at \d\d:\d\d:\d\d<", text)) == 2
    model.alignments = {1: mb.Alignment(1, bad, 0.0)}
    assert "still using 40.3° from before" in mb.alignment_html(model.alignments, model.mounts)


@pytest.mark.parametrize("residual, word", [(0.5, "good"), (3.0, "fair"), (9.0, "poor"), (math.nan, "unknown")])
def test_quality_words(residual, word):
    assert mb.quality(residual) == word


def test_the_figures_table_has_every_column_with_units_and_escapes_the_device():
    model = mb.BoardsModel(primary=None)
    model.mounts = {1: MountingEstimate(IDENTITY, 40.26, 0.8, 1200)}
    html = mb.figures_table([_snap("sim://?a=1&b=<2>"), _snap("sim://?mount=40,0,10")], model)
    for head in ("alg", "Hz", "model", "fit %", "gap %", "B µT", "mount °"):
        assert f">{head}</th>" in html
    assert "&lt;2&gt;" in html and "<2>" not in html
    assert ">40.3</td>" in html and ">ref</td>" in html and ">48.1</td>" in html
    assert "table-layout:fixed" in html


class _RecordingGui:
    """Enough of viser's GuiApi for BoardsTab: records which controls it is asked to make."""

    def __init__(self) -> None:
        self.made: list[str] = []

    def __getattr__(self, name):
        def make(*_args, **_kwargs):
            self.made.append(name)
            handle = types.SimpleNamespace(on_click=lambda f: f, on_update=lambda f: f, content="", value="")
            return contextlib.nullcontext(handle) if name == "add_folder" else handle
        return make


@pytest.mark.parametrize("read_only", [False, True])
def test_a_viewer_tab_gets_no_layout_or_alignment_control(read_only):
    """The layout and the alignment are every tab's: the LAN viewer link may see them, not change them."""
    gui = _RecordingGui()
    client = types.SimpleNamespace(gui=gui, scene=None)
    model = mb.BoardsModel(primary=None)
    mb.BoardsTab(client, model, notify=lambda *_a: None, read_only=read_only)
    controls = {"add_button", "add_dropdown"} & set(gui.made)
    assert (controls == set()) is read_only
    assert "add_html" in gui.made and "add_uplot" in gui.made  # the result, the table, the chart: shown to all
