"""The Fusion tab's comparison: ghost colours and label places, the difference table, frame notes (no browser)."""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio import fusion
from studio.fusion.frames import FRAMES, angles_from_quat, frame_quat_from_enu
from studio.pipeline import BOARD_FUSION
from studio.rotations import quat_angle_between_deg, quat_from_axis_angle
from studio.samples import Orientation
from web import compare
from web.tabs.fusion import angles_html

COMPARABLE = [n for n in (*fusion.ALGORITHMS, BOARD_FUSION) if n != "altitude"]
"""The names of the Fusion tab's "Compare with" boxes."""


def orientation(name: str, frame: str, enu_wxyz) -> Orientation:
    q = frame_quat_from_enu(frame, tuple(float(c) for c in enu_wxyz))
    roll, pitch, yaw, compass_deg = angles_from_quat(frame, q)
    return Orientation(0.0, name, frame, q, roll, pitch, yaw, compass_deg)


def scipy_wxyz(r: Rotation) -> tuple[float, ...]:
    x, y, z, w = r.as_quat()
    return (w, x, y, z)


def test_every_comparable_algorithm_has_its_own_clearly_different_colour():
    colours = [compare.ghost_colour(n) for n in COMPARABLE]
    assert all(n in compare.GHOST_PALETTE for n in COMPARABLE)
    closest = min(math.dist(a, b) for a, b in itertools.combinations(colours, 2))
    assert closest > 60, closest  # RGB distance: no two ghosts nearly alike


def test_colours_and_slots_depend_on_the_name_only():
    # the same name gets the same colour and label place whatever else is shown, in any order
    assert compare.ghost_colour("vqf") == compare.GHOST_PALETTE["vqf"]
    assert compare.ghost_slot("not-an-algorithm") == compare.ghost_slot("not-an-algorithm")
    assert compare.ghost_colour("not-an-algorithm") == compare.UNKNOWN_COLOUR


def test_with_every_algorithm_shown_no_two_labels_are_close():
    places = [np.array(compare.label_position_m(compare.ghost_slot(n))) for n in COMPARABLE]
    gaps = [np.linalg.norm(a - b) for a, b in itertools.combinations(places, 2)]
    assert min(gaps) >= 0.3, min(gaps)
    # and all clear of the board (the PCB reaches 0.4 m from its centre)
    assert min(np.linalg.norm(p) for p in places) > 0.5


@pytest.mark.parametrize("seed", range(5))
def test_the_difference_is_the_angle_of_the_relative_rotation(seed):
    rng = np.random.default_rng(seed)
    a, b = Rotation.random(2, random_state=seed)
    expected = np.degrees((a.inv() * b).magnitude())
    sign = rng.choice([-1.0, 1.0])  # q and −q are the same rotation
    got = quat_angle_between_deg(scipy_wxyz(a), tuple(sign * c for c in scipy_wxyz(b)))
    assert got == pytest.approx(expected, abs=1e-9)


def test_the_difference_is_exact_near_zero_and_near_half_a_turn():
    a = Rotation.from_euler("zyx", [10, 20, 30], degrees=True)
    for angle_deg in (1e-5, 0.01, 179.99, 180.0):
        b = a * Rotation.from_rotvec(np.radians(angle_deg) * np.array([0.6, 0.0, 0.8]))
        assert quat_angle_between_deg(scipy_wxyz(a), scipy_wxyz(b)) == pytest.approx(angle_deg, abs=1e-7)


def test_rows_put_the_selected_first_and_compare_across_frames():
    a, b, c = Rotation.random(3, random_state=7)
    orientations = {"kalman9": orientation("kalman9", "NED", scipy_wxyz(a)),
                    "gyro": orientation("gyro", "Win8", scipy_wxyz(b)),
                    "vqf": orientation("vqf", "Android", scipy_wxyz(c))}
    rows = compare.compare_rows(orientations, "kalman9", ["vqf", "fusion", "kalman9", "gyro"])
    assert [r.name for r in rows] == ["kalman9", "vqf", "gyro"]  # fusion has no orientation yet
    assert rows[0].difference_deg == 0.0
    assert rows[1].difference_deg == pytest.approx(np.degrees((a.inv() * c).magnitude()), abs=1e-6)
    assert rows[2].difference_deg == pytest.approx(np.degrees((a.inv() * b).magnitude()), abs=1e-6)
    assert rows[2].yaw_deg == orientations["gyro"].yaw_deg
    assert compare.compare_rows(orientations, "ecompass", ["gyro"]) == []


def test_the_table_shows_each_row_and_escapes_names():
    rows = [compare.CompareRow("kalman9", 10.0, 2.0, 3.0, 0.0), compare.CompareRow("<b>x", 20.0, 1.0, 0.5, 12.345)]
    text = compare.compare_table_html(rows)
    assert "&lt;b&gt;x" in text and "<b>x" not in text
    assert "12.3" in text and "selected" in text
    assert text.index("kalman9") < text.index("&lt;b&gt;x")
    assert compare.compare_table_html(rows[:1]) == ""  # nothing to compare with


def test_the_legend_gives_each_ghost_its_palette_colour():
    text = compare.legend_html("kalman9", ["gyro", "vqf"])
    for name in ("gyro", "vqf"):
        assert "#%02x%02x%02x" % compare.ghost_colour(name) in text
    assert "kalman9 (solid board)" in text
    assert compare.legend_html("kalman9", []) == ""


@pytest.mark.parametrize("frame", FRAMES)
@pytest.mark.parametrize("turn_deg", [30.0, 100.0, 250.0])
def test_each_frame_note_says_how_yaw_and_compass_really_relate(frame, turn_deg):
    # Turn the flat board anticlockwise (seen from above) by turn_deg: board y then points
    # turn_deg west of north, so its compass heading is 360° − turn_deg (east of north, clockwise).
    q = quat_from_axis_angle((0.0, 0.0, 1.0), turn_deg)
    board_y_enu = Rotation.from_quat([q[1], q[2], q[3], q[0]]).apply([0.0, 1.0, 0.0])
    heading_deg = math.degrees(math.atan2(board_y_enu[0], board_y_enu[1])) % 360.0
    _, _, yaw, compass_deg = angles_from_quat(frame, frame_quat_from_enu(frame, q))
    note = compare.FRAME_NOTES[frame]
    assert compass_deg == pytest.approx(heading_deg, abs=1e-6)
    if note.yaw_turns == "clockwise":
        assert yaw == pytest.approx(heading_deg, abs=1e-6) and "compass = yaw" in note.text
    else:
        assert yaw == pytest.approx(360.0 - heading_deg, abs=1e-6) and "compass = 360° − yaw" in note.text


def test_the_notes_list_every_frame_with_the_one_in_use_in_bold():
    text = compare.frame_notes_html("Win8")
    assert all(f"{f}:" in text for f in FRAMES)
    assert "<b>Win8:" in text and "<b>NED:" not in text


@pytest.mark.parametrize("frame, axes", [("NED", "frame axes (NED x, y, z = board y, x, −z)"),
                                         ("Win8", "frame axes (Win8 x, y, z = board x, y, z)")])
def test_the_fusion_tab_says_which_axes_the_gyro_offset_is_in(frame, axes):
    o = orientation("kalman9", frame, (1.0, 0.0, 0.0, 0.0))
    o = Orientation(o.t_s, o.algorithm, o.frame, o.quat_wxyz, o.roll_deg, o.pitch_deg, o.yaw_deg, o.compass_deg,
                    gyro_offset_dps=(0.1, 0.2, 0.3))
    _, extras = angles_html(SimpleNamespace(orientations={"kalman9": o}, algorithm="kalman9"))
    assert f"gyro offset 0.10, 0.20, 0.30 °/s in {axes}" in extras
