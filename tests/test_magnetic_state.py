"""One magnetic state: a simulated board's own iron calibrates it, the hold keeps "disturbed" from flickering, the banner says what the readout says."""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from studio.device import Device
from studio.estimator_state import MagStatus
from studio.fusion import make_estimator
from studio.magnetic_state import ENTER_S, LEAVE_S, MagneticHold
from studio.pipeline import Pipeline, PipelineParams
from studio.simulator import BoardParams, SimBoard
from tests.waiting import wait_until
from web.magcal_view import cue_html
from web.readout import PANEL, magnetic_line_html, magnetic_status, readout_html

FIELD_UT, DIP_DEG = 48.0, 65.0
"""The simulator's default earth field (studio.simulator.sensors.SensorModelParams)."""


def _earth_enu(field_ut: float, dip_deg: float) -> np.ndarray:
    """The field pointing north and `dip_deg` below the horizon, in East-North-Up."""
    d = math.radians(dip_deg)
    return np.array([0.0, field_ut * math.cos(d), -field_ut * math.sin(d)])


@pytest.mark.parametrize("profile", ["tumble", "phone"])
def test_a_simulated_board_knows_the_calibration_its_iron_needs(profile):
    board = SimBoard(BoardParams(profile=profile, seed=3, jitter_us=0.0))
    cal = board.magnetic_calibration()
    assert cal.is_calibrated and abs(np.linalg.det(np.asarray(cal.soft_iron_inv)) - 1.0) < 1e-9
    readings = board.readings(300)
    raw = np.array([r.mag_ut for r in readings])
    # the oracle: the earth's field turned into board axes by the truth pose (scipy), scaled as the fit's B
    truth = np.array([Rotation.from_quat(r.truth_quat_wxyz, scalar_first=True).inv().apply(_earth_enu(FIELD_UT, DIP_DEG))
                      for r in readings]) * (cal.field_ut / FIELD_UT)
    error_ut = np.linalg.norm(cal.apply_array(raw) - truth, axis=1)
    assert np.median(error_ut) < 1.5, np.median(error_ut)  # noise (≈1 µT rms) and counts only


@pytest.fixture(scope="module")
def idle_snap(tmp_path_factory):
    folder = tmp_path_factory.mktemp("magstate")
    return Pipeline(PipelineParams(calibration_dir=str(folder), recordings_dir=str(folder))).snapshot()


def _at(t_s: float, disturbed: bool):
    o = make_estimator("kalman9", "NED")._orientation(t_s, (1.0, 0.0, 0.0, 0.0))
    status = MagStatus(disturbed=disturbed, field_ut=48.0, dip_deg=DIP_DEG,
                       reason="|B| is 90.0 µT where the field learned is 48.0 µT" if disturbed else "")
    return dataclasses.replace(o, t_s=t_s, mag_status=status)


def _shown(hold, snap, timeline):
    return [(t, hold.update("kalman9", {"kalman9": _at(t, d)}, snap.calibration, None).state) for t, d in timeline]


def test_the_hold_shows_a_disturbance_only_once_it_lasts_and_clears_only_once_it_is_over(idle_snap):
    hold, step = MagneticHold(), 0.1  # polled at 10 Hz, as the demo's readout is
    flicker = [(round(i * step, 1), (i // 5) % 2 == 1) for i in range(95)]  # 0.5 s off, 0.5 s on, ending calm
    assert {s for _, s in _shown(hold, idle_snap, flicker)} == {"uncalibrated"}  # never a flip to "disturbed"

    steady = [(round(10 + i * step, 1), True) for i in range(30)]  # disturbed from t = 10 s
    shown = _shown(hold, idle_snap, steady)
    assert all(s == "uncalibrated" for t, s in shown if t < 10 + ENTER_S - 1e-6)
    assert all(s == "disturbed" for t, s in shown if t >= 10 + ENTER_S + 1e-6)

    # calm again from t = 13 s, with a 0.3 s return every second: it stays disturbed throughout
    blips = [(round(13 + i * step, 1), i % 10 < 3) for i in range(50)]
    assert {s for _, s in _shown(hold, idle_snap, blips)} == {"disturbed"}
    calm = [(round(18 + i * step, 1), False) for i in range(30)]
    shown = _shown(hold, idle_snap, calm)
    calm_since_s = 17.3  # the last return ended at 17.2 s
    assert all(s == "disturbed" for t, s in shown if t < calm_since_s + LEAVE_S - 1e-6)
    assert all(s == "uncalibrated" for t, s in shown if t >= calm_since_s + LEAVE_S + 1e-6)
    assert shown[-1][1] == "uncalibrated"

    # a seek back in time starts afresh: no disturbance carried over
    _shown(hold, idle_snap, [(30.0 + i * step, True) for i in range(20)])
    assert _shown(hold, idle_snap, [(1.0, True)]) == [(1.0, "uncalibrated")]


@pytest.mark.parametrize("gap_s", [0.5, 1.0, 2.0])
def test_a_gap_in_the_samples_is_neither_a_disturbance_nor_the_end_of_one(idle_snap, gap_s):
    """Issue 29, item 3: under load the pipeline sheds samples, or a burst of them is fused between two
    snapshots, so sample time jumps by 0.5-2 s between two looks. The hold has seen nothing of that time:
    it must count it neither towards showing "disturbed" nor towards clearing it."""
    hold, step = MagneticHold(), 0.1

    def run(t0_s, seconds, disturbed):
        return _shown(hold, idle_snap, [(round(t0_s + i * step, 3), disturbed) for i in range(round(seconds / step))])

    run(0.0, 2.0, False)
    assert {s for _, s in run(10.0, 0.5, True)} == {"uncalibrated"}  # 0.5 s disturbed, t = 10.0 .. 10.4
    # the gap: the next look is gap_s later, still disturbed; then 0.3 s more of it (0.4 + 0.3 s seen < ENTER_S)
    after = 10.4 + gap_s
    assert {s for _, s in run(after, 0.4, True)} == {"uncalibrated"}, "a gap counted as a disturbance"
    shown = run(round(after + 0.4, 3), 0.5, True)  # it is shown once it has lasted ENTER_S of samples seen
    assert shown[-1][1] == "disturbed" and shown[0][1] == "uncalibrated", shown

    # calm again: 1.5 s of it, a gap, then calm: it clears only once LEAVE_S of calm has been seen
    calm_from = round(after + 0.9, 3)
    assert {s for _, s in run(calm_from, 1.5, False)} == {"disturbed"}
    after = calm_from + 1.4 + gap_s
    assert {s for _, s in run(after, 0.5, False)} == {"disturbed"}, "a gap counted as the end of one"
    assert run(round(after + 0.5, 3), 0.3, False)[-1][1] == "uncalibrated"


def test_the_mag_cal_banner_carries_the_readouts_own_line(idle_snap):
    snap = dataclasses.replace(idle_snap, orientations={"kalman9": _at(5.0, True)}, algorithm="kalman9")
    m = magnetic_status(snap)
    assert m.state == "disturbed" and m.dip_deg == DIP_DEG
    readout, banner = readout_html(snap, PANEL), cue_html(snap.calibration, None, m)
    readout_line = magnetic_line_html(m, "x")
    # the same words, state and dip in both, the whole reason in the tooltip only, one line each
    words = readout_line[readout_line.index(">magnetic:"):]
    assert words in readout and words in banner and "dip 65.0°" in words and "90.0 µT" not in words
    assert "title='magnetic: disturbed (no magnetic calibration in use; |B| is 90.0 µT" in readout


@pytest.mark.parametrize("knows", [True, False])
def test_studio_run_calibrates_a_simulated_board_from_its_first_pose(tmp_path, knows):
    params = PipelineParams(calibration_dir=str(tmp_path), simulator_knows_its_iron=knows)
    pipe = Pipeline(params, opener=lambda u, d: Device.open(u, d))
    pipe.start("sim://?seed=5&speed=4")
    try:
        assert wait_until(lambda: pipe.snapshot().magnetic is not None, 60)
        first = pipe.snapshot()
        assert first.magnetic.state == ("calibrated" if knows else "uncalibrated")
        if knows:
            assert first.calibration.magnetic == SimBoard(BoardParams(seed=5)).magnetic_calibration()
            time.sleep(1.5)  # the filter settles on the field
            dip = pipe.snapshot().magnetic.dip_deg
            assert abs(dip - DIP_DEG) < 5.0, dip  # positive down, as the simulator's field dips
    finally:
        pipe.stop()


def test_a_live_fit_in_use_reads_calibrating_and_ready_when_its_figures_are(idle_snap):
    from studio.magnetic_state import magnetic_state

    running = dataclasses.replace(idle_snap.calibration, running=True)
    growing = magnetic_state("kalman9", _at(1.0, False), running, None)
    # beside the Mag cal tab's green "Ready: accept it" the readout said "uncalibrated"
    ready = magnetic_state("kalman9", _at(1.0, False),
                           dataclasses.replace(running, progress=dataclasses.replace(running.progress, ready=True)), None)
    assert growing.state == ready.state == "calibrating"
    assert "covered" in growing.short and ready.short == "ready: accept it in Mag cal"
    assert magnetic_state("kalman9", _at(1.0, False), idle_snap.calibration, None).state == "uncalibrated"
