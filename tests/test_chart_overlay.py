"""Every algorithm's angle history in the pipeline, and the angles chart overlaying chosen algorithms from it."""

from __future__ import annotations

import math
import time
import types

import numpy as np
import pytest

from studio.device import Device
from studio.pipeline import (PipelineParams, ANGLE_HISTORY_ALGORITHMS, ANGLE_HISTORY_COLUMNS, BOARD_FUSION, CHART_COLUMNS,
                             CHART_INDEX, Command, Listener, Pipeline, PoseSnapshot, StudioSnapshot,
                             angle_history_index)
from studio.samples import BoardInfo, Sample
from tests.test_pipeline import ScriptedDevice
from tests.test_replay import _record
from tests.waiting import wait_until
from web.charts import DRAWN_RANGES_DEG, MAX_POINTS, OVERLAY_WIDTH_PX, AnglesChart, continuous_angle_deg, thin
from web.compare import ghost_colour

REFERENCE = ("vqf", "vqf6d", "fusion", "fusion6d")


class Deliveries(Listener):
    """What the pipeline hands its listeners: each sample's orientations, in order."""

    def __init__(self) -> None:
        self.orientations: list[dict] = []

    def on_sample(self, sample, orientations) -> None:
        self.orientations.append(dict(orientations))


def _turning(n: int, rate_hz: float = 100.0) -> list[Sample]:
    """A board turning about its z axis at 90 °/s (its yaw wraps), which also sends its own quaternion."""
    out = []
    for i in range(n):
        t = i / rate_hz
        half = math.radians(90.0 * t) / 2.0
        heading = math.radians(-90.0 * t)
        out.append(Sample(t, i, accel_g=(0.0, 0.0, 1.0), gyro_dps=(0.0, 0.0, 90.0),
                          mag_ut=(20.0 * math.cos(heading), 20.0 * math.sin(heading), -40.0),
                          quat_wxyz=(math.cos(half), 0.0, 0.0, math.sin(half)), host_t_s=time.monotonic()))
    return out


def _expected_row(orientations: dict) -> list[float]:
    row = []
    for name in ANGLE_HISTORY_ALGORITHMS:
        o = orientations.get(name)
        row += [math.nan] * 3 if o is None else [o.roll_deg, o.pitch_deg, o.yaw_deg]
    return row


# -- the pipeline's history ---------------------------------------------------------------------------------------

def test_the_columns_name_every_estimator_and_the_board_in_a_fixed_order():
    assert ANGLE_HISTORY_COLUMNS[0] == "t_s"
    assert len(ANGLE_HISTORY_COLUMNS) == 1 + 3 * len(ANGLE_HISTORY_ALGORITHMS)
    assert set(REFERENCE) <= set(ANGLE_HISTORY_ALGORITHMS) and BOARD_FUSION in ANGLE_HISTORY_ALGORITHMS
    for name in ANGLE_HISTORY_ALGORITHMS:
        i = angle_history_index(name)
        assert ANGLE_HISTORY_COLUMNS[i:i + 3] == (f"roll_deg:{name}", f"pitch_deg:{name}", f"yaw_deg:{name}")


def test_the_history_holds_what_each_estimator_returned_row_for_row_with_the_chart():
    samples = _turning(600)
    device = ScriptedDevice([[BoardInfo("test", name="B1", rate_hz=100.0)], samples[:300], samples[300:]],
                            close_at_end=False)
    # Every sample must be fused to compare row for row: a loaded machine fusing 600 samples handed over at
    # once would shed those past max_behind_s (the backlog's own tests cover shedding).
    pipe = Pipeline(PipelineParams(max_behind_s=math.inf), opener=lambda url, dialect: device)
    seen = Deliveries()
    pipe.subscribe(seen)
    pipe.start("test://")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total == len(samples), 120)
    finally:
        pipe.stop()
    snap = pipe.snapshot()
    history = snap.angle_history
    assert history.shape == (len(samples), len(ANGLE_HISTORY_COLUMNS)) and not history.flags.writeable
    assert len(seen.orientations) == len(samples)
    expected = np.array([_expected_row(o) for o in seen.orientations])
    assert np.array_equal(history[:, 1:], expected, equal_nan=True)
    # the chart's time, offset and all, on the same rows
    assert np.array_equal(history[:, 0], snap.chart[:, CHART_INDEX["t_s"]])
    selected = angle_history_index(snap.algorithm)
    chart_rpy = snap.chart[:, [CHART_INDEX["roll_deg"], CHART_INDEX["pitch_deg"], CHART_INDEX["yaw_deg"]]]
    assert np.array_equal(history[:, selected:selected + 3], chart_rpy, equal_nan=True)
    for name in (*REFERENCE, BOARD_FUSION, "gyro"):  # the reference algorithms and the board's own are kept too
        col = angle_history_index(name)
        assert np.isfinite(history[-100:, col:col + 3]).all(), name


def test_the_history_follows_a_simulated_board(tmp_path):
    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    seen = Deliveries()
    pipe.subscribe(seen)
    pipe.start("sim://?seed=3")
    try:
        assert wait_until(lambda: pipe.snapshot().samples_total >= 200, 60)
    finally:
        pipe.stop()
    snap = pipe.snapshot()
    assert len(seen.orientations) == snap.samples_total == len(snap.angle_history)
    expected = np.array([_expected_row(o) for o in seen.orientations])
    assert np.array_equal(snap.angle_history[:, 1:], expected, equal_nan=True)
    vqf = angle_history_index("vqf")
    assert np.isfinite(snap.angle_history[-50:, vqf:vqf + 3]).all()


def _cleared_with_the_chart(pipe: Pipeline, command: Command, done) -> None:
    assert len(pipe.snapshot().angle_history) > 0
    pipe.post(command)
    assert wait_until(lambda: done(pipe.snapshot()), 60), command
    snap = pipe.snapshot()
    assert len(snap.chart) == len(snap.angle_history) == 0, command


def test_the_history_is_cleared_whenever_the_chart_is():
    batches = [_turning(50) for _ in range(4)]
    device = ScriptedDevice([batches[0]], close_at_end=False)
    pipe = Pipeline(opener=lambda url, dialect: device)
    pipe.start("test://")
    try:
        steps = [(Command("select_algorithm", {"name": "vqf"}), lambda s: s.algorithm == "vqf"),
                 (Command("select_frame", {"frame": "Win8"}), lambda s: s.frame == "Win8"),
                 (Command("connect", {"url": "test://again"}), lambda s: s.device_url == "test://again")]
        total = 50
        for i, (command, done) in enumerate(steps):
            assert wait_until(lambda: pipe.snapshot().samples_total >= total, 60)
            _cleared_with_the_chart(pipe, command, done)
            total = (0 if command.name == "connect" else total) + 50
            device.batches.append(batches[i + 1])
        assert wait_until(lambda: len(pipe.snapshot().angle_history) == 50, 60)
        snap = pipe.snapshot()
        assert np.array_equal(snap.angle_history[:, 0], snap.chart[:, CHART_INDEX["t_s"]])
    finally:
        pipe.stop()


def test_after_a_seek_the_history_starts_again_on_the_chart_time(tmp_path):
    path = tmp_path / "s.sfr"
    _record(path, 6.0)
    pipe = Pipeline(opener=lambda u, d: Device.open(u, d))
    pipe.start(f"replay://{path}?speed=max&hold=1")
    try:
        assert wait_until(lambda: (pipe.snapshot().replay or {}).get("paused"), 60)
        held = pipe.snapshot().samples_total
        assert len(pipe.snapshot().angle_history) == held > 0
        pipe.post(Command("replay_seek", {"fraction": 0.5}))
        pipe.post(Command("replay_play"))
        assert wait_until(lambda: pipe.snapshot().replay["paused"] and pipe.snapshot().samples_total >= held + 250,
                          30)
        snap = pipe.snapshot()
        assert len(snap.angle_history) == len(snap.chart) < snap.samples_total  # cleared at the seek
        assert np.array_equal(snap.angle_history[:, 0], snap.chart[:, CHART_INDEX["t_s"]])
        assert snap.angle_history[0, 0] == pytest.approx(snap.replay["duration_s"] * 0.5, abs=0.05)
    finally:
        pipe.stop()


def test_only_the_full_snapshot_carries_the_history():
    assert "angle_history" in StudioSnapshot.__dataclass_fields__
    assert "angle_history" not in PoseSnapshot.__dataclass_fields__


# -- the chart's overlay -----------------------------------------------------------------------------------------

class _Handle:
    """A uPlot handle that records each assignment, in order."""

    def __init__(self, data, series) -> None:
        object.__setattr__(self, "log", [])
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "series", series)

    def __setattr__(self, name, value) -> None:
        self.log.append((name, len(value)))
        object.__setattr__(self, name, value)


class _Gui:
    def add_uplot(self, data, series, **_kwargs):
        return _Handle(data, series)


def _windows(n: int = 3000, seed: int = 4):
    """A chart window and its angle history: every algorithm turning its own way, the selected yaw NaN at times."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.005 + 42.0
    chart = np.full((n, len(CHART_COLUMNS)), np.nan)
    history = np.full((n, len(ANGLE_HISTORY_COLUMNS)), np.nan)
    chart[:, CHART_INDEX["t_s"]] = history[:, 0] = t
    for name in ANGLE_HISTORY_ALGORITHMS:
        col = angle_history_index(name)
        history[:, col] = (np.cumsum(rng.uniform(-20, 20, n)) + 180.0) % 360.0 - 180.0  # roll over the top
        history[:, col + 1] = 60.0 * np.sin(t + rng.uniform(0, 6))
        history[:, col + 2] = (t * rng.uniform(50, 150)) % 360.0  # yaw through north, turns at a time
    sel = angle_history_index("kalman9")
    for i, angle in enumerate(("roll_deg", "pitch_deg", "yaw_deg")):
        chart[:, CHART_INDEX[angle]] = history[:, sel + i]
    chart[100:140, CHART_INDEX["yaw_deg"]] = np.nan  # the selected one gave no orientation there
    history[:20, angle_history_index("vqf"):angle_history_index("vqf") + 3] = np.nan  # vqf not yet started
    return chart, history


def test_each_overlaid_series_is_its_history_drawn_as_the_selected_one_is_and_thinned_on_the_same_rows():
    chart, history = _windows()
    angles = AnglesChart(_Gui())
    angles.update(chart, history, ["vqf", "gyro"], "kalman9")
    data = angles.handle.data
    assert len(data) == len(angles.handle.series) == 1 + 3 + 3 * 2
    drawable = ~np.isnan(chart[:, CHART_INDEX["yaw_deg"]])
    keep = thin(np.arange(drawable.sum()))
    assert len(keep) <= MAX_POINTS
    assert np.array_equal(data[0], chart[drawable, CHART_INDEX["t_s"]][keep])
    for k, column in enumerate(("yaw_deg", "pitch_deg", "roll_deg")):  # the selected one, drawn as before
        expected = continuous_angle_deg(chart[drawable, CHART_INDEX[column]], DRAWN_RANGES_DEG[column])[keep]
        assert np.array_equal(data[1 + k], expected, equal_nan=True)
    offsets = {"roll_deg": 0, "pitch_deg": 1, "yaw_deg": 2}
    i = 4
    for name in ("vqf", "gyro"):
        for column in ("yaw_deg", "pitch_deg", "roll_deg"):
            raw = history[drawable, angle_history_index(name) + offsets[column]]
            assert np.array_equal(data[i], continuous_angle_deg(raw, DRAWN_RANGES_DEG[column])[keep], equal_nan=True)
            assert np.abs(np.diff(data[i][np.isfinite(data[i])])).max() < 180.0  # no wrap stroke
            i += 1


def test_the_overlay_series_carry_the_algorithm_in_their_label_and_its_ghost_colour():
    chart, history = _windows()
    angles = AnglesChart(_Gui())
    angles.update(chart, history, ["vqf", "gyro"], "kalman9")
    series = angles.handle.series
    assert [s["label"] for s in series] == ["t [s]", "yaw", "pitch", "roll", "yaw · vqf", "pitch · vqf", "roll · vqf",
                                            "yaw · gyro", "pitch · gyro", "roll · gyro"]
    for s, name in zip(series[4:], ["vqf"] * 3 + ["gyro"] * 3):
        assert s["stroke"] == "#%02x%02x%02x" % ghost_colour(name)
        assert s["width"] == OVERLAY_WIDTH_PX < series[1]["width"] and len(s["dash"]) == 2
    assert len({tuple(s["dash"]) for s in series[4:7]}) == 3  # one colour: the dashes tell its angles apart


def test_the_selected_and_unknown_names_are_not_overlaid_and_unchanged_series_are_not_sent_again():
    chart, history = _windows()
    angles = AnglesChart(_Gui())
    angles.update(chart, history, ["kalman9", "nonesuch", "fusion", "fusion"], "kalman9")
    assert angles.overlaid == ("fusion",) and len(angles.handle.series) == 7
    angles.handle.log.clear()
    angles.update(chart, history, ["kalman9", "fusion"], "kalman9")
    assert angles.handle.log == [("data", 7)]
    angles.update(chart, None, ["fusion"], "kalman9")  # no history: nothing to overlay
    assert angles.overlaid == () and len(angles.handle.series) == len(angles.handle.data) == 4


def test_the_page_never_holds_more_series_than_data_arrays():
    chart, history = _windows()
    angles = AnglesChart(_Gui())
    angles.handle.log.clear()
    angles.update(chart, history, ["vqf", "gyro"], "kalman9")  # more: the data first
    angles.update(chart, history, ["vqf"], "kalman9")  # fewer: the series first
    angles.update(chart[:1], history[:1], [], "kalman9")  # nothing drawable yet: placeholders, as many
    assert angles.handle.log == [("data", 10), ("series", 10), ("series", 7), ("data", 7), ("series", 4), ("data", 4)]


def test_a_shorter_history_lines_up_by_its_newest_rows():
    chart, history = _windows(800)
    angles = AnglesChart(_Gui())
    angles.update(chart, history[300:], ["vqf"], "kalman9")
    full = AnglesChart(_Gui())
    full.update(chart, history, ["vqf"], "kalman9")
    got, want = angles.handle.data[4], full.handle.data[4]
    t = angles.handle.data[0]
    newer = t >= history[300, 0]
    assert np.isnan(got[~newer]).all()
    # unwrapped over a shorter stretch it may lie whole turns away; the angles themselves agree
    assert np.allclose((got[newer] - want[newer] + 180.0) % 360.0 - 180.0, 0.0)


def test_the_existing_chart_call_still_draws_the_selected_one_alone():
    chart, _history = _windows()
    angles = AnglesChart(types.SimpleNamespace(add_uplot=lambda data, **_k: types.SimpleNamespace(data=data)))
    angles.update(chart)
    assert len(angles.handle.data) == 4
