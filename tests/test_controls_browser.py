"""In the page (#29): controls that cannot act are not pressable, Connect asks before restarting a session,
errors are said in words, the tabs stand in one row with Charts and Evaluate as tabs of their own, the status
line keeps its height, and a replay is steered in seconds and shows the moment sought at once."""

from __future__ import annotations

import re
import time

import pytest

from studio.pipeline import Command
from tests.browser import dismiss_notifications, open_studio, open_tab, press
from tests.studio_harness import InProcessStudio
from tests.waiting import wait_until

pytestmark = pytest.mark.browser

TABS_JS = "() => [...document.querySelectorAll('[role=tab]')].map(t => [t.title, t.getBoundingClientRect().top])"
STATUS_HEIGHT_JS = "() => document.querySelector('[data-studio-status]').getBoundingClientRect().height"


def _has_text(page, text: str, timeout_ms: int = 90000) -> None:
    page.wait_for_function("(t) => document.body.innerText.includes(t)", arg=text, timeout=timeout_ms)


def _open(page, s: InProcessStudio) -> None:
    """Opens the studio `s` in `page` (1280×800) once it streams, its notifications closed."""
    page.set_viewport_size({"width": 1280, "height": 800})
    open_studio(page, s.app.url, timeout_ms=90000)
    assert wait_until(lambda: s.pipeline.snapshot().samples_total > 0 and len(s.app.tabs) == 1, 60)
    dismiss_notifications(page)


def _disabled(page, name: str) -> bool:
    return page.get_by_role("button", name=name, exact=True).is_disabled()


def test_controls_that_cannot_act_are_disabled_connect_asks_and_the_panel_reads(port, tmp_path, page):
    s = InProcessStudio(port, tmp_path)
    snap = s.pipeline.snapshot
    try:
        _open(page, s)

        # every tab in one row, Charts and Evaluate among them
        tabs = page.evaluate(TABS_JS)
        assert [t for t, _ in tabs] == ["Device", "Fusion", "Mag cal", "Accel/gyro", "Record", "Replay", "View",
                                        "Charts", "Evaluate"]
        assert len({round(top) for _, top in tabs}) == 1, tabs
        # the charts are in their tab only, not under every other one
        open_tab(page, "Charts")
        chart_title = page.get_by_text("Accelerometer [g]", exact=True)
        page.wait_for_function("() => document.body.innerText.includes('Accelerometer [g]')", timeout=60000)
        assert chart_title.is_visible()
        open_tab(page, "Record")
        assert not chart_title.is_visible() and not page.get_by_text("Analyse noise (keep the board still)").is_visible()

        # nothing to stop, mark, accept or capture on a board that is not an NXP one: not pressable
        assert _disabled(page, "Stop") and _disabled(page, "Add marker")
        assert not _disabled(page, "Start recording")
        open_tab(page, "Accel/gyro")
        assert _disabled(page, "Capture on the NXP board") and _disabled(page, "Accept gyro offset")
        open_tab(page, "Mag cal")
        assert _disabled(page, "Accept") and snap().calibration.magnetic is None

        # a failed command is said in words, and no internal name stays in the status line
        s.pipeline.post(Command("mag_accept"))
        _has_text(page, "Could not accept the magnetic calibration")
        status = page.locator("[data-studio-status]").inner_text()
        assert "mag_accept" not in status and "last error" not in status

        # the status line keeps its height whatever it says
        height = page.evaluate(STATUS_HEIGHT_JS)
        s.app.display_error = "the studio's display loop stopped: " + "a very long reason, " * 30
        page.wait_for_function("() => document.querySelector('[data-studio-status]').dataset.studioStatus "
                               "=== 'error'", timeout=90000)
        assert page.evaluate(STATUS_HEIGHT_JS) == pytest.approx(height, abs=0.5)
        s.app.display_error = None

        # Connect on a connected board asks first; keeping the session changes nothing
        open_tab(page, "Device")
        connect = page.get_by_role("button", name="Connect", exact=True)
        press(page, connect, lambda: page.get_by_text("Restart the session?").count() > 0)
        before = snap().samples_total
        press(page, page.get_by_role("button", name="Keep this session"),
              lambda: page.get_by_text("Restart the session?").count() == 0)
        assert snap().samples_total >= before
        press(page, connect, lambda: page.get_by_text("Restart the session?").count() > 0)
        grown = snap().samples_total
        press(page, page.get_by_role("button", name="Connect and restart"),
              lambda: snap().samples_total < grown)
        assert wait_until(lambda: snap().samples_total > 300, 60)  # streaming again, 3 s of it
        _has_text(page, "period jitter")
        jitter_ms = float(re.search(r"period jitter ([\d.]+) ms", page.inner_text("body")).group(1))
        assert jitter_ms < 50.0, jitter_ms  # not the gap between the two sessions (35655.69 ms)
    finally:
        s.close()


def test_a_replay_is_steered_in_seconds_and_shows_the_moment_sought(port, tmp_path, page):
    from tests.test_replay import _record

    path = tmp_path / "bench.sfr"
    _record(path, 20.0)
    # a fifth of real time: 100 s to play, so that a slow page still finds it playing
    s = InProcessStudio(port, tmp_path, url=f"replay://{path}?speed=0.2&hold=1&wait=page")
    snap = s.pipeline.snapshot
    try:
        _open(page, s)
        replay = s.app.tabs[0].panel.replay
        status = page.locator("[data-studio-status]")
        page.wait_for_function("() => document.querySelector('[data-studio-status]').innerText"
                               ".includes('bench.sfr')", timeout=90000)
        assert "?speed" not in status.inner_text() and "wait=page" not in status.inner_text()

        open_tab(page, "Replay")
        glyph_js = "b => (b.querySelector('svg') || b).outerHTML.replace(/Pause|Play/g, '')"
        pause = page.get_by_role("button", name="Pause", exact=True)
        pause_glyph = pause.evaluate(glyph_js)
        press(page, pause, lambda: snap().replay["paused"])
        play = page.get_by_role("button", name="Play", exact=True)
        play.wait_for(timeout=90000)
        assert play.evaluate(glyph_js) != pause_glyph  # a glyph of its own for each

        # the position is in seconds: the slider spans the recording's length
        assert wait_until(lambda: replay.replay_position.max == pytest.approx(snap().replay["duration_s"], abs=0.1), 60)
        assert replay.replay_position.max > 19.0
        field = page.locator(f"xpath=//label[@for='{replay.replay_position._impl.uuid}']"
                             "/ancestor::*[.//input][1]//input[not(@type='hidden')]").last
        for _ in range(3):  # typed, as a user does; a page starved by a loaded machine can lose the keys (CI)
            field.fill("12")
            field.press("Enter")
            if wait_until(lambda: abs(snap().replay["position_s"] - 12.0) < 0.06, 20):
                break
        assert abs(snap().replay["position_s"] - 12.0) < 0.06, snap().replay["position_s"]
        # paused, and yet the pose and the charts of that moment are there at once
        assert wait_until(lambda: snap().algorithm in snap().orientations, 60)
        assert snap().replay["paused"]
        page.wait_for_function("() => !document.body.innerText.includes('No pose yet')", timeout=90000)
        _has_text(page, "12.0 / ")
    finally:
        s.close()
