"""Many tabs at once, as headless websocket clients (no browser): every control tab and every viewer gets poses,
and a tab whose view fails to build is told so and built again (issue 29, item 1)."""

from __future__ import annotations

import logging
import time
from types import SimpleNamespace

import pytest

import web.app as app_module
from tests.headless_clients import HeadlessTabs
from tests.studio_harness import InProcessStudio
from tests.waiting import wait_until

LAN_LOOPBACK = "127.0.0.2"
"""Loopback, but not a loopback name: the studio runs its LAN policy (tokens, viewers) on this machine only."""


@pytest.fixture
def studio(port, tmp_path):
    """Makes the one studio of a test (closed after it)."""
    made: dict[str, InProcessStudio] = {}
    yield lambda **kwargs: made.setdefault("studio", InProcessStudio(port, tmp_path, **kwargs))
    if made:
        made["studio"].close()


def _poses_after(tabs: HeadlessTabs, from_s: float) -> list[int]:
    return [sum(t >= from_s for t in r.poses_s) for r in tabs.records]


def test_every_control_tab_and_every_viewer_gets_poses(studio):
    s = studio(host=LAN_LOOPBACK)
    control, viewer = s.app.lan_urls(LAN_LOOPBACK)
    with HeadlessTabs(control, 3, viewer, 12) as tabs:
        assert wait_until(tabs.all_ready, timeout_s=180, poll_s=0.2), [(r.role, r.panel_s, len(r.poses_s), r.error)
                                                                      for r in tabs.records]
        assert [r.error for r in tabs.records] == [None] * 15
        assert wait_until(lambda: sorted(t.read_only for t in s.app.tabs) == [False] * 3 + [True] * 12,
                          timeout_s=60)
        # a control tab draws its own board; the viewers all watch the broadcast one
        assert [r.own_board for r in tabs.records] == [True] * 3 + [False] * 12
        since_s = time.monotonic()
        assert wait_until(lambda: min(_poses_after(tabs, since_s)) >= 10, timeout_s=120, poll_s=0.2), \
            _poses_after(tabs, since_s)
        # the broadcast scene's windows were encoded once for many tabs, and the control tabs were spared the
        # viewers' pose their own board hides (web.broadcast_wire)
        assert s.app.wire.shadowing == {t.client.client_id for t in s.app.tabs if not t.read_only}
        assert s.app.wire.spared > 0 and s.app.wire.served > 2 * s.app.wire.encoded
        # the viewers' one set of charts (web.viewer_charts) shows in every viewer's tab and in no control tab,
        # and no tab was sent an update of a GUI component before the component itself
        assert ["Charts" in r.shown_folders() for r in tabs.records] == [False] * 3 + [True] * 12
        assert [r.stray_updates for r in tabs.records] == [0] * 15
    assert s.app.build_failures == 0


class _FailsFirst(app_module.TabView):
    """A tab view whose first builds fail after its panel was half sent."""

    failures_left = 1
    built: list = []

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        type(self).built.append(self)
        if type(self).failures_left > 0:
            type(self).failures_left -= 1
            raise RuntimeError("a deliberate failure")


@pytest.mark.parametrize("failures", [1, app_module.BUILD_ATTEMPTS])
def test_a_tab_that_fails_to_build_is_told_and_built_again(studio, monkeypatch, caplog, failures):
    monkeypatch.setattr(_FailsFirst, "failures_left", failures)
    monkeypatch.setattr(_FailsFirst, "built", [])
    monkeypatch.setattr(app_module, "TabView", _FailsFirst)
    s = studio()
    caplog.set_level(logging.WARNING, logger="web.app")
    with HeadlessTabs(s.app.url, 1) as tabs:
        record = tabs.records[0]
        assert wait_until(lambda: s.app.build_failures == failures and len(record.notifications) == failures,
                          timeout_s=120, poll_s=0.1), (s.app.build_failures, record.notifications)
        assert all("did not build" in n and "a deliberate failure" in n for n in record.notifications)
        assert "failed to build" in caplog.text and "a deliberate failure" in caplog.text
        failed = _FailsFirst.built[:failures]
        assert all(v.panel.status._impl.removed for v in failed), "a failed build's panel is taken away"
        if failures < app_module.BUILD_ATTEMPTS:
            assert "Building it again" in record.notifications[0]
            assert wait_until(lambda: [t for t in s.app.tabs] == _FailsFirst.built[failures:], timeout_s=60)
            since = len(record.poses_s)
            assert wait_until(lambda: len(record.poses_s) >= since + 10, timeout_s=120, poll_s=0.1)
        else:
            assert "Reload the page" in record.notifications[-1]
            assert s.app.tabs == [] and len(_FailsFirst.built) == failures


def _tab(client_id: int, read_only: bool, charts: bool = True) -> SimpleNamespace:
    return SimpleNamespace(client=SimpleNamespace(client_id=client_id), read_only=read_only,
                           angles=object() if charts else None)


def test_viewers_take_turns_redrawing_their_charts_and_control_tabs_redraw_every_time():
    control = _tab(0, read_only=False)
    viewers = [_tab(i, read_only=True) for i in range(1, 5)]
    demo_viewer = _tab(5, read_only=True, charts=False)  # the demo's readout follows the board at the chart rate
    app = SimpleNamespace(chart_refreshes=0)
    drawn = {id(t): 0 for t in [control, *viewers, demo_viewer]}
    per_refresh = []
    for _ in range(10):
        app.chart_refreshes += 1
        due = {id(t): app_module.StudioApp.parts_due(app, t, {"chart", "panel"}) for t in [control, *viewers,
                                                                                         demo_viewer]}
        assert all("panel" in parts for parts in due.values()), "every tab's panel at the panel rate"
        for key, parts in due.items():
            drawn[key] += "chart" in parts
        per_refresh.append(sum("chart" in due[id(v)] for v in viewers))
        # a panel-only refresh takes nothing from anyone
        assert all(app_module.StudioApp.parts_due(app, t, {"panel"}) == {"panel"} for t in [control, *viewers])
    assert drawn[id(control)] == 10 and drawn[id(demo_viewer)] == 10
    assert [drawn[id(v)] for v in viewers] == [10 // app_module.VIEWER_CHART_EVERY] * 4
    assert per_refresh == [len(viewers) // app_module.VIEWER_CHART_EVERY] * 10, "half the viewers on each refresh"
