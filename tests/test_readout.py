"""The pose readout's HTML: fixed cells, the right angle under each label, |B|, |g| and the magnetic status."""

from __future__ import annotations

import dataclasses
import html
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio.fusion import FRAMES, make_estimator
from studio.pipeline import CHART_COLUMNS, CHART_INDEX, Pipeline, PipelineParams
from studio.samples import MagStatus
from web.tab_view import demo_readout
from web.readout import DEMO, PANEL, magnetic_status, readout_html

CELL_RE = re.compile(r"data-readout-cell='(\w+)' style='width:([\d.]+)ch;[^']*'>.*?"
                     r"font-variant-numeric:tabular-nums[^>]*>([^<]*)</div>")


@pytest.fixture(scope="module")
def idle_snap(tmp_path_factory):
    """A real snapshot of a pipeline that never started (no pose, no samples, no calibration)."""
    folder = tmp_path_factory.mktemp("readout")
    return Pipeline(PipelineParams(calibration_dir=str(folder), recordings_dir=str(folder))).snapshot()


def _with_pose(snap, orientation, **changes):
    return dataclasses.replace(snap, algorithm=orientation.algorithm, frame=orientation.frame,
                               orientations={orientation.algorithm: orientation}, **changes)


def _orientation(frame: str, q_wxyz, algorithm: str = "kalman9", **changes):
    """The Orientation an estimator presents for quaternion q (the estimators' own path from q to angles)."""
    o = make_estimator(algorithm, frame)._orientation(1.0, tuple(float(c) for c in q_wxyz))
    return dataclasses.replace(o, **changes) if changes else o


def _cells(page: str) -> dict[str, tuple[float, str]]:
    """{label: (cell width in ch, shown text)} of the readout's angle cells."""
    return {label: (float(width), html.unescape(text)) for label, width, text in CELL_RE.findall(page)}


def _shown_deg(text: str) -> float:
    assert text.endswith("°"), text
    return float(text[:-1])


def _chart(**values) -> np.ndarray:
    row = np.full(len(CHART_COLUMNS), np.nan)
    for name, value in values.items():
        row[CHART_INDEX[name]] = value
    return row[None, :]


# --- independent Euler derivations (docs/fusion.md "Frames": the NXP R is global → device) --------------
def _scipy_angles(frame: str, q_wxyz) -> dict[str, float]:
    """roll, pitch, yaw, compass from scipy's Euler decomposition of the device → global rotation."""
    r = Rotation.from_quat([q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]])
    if frame == "NED":  # R = Rx(φ)Ry(θ)Rz(ψ) clockwise: device → NED is Rz(ψ)Ry(θ)Rx(φ)
        yaw, pitch, roll = r.as_euler("ZYX", degrees=True)
        compass = yaw % 360
    elif frame == "Android":  # R = Rx(θ)Ry(φ)Rz(ψ) anticlockwise: device → ENU is Rz(−ψ)Ry(−φ)Rx(−θ)
        a, b, c = r.as_euler("ZYX", degrees=True)
        yaw, roll, pitch = -a, -b, -c
        compass = yaw % 360
    else:  # Win8: R = Ry(φ)Rx(θ)Rz(ψ) clockwise: device → ENU is Rz(ψ)Rx(θ)Ry(φ), roll kept within ±90°
        yaw, pitch, roll = r.as_euler("ZXY", degrees=True)
        if abs(roll) > 90:  # the other solution of the same rotation
            yaw, pitch, roll = yaw + 180, 180 - pitch, roll - 180 * np.sign(roll)
        pitch = (pitch + 180) % 360 - 180
        compass = (360 - yaw % 360) % 360
    return {"roll": roll, "pitch": pitch, "yaw": yaw % 360, "compass": compass}


def _poses():
    """A few poses per frame, away from gimbal lock, where roll, pitch and yaw all differ."""
    named = Rotation.from_euler("ZYX", [[40, 25, -60], [200, -70, 150], [310, 10, 95]], degrees=True)
    return [tuple(np.roll(q, 1)) for q in (*named.as_quat(), *Rotation.random(5, random_state=7).as_quat())]


@pytest.mark.parametrize("frame", FRAMES)
def test_each_angle_cell_shows_the_angle_an_independent_euler_derivation_gives(idle_snap, frame):
    for q in _poses():
        expected = _scipy_angles(frame, q)
        assert len({round(v, 1) for v in expected.values() if v != expected["compass"]}) >= 2
        cells = _cells(readout_html(_with_pose(idle_snap, _orientation(frame, q)), PANEL))
        assert list(cells) == ["yaw", "pitch", "roll", "compass"]
        for name, want in expected.items():
            got = _shown_deg(cells[name][1])
            diff = (got - want + 180) % 360 - 180
            assert abs(diff) <= 0.051, (frame, q, name, got, want)


def test_pitch_and_roll_read_the_same_only_when_the_pose_makes_them_equal(idle_snap):
    # "47.3° twice": a tilt about the device's x+y diagonal gives equal NED pitch and roll only at small
    # angles; a pose with pitch 47.3° and roll 47.3° exactly is a pose, not a mix-up of the fields
    q = Rotation.from_euler("ZYX", [118.5, 47.3, 47.3], degrees=True).as_quat()
    cells = _cells(readout_html(_with_pose(idle_snap, _orientation("NED", np.roll(q, 1))), PANEL))
    assert cells["pitch"][1] == cells["roll"][1] == "47.3°" and cells["yaw"][1] == "118.5°"
    q = Rotation.from_euler("ZYX", [118.5, -35.5, -116.7], degrees=True).as_quat()
    cells = _cells(readout_html(_with_pose(idle_snap, _orientation("NED", np.roll(q, 1))), PANEL))
    assert (cells["yaw"][1], cells["pitch"][1], cells["roll"][1]) == ("118.5°", "-35.5°", "-116.7°")


@pytest.mark.parametrize("size", [PANEL, DEMO])
def test_every_angle_has_its_own_fixed_width_cell_wide_enough_for_the_widest_value(idle_snap, size):
    o = dataclasses.replace(_orientation("NED", (1, 0, 0, 0)), yaw_deg=359.9, pitch_deg=-89.9, roll_deg=-179.9,
                            compass_deg=359.9)
    page = readout_html(_with_pose(idle_snap, o), size)
    cells = _cells(page)
    assert [text for _, text in cells.values()] == ["359.9°", "-89.9°", "-179.9°", "359.9°"]
    # one ch per digit, sign and point, the degree sign narrower: '-179.9°' needs at least 7 ch
    assert all(width >= len("-179.9°") for width, _ in cells.values())
    assert "flex-wrap:wrap" in page and f"font-size:{size.value_px}px" in page and "white-space:nowrap" in page
    assert page.count("flex:none") == 4  # a cell never shrinks below its width to make room


def test_b_and_g_come_from_the_newest_finite_chart_values(idle_snap):
    chart = np.vstack([_chart(mag_norm_ut=48.25, accel_norm_g=1.0), _chart(accel_norm_g=0.98765)])
    page = readout_html(_with_pose(idle_snap, _orientation("NED", (1, 0, 0, 0)), chart=chart), PANEL)
    assert "|B| 48.2 µT" in page or "|B| 48.3 µT" in page
    assert "|g| 0.988 g" in page
    assert "|B| –" in readout_html(idle_snap, PANEL)


def test_before_a_pose_the_readout_says_why_in_plain_words(idle_snap):
    page = readout_html(dataclasses.replace(idle_snap, status="connecting to <sim>"), PANEL)
    assert "No pose yet: connecting to &lt;sim&gt;" in page and "<sim>" not in page
    assert "data-readout-cell" not in page
    failed = readout_html(idle_snap, PANEL, display_error="the display failed")
    assert "No pose yet: the display failed" in failed


def test_magnetic_status_names_the_state_and_the_reason(idle_snap):
    calm = _orientation("NED", (1, 0, 0, 0), mag_status=MagStatus(disturbed=False))
    page = readout_html(_with_pose(idle_snap, calm), PANEL)
    assert "data-readout-magnetic='uncalibrated'" in page and "no magnetic calibration in use" in page

    why = "|B| is 71.0 µT where the field learned is 49.0 µT (more than 20 % off) <a magnet?>"
    disturbed = _orientation("NED", (1, 0, 0, 0), mag_status=MagStatus(disturbed=True, reason=why))
    page = readout_html(_with_pose(idle_snap, disturbed), PANEL)
    assert "data-readout-magnetic='disturbed'" in page and html.escape(why) in page and "<a magnet" not in page
    # one line whatever the reason's length; the tooltip carries all of it
    assert "white-space:nowrap;overflow:hidden;text-overflow:ellipsis" in page
    assert f"title='magnetic: disturbed (no magnetic calibration in use; {html.escape(why)})'" in page

    timed = _orientation("NED", (1, 0, 0, 0), mag_status=MagStatus(disturbed=True, since_s=12.34, reason=why))
    assert magnetic_status(_with_pose(idle_snap, timed)).reason.startswith("no magnetic calibration in use; since "
                                                                            "t = 12.3 s: |B| is 71.0 µT")

    reference = _orientation("NED", (1, 0, 0, 0), algorithm="vqf",
                             mag_status=MagStatus(disturbed=True, reason="VQF detected a disturbance"))
    page = readout_html(_with_pose(idle_snap, reference), PANEL)
    assert "data-readout-magnetic='disturbed'" in page and "VQF detected a disturbance" in page

    six_axis = _orientation("NED", (1, 0, 0, 0), algorithm="kalman6")
    page = readout_html(_with_pose(idle_snap, six_axis), PANEL)
    assert "data-readout-magnetic='not used'" in page and "without the magnetometer" in page


def test_magnetic_status_calibrated_once_a_fit_is_in_use(idle_snap):
    from studio.calibration.magnetic import MagCalibration

    cal = dataclasses.replace(idle_snap.calibration, magnetic=MagCalibration(model=10, field_ut=48.0))
    page = readout_html(_with_pose(idle_snap, _orientation("NED", (1, 0, 0, 0)), calibration=cal), PANEL)
    assert "data-readout-magnetic='calibrated'" in page and "10-element fit" in page
    default = dataclasses.replace(idle_snap.calibration, magnetic=MagCalibration())  # NXP's power-on values
    page = readout_html(_with_pose(idle_snap, _orientation("NED", (1, 0, 0, 0)), calibration=default), PANEL)
    assert "data-readout-magnetic='uncalibrated'" in page


def test_the_demo_readout_is_the_same_readout_large_with_the_status_when_something_is_wrong(idle_snap):
    snap = _with_pose(idle_snap, _orientation("NED", (1, 0, 0, 0)), status="streaming from sim://")
    shown = demo_readout(snap, "<div>STATUS</div>")
    assert shown.startswith(readout_html(snap, DEMO)) and "STATUS" not in shown and "H: controls" in shown
    stopped = dataclasses.replace(snap, status="stopped: the board went away")
    assert "<div>STATUS</div>" in demo_readout(stopped, "<div>STATUS</div>")


def test_the_read_only_viewer_shows_the_same_readout(idle_snap):
    """The LAN viewer link's panel (no controls) carries the readout too, escaped like everything else."""
    from web.panel import ViewerPanel

    class Gui:
        def add_html(self, content):
            return type("H", (), {"content": content})()

    snap = _with_pose(idle_snap, _orientation("NED", Rotation.from_euler("ZYX", [30, 10, -20], degrees=True)
                                               .as_quat(scalar_first=True)))
    viewer = ViewerPanel(Gui())
    viewer.update(snap, "status")
    assert viewer.readout.content == readout_html(snap, PANEL)
    cells = _cells(viewer.readout.content)
    assert {"yaw", "pitch", "roll", "compass"} <= set(cells)
