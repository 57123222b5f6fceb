"""The charts' angles across their wraps, the two boards' differences across a wrap, and the chart time after a seek."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest

from studio.device import Device
from studio.pipeline import CHART_COLUMNS, CHART_INDEX, Command, Pipeline, chart_offset_s
from tests.test_replay import _record, _wait
from web.charts import DRAWN_RANGES_DEG, AnglesChart, continuous_angle_deg, unwrap_deg
from web.multiboard import Differences


def _wrap(x, lo):
    return (np.asarray(x) - lo) % 360.0 + lo


def _walk(rng, n=2000, step_deg=25.0):
    """An angle that turns several times both ways, in steps well under half a turn."""
    return np.cumsum(rng.uniform(-step_deg, step_deg, n)) + rng.uniform(0, 360)


# -- unwrapping and drawing angles -------------------------------------------------------------------------------

def test_unwrap_matches_numpy_on_random_walks():
    rng = np.random.default_rng(18)
    for _ in range(20):
        truth = _walk(rng)
        wrapped = _wrap(truth, -180.0)
        got = unwrap_deg(wrapped)
        assert np.allclose(got, np.unwrap(wrapped, period=360.0))
        assert np.allclose(got - got[0], truth - truth[0])


def test_unwrap_steps_over_missing_samples():
    got = unwrap_deg(np.array([170.0, 179.0, np.nan, -179.0, -170.0]))
    assert math.isnan(got[2])
    assert np.allclose(got[[0, 1, 3, 4]], [170.0, 179.0, 181.0, 190.0])


@pytest.mark.parametrize("values, lo, expected", [
    ([350.0, 355.0, 5.0, 10.0], 0.0, [-10.0, -5.0, 5.0, 10.0]),        # yaw up through north
    ([10.0, 5.0, 355.0, 350.0], 0.0, [370.0, 365.0, 355.0, 350.0]),    # yaw down through north
    ([170.0, 179.0, -179.0, -170.0], -180.0, [-190.0, -181.0, -179.0, -170.0]),  # roll over the top
    ([-30.0, 0.0, 45.0], -180.0, [-30.0, 0.0, 45.0]),                  # no wrap: untouched
])
def test_hand_cases(values, lo, expected):
    assert np.allclose(continuous_angle_deg(np.array(values), (lo, lo + 360.0)), expected)


@pytest.mark.parametrize("column", ["yaw_deg", "roll_deg"])
def test_no_stroke_of_half_a_turn_remains_and_every_point_is_kept(column):
    lo, hi = DRAWN_RANGES_DEG[column]
    rng = np.random.default_rng(5)
    for _ in range(20):
        wrapped = _wrap(_walk(rng), lo)
        assert np.abs(np.diff(wrapped)).max() > 180.0  # the walk does cross the wrap
        drawn = continuous_angle_deg(wrapped, (lo, hi))
        assert len(drawn) == len(wrapped)
        assert np.abs(np.diff(drawn)).max() < 180.0
        assert np.allclose(_wrap(drawn, lo), wrapped)  # each point is its sample, a whole turn away at most
        assert lo <= drawn[-1] < hi  # the newest reads true on the axis


def test_pitch_within_its_range_is_drawn_as_it_is():
    pitch = 89.0 * np.sin(np.linspace(0, 20, 500))
    assert np.array_equal(continuous_angle_deg(pitch, DRAWN_RANGES_DEG["pitch_deg"]), pitch)


class _Gui:
    def add_uplot(self, data, **_kwargs):
        return types.SimpleNamespace(data=data)


def test_the_angles_chart_sends_no_wrap_stroke_and_keeps_its_time_column():
    n = 3000  # more than MAX_POINTS: the chart thins
    t = np.arange(n) * 0.01
    chart = np.full((n, len(CHART_COLUMNS)), np.nan)
    chart[:, CHART_INDEX["t_s"]] = t
    chart[:, CHART_INDEX["yaw_deg"]] = (t * 90.0) % 360.0  # 2.7 turns at 90 °/s
    chart[:, CHART_INDEX["roll_deg"]] = _wrap(180.0 + 20.0 * np.sin(t), -180.0)  # upside down, rocking
    chart[:, CHART_INDEX["pitch_deg"]] = 10.0 * np.cos(t)
    angles = AnglesChart(_Gui())
    angles.update(chart)
    ts, yaw, pitch, roll = angles.handle.data
    assert 2 < len(ts) <= 500 and ts[-1] == t[-1] and np.all(np.diff(ts) > 0)
    for drawn in (yaw, roll):
        assert np.abs(np.diff(drawn)).max() < 180.0
    assert lo_hi(yaw[-1], (0.0, 360.0)) and lo_hi(roll[-1], (-180.0, 180.0))
    assert np.isclose(yaw[-1], chart[-1, CHART_INDEX["yaw_deg"]])
    assert np.allclose(pitch, 10.0 * np.cos(ts))


def lo_hi(x, rng):
    return rng[0] <= x < rng[1]


# -- the two boards' differences --------------------------------------------------------------------------------
# The difference is the relative rotation, not Euler differences: see tests/test_multiboard_layout.py for
# gimbal lock; here the wraps.

def test_two_boards_four_degrees_apart_differ_by_four_degrees_all_the_way_round():
    diffs = Differences()
    for i, heading in enumerate(np.arange(0.0, 720.0, 1.0)):  # the yaw passes its wrap twice
        qa = (math.cos(math.radians(heading) / 2), 0.0, 0.0, math.sin(math.radians(heading) / 2))
        qb = (math.cos(math.radians(heading + 4) / 2), 0.0, 0.0, math.sin(math.radians(heading + 4) / 2))
        diffs.add(float(i), qa, qb)
    _t, angle, about_x, about_y, about_z = diffs.arrays()
    assert np.allclose(angle, 4.0, atol=1e-6) and np.allclose(about_z, 4.0, atol=1e-6)
    assert np.allclose(about_x, 0.0, atol=1e-6) and np.allclose(about_y, 0.0, atol=1e-6)


def test_differences_against_scipy_for_random_pairs():
    from scipy.spatial.transform import Rotation

    from tests.rotation_oracle import rotation, wxyz

    a = Rotation.random(500, random_state=3)
    b = a * Rotation.from_rotvec(np.random.default_rng(4).normal(0.0, 0.3, (500, 3)))
    diffs = Differences(history=500)
    for k in range(500):
        diffs.add(float(k), wxyz(a[k]), wxyz(b[k]) * (-1.0 if k % 2 else 1.0))  # either sign of q is the pose
    _t, angle, *axes = diffs.arrays()
    rel = rotation(wxyz(a)).inv() * rotation(wxyz(b))
    assert np.allclose(angle, np.degrees(rel.magnitude()), atol=1e-9)
    assert np.allclose(np.column_stack(axes), np.degrees(rel.as_rotvec()), atol=1e-9)


# -- the chart's time after a seek ------------------------------------------------------------------------------

def test_chart_offset_anchors_a_replay_only():
    assert chart_offset_s(None, 12.5) == 0.0
    assert chart_offset_s(30.0, 0.0) == 30.0
    assert chart_offset_s(30.0, 1000.25) == pytest.approx(-970.25)  # a host clock: chart t = 30 at this sample
    assert chart_offset_s(30.0, math.nan) == 0.0


def test_after_a_seek_the_chart_reads_the_recording_time(tmp_path):
    path = tmp_path / "s.sfr"
    live = _record(path, 6.0)
    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    pipe.start(f"replay://{path}?speed=max&hold=1")
    try:
        assert _wait(lambda: (pipe.snapshot().replay or {}).get("paused"))
        held = pipe.snapshot().samples_total
        seek_s = pipe.snapshot().replay["duration_s"] * 0.5
        pipe.post(Command("replay_seek", {"fraction": 0.5}))
        pipe.post(Command("replay_play"))
        assert _wait(lambda: pipe.snapshot().replay["paused"] and pipe.snapshot().samples_total >= held + 250)
        t = pipe.snapshot().chart[:, CHART_INDEX["t_s"]]
        assert len(t) > 250
        assert t[0] == pytest.approx(seek_s, abs=0.05)  # not ~0, where the new decoder's clock starts
        assert t[-1] == pytest.approx(live[-1].t_s, abs=0.05)
        assert np.all(np.diff(t) > 0)
    finally:
        pipe.stop()
