"""What many tabs share and skip so that sixty of them stream at full rate (issue 29, item 1): viser's casts made cheap
but unchanged, the viewers' pose on two refreshes of three, the timing figures and the readout computed once."""

from __future__ import annotations

import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import get_type_hints

import numpy as np
import numpy.typing as npt
import pytest
from viser import _messages as viser_messages

import web.app as app_module
from tests.test_still_span import FakeGui, board, session
from web import refresh_clock, viser_casts
from web.evaluate import TIMING_REFRESH_S, EvaluateTab, LiveTiming

F64 = npt.NDArray[np.float64]


class _ViserOwn:
    _cast_value_recursive = viser_casts.ORIGINAL_CAST  # it recurses through self


@pytest.mark.parametrize("hint, value, prop", [
    (F64, [1, 2, 3], "points"),
    (npt.NDArray[np.float32], np.arange(4, dtype=np.float64), "points"),
    (npt.NDArray[np.float16], (0.5, 1.5), "points"),
    (npt.NDArray[np.uint8], np.array([[0.0, 0.5, 1.0]]), "colors"),
    (npt.NDArray[np.uint8], np.array([[0, 300, 20]]), "colors"),
    (npt.NDArray[np.uint8], np.array([1, 2], dtype=np.int64), "faces"),  # not a colour: as it is
    (tuple[F64, ...], (np.arange(3, dtype=np.int32), [0.5, 1.5, 2.5]), "data"),  # a chart's data
    (tuple[float, ...], (1.0, 2.0), "wxyz"),
    (str, "<b>status</b>", "content"),
    (tuple[int, int], (1, 2), "position"),
])
def test_the_cheap_cast_gives_what_viser_s_own_gives(hint, value, prop):
    ours = viser_casts.cast_value(None, hint, value, prop)
    theirs = _ViserOwn()._cast_value_recursive(hint, value, prop)
    assert type(ours) is type(theirs)
    if isinstance(theirs, tuple):
        assert len(ours) == len(theirs)
        for a, b in zip(ours, theirs):
            assert type(a) is type(b) and getattr(a, "dtype", None) == getattr(b, "dtype", None)
            np.testing.assert_array_equal(a, b)
    elif isinstance(theirs, np.ndarray):
        assert ours.dtype == theirs.dtype
        np.testing.assert_array_equal(ours, theirs)
    else:
        assert ours == theirs


def test_each_props_class_s_hints_are_read_once_and_are_typing_s():
    viser_casts.props_hints.cache_clear()
    for props in (viser_messages.GuiHtmlProps, viser_messages.GuiUplotProps):
        assert viser_casts.props_hints(props) == get_type_hints(props)
        assert viser_casts.props_hints(props) is viser_casts.props_hints(props)
    assert viser_casts.props_hints.cache_info().misses == 2


def test_the_viewers_pose_is_drawn_on_two_pose_refreshes_of_three():
    app = SimpleNamespace(pose_refreshes=0)
    due = []
    for _ in range(60):  # one second at the default 60 Hz
        due.append(app_module.StudioApp.viewers_pose_due(app))
        app.pose_refreshes += 1
    assert sum(due) == 40, "40 a second for the viewers, above their 30"
    assert "000" not in "".join(str(int(d)) for d in due) and "00" not in "".join(str(int(d)) for d in due), \
        "never two refreshes in a row without the viewers' pose"


@dataclass
class _CountingPipeline:
    arrays: object
    calls: int = 0

    def history(self, last=None):
        self.calls += 1
        return self.arrays


def test_ten_tabs_timing_figures_are_computed_once_a_refresh_period(monkeypatch):
    t, accel, gyro = board(20.0, ())
    pipeline = _CountingPipeline(session(t, accel, gyro))
    now = [100.0]
    monkeypatch.setattr("web.evaluate.time.monotonic", lambda: now[0])
    timing = LiveTiming(pipeline)
    tabs = [EvaluateTab(FakeGui(), pipeline, timing) for _ in range(10)]
    for tab in tabs:
        tab.refresh()
    assert pipeline.calls == 1
    assert all("rate **" in tab.timing.content and tab.timing.content == tabs[0].timing.content for tab in tabs)
    assert all(len(tab.histogram.data[0]) > 2 for tab in tabs)
    now[0] += TIMING_REFRESH_S / 2
    for tab in tabs:
        tab.refresh()
    assert pipeline.calls == 1, "nothing recomputed within the period"
    now[0] += TIMING_REFRESH_S
    for tab in tabs:
        tab.refresh()
    assert pipeline.calls == 2
    alone = EvaluateTab(FakeGui(), pipeline)  # a tab lent none computes its own, as before
    alone.refresh()
    assert pipeline.calls == 3 and alone.timing.content == tabs[0].timing.content


def test_install_puts_both_in_viser_s_handle_base_and_can_be_repeated():
    from viser._assignable_props_api import AssignablePropsBase

    viser_casts.install()
    viser_casts.install()
    assert AssignablePropsBase._cast_value_recursive is viser_casts.cast_value
    handle = SimpleNamespace(_impl=SimpleNamespace(props=viser_messages.GuiHtmlProps.__new__(viser_messages.GuiHtmlProps)))
    assert AssignablePropsBase._prop_hints.fget(handle) == get_type_hints(viser_messages.GuiHtmlProps)


def test_the_broadcast_pose_is_drawn_only_while_a_viewer_watches(port, tmp_path):
    from tests.headless_clients import HeadlessTabs
    from tests.studio_harness import InProcessStudio
    from tests.waiting import wait_until

    lan = "127.0.0.2"  # loopback, but not a loopback name: the LAN policy, with its viewer link
    studio = InProcessStudio(port, tmp_path, host=lan)
    try:
        drawn = []
        view = studio.app.viewer_pose
        original = view.show
        view.show = lambda q: (drawn.append(q), original(q))
        control, viewer = studio.app.lan_urls(lan)
        with HeadlessTabs(control, 1) as alone:
            assert wait_until(alone.all_ready, timeout_s=120, poll_s=0.1), alone.records
            poses = len(alone.records[0].poses_s)
            assert wait_until(lambda: len(alone.records[0].poses_s) >= poses + 20, timeout_s=60, poll_s=0.1)
            assert drawn == [], "a control tab alone: its own pose only"
            with HeadlessTabs(control, 0, viewer, 1) as watching:
                assert wait_until(watching.all_ready, timeout_s=120, poll_s=0.1), watching.records
                since = len(watching.records[0].poses_s)
                assert wait_until(lambda: len(watching.records[0].poses_s) >= since + 10, timeout_s=60, poll_s=0.1)
            assert len(drawn) >= 10
    finally:
        studio.close()


def test_charts_and_panels_take_at_most_their_share_of_each_pose_period(port):
    from studio.pipeline import Pipeline

    app = app_module.StudioApp(Pipeline(), port=port)
    calls = []
    try:
        app.refresh = lambda parts, deadline_s=None: calls.append((set(parts), deadline_s - time.monotonic()))
        app.work_through = lambda deadline_s=None: calls.append((set(), deadline_s - time.monotonic()))
        app.serve(duration_s=0.5)
    finally:
        app.close()
    period_s = app.periods_s["pose"]
    poses = [left for parts, left in calls if "pose" in parts]
    assert len(poses) >= 10
    assert all(left <= app_module.SLOW_WORK_SHARE * period_s + 1e-3 for _parts, left in calls), calls
    assert max(poses) > 0.5 * app_module.SLOW_WORK_SHARE * period_s, "a share to work in after each pose"



@pytest.mark.parametrize("due_s, now_s, expected_s", [
    (1.0, 1.003, 1.1),  # 3 ms late: the next at its own time, not 3 ms later
    (1.0, 1.0, 1.1),
    (1.0, 1.1, 1.2),  # exactly at the next one's time: that one is taken now, the one after is next
    (1.0, 1.25, 1.3),  # a stall of two periods: the missed ones are skipped, the grid kept
])
def test_a_late_refresh_is_followed_by_the_next_at_its_time_on_the_grid(due_s, now_s, expected_s):
    assert refresh_clock.next_due_s(due_s, 0.1, now_s) == pytest.approx(expected_s)


def test_the_refresh_clock_takes_each_part_when_due_and_skips_what_it_missed():
    clock = refresh_clock.RefreshClock({"pose": 0.1, "panel": 0.25}, start_s=0.0)
    assert clock.take_due(0.0) == {"pose", "panel"}
    assert clock.take_due(0.05) == set()
    assert clock.take_due(0.104) == {"pose"} and clock.next_s() == pytest.approx(0.2)
    assert clock.take_due(0.52) == {"pose", "panel"}  # pose 0.2-0.5 and panel 0.25-0.5 came late
    assert clock.due_s == pytest.approx({"pose": 0.6, "panel": 0.75})


def test_poses_keep_their_rate_when_each_refresh_runs_late(port):
    """Every second pose refresh here runs 25 ms (a busy machine's late one): counted from when each ran, the one
    after it came a whole period later, 60 a second became 2 / (25 + 16.7 ms) = 48; on the grid the one after a late
    refresh runs at once and the next at its own time, 60 a second."""
    from studio.pipeline import Pipeline

    app = app_module.StudioApp(Pipeline(), port=port)
    poses = []

    def refresh(parts, deadline_s=None):
        if "pose" in parts:
            poses.append(time.monotonic())
            if len(poses) % 2:
                time.sleep(0.025)
    try:
        app.refresh = refresh
        app.work_through = lambda deadline_s=None: None
        app.serve(duration_s=2.0)
    finally:
        app.close()
    rate_hz = (len(poses) - 1) / (poses[-1] - poses[0])
    assert rate_hz > 54, rate_hz


def test_a_due_pose_refresh_first_waits_a_short_while_for_the_next_sample(port):
    from studio.pipeline import Pipeline

    app = app_module.StudioApp(Pipeline(), port=port)
    calls = []
    try:
        app.pipeline.wait_for_next_sample = lambda timeout_s: calls.append(("wait", timeout_s))
        app.refresh = lambda parts, deadline_s=None: calls.append(("refresh", "pose" in parts))
        app.work_through = lambda deadline_s=None: None
        app.serve(duration_s=0.3)
    finally:
        app.close()
    poses = [i for i, call in enumerate(calls) if call == ("refresh", True)]
    assert len(poses) >= 5
    wait_s = refresh_clock.SAMPLE_WAIT_SHARE * app.periods_s["pose"]
    assert all(calls[i - 1] == ("wait", wait_s) for i in poses), calls
    assert wait_s + app_module.SLOW_WORK_SHARE * app.periods_s["pose"] < app.periods_s["pose"], \
        "the wait and the charts' and panels' share fit in one pose period, with room left for viser's loop"
    assert all(kind == "refresh" or calls[i + 1] == ("refresh", True) for i, (kind, _) in enumerate(calls[:-1]))
