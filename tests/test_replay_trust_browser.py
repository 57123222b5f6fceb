"""The Replay and Record tabs in a real page: a replay waits for the page, shows its markers, goes to one,
opens another recording from the list; the Record tab confirms a marker."""

from __future__ import annotations

import time

import pytest

from studio.pipeline import Command
from studio.session_list import list_recordings
from tests.browser import open_studio, open_tab
from tests.studio_harness import InProcessStudio
from tests.test_faults import _fill
from tests.test_replay_trust import _marked_recording
from tests.waiting import wait_until
from web.tabs.replay import marker_label, session_label

pytestmark = pytest.mark.browser


def _select(page, handle, option: str) -> None:
    page.locator(f"[id='{handle._impl.uuid}']").click()
    page.get_by_role("option", name=option, exact=True).click()


def _has_text(page, text: str, timeout_ms: int = 30000) -> None:
    page.wait_for_function("(t) => document.body.innerText.includes(t)", arg=text, timeout=timeout_ms)


def test_replay_waits_for_the_page_goes_to_a_marker_and_opens_another_recording(port, tmp_path, page):
    folder = tmp_path / "recordings"
    folder.mkdir()
    first = _marked_recording(folder / "first.sfr", [(50, "tap <b>1</b>"), (250, "second")], note="bench", reads=400)
    _marked_recording(folder / "other.sfr", [(5, "other marker")], reads=100)
    s = InProcessStudio(port, tmp_path, url=f"replay://{first}?speed=0.1&hold=1&wait=page", recordings_dir=folder)
    snap = s.pipeline.snapshot
    try:
        assert wait_until(lambda: snap().replay is not None, 60)
        time.sleep(0.5)  # 0.1 × real time: 40 s to play, so a slow page still finds it playing
        assert snap().samples_total == 0 and snap().replay["position_s"] == 0.0  # nobody is watching yet
        open_studio(page, s.app.url)
        assert wait_until(lambda: snap().samples_total > 0 and len(s.app.tabs) == 1, 60)
        panel = s.app.tabs[0].panel
        open_tab(page, "Replay")
        _has_text(page, "tap <b>1</b>")  # the marker's text as typed, never markup
        _has_text(page, "bench")
        page.get_by_role("button", name="Pause").click()
        assert wait_until(lambda: snap().replay["paused"], 60)
        marker = snap().replay["markers"][0]
        _select(page, panel.replay.replay_marker_pick, marker_label(marker))
        page.get_by_role("button", name="Go to marker").click()
        assert wait_until(lambda: abs(snap().replay["position_s"] - 0.51) < 0.011, 60)  # first data after 0.501 s
        other = next(e for e in list_recordings(folder) if e.name == "other.sfr")
        _select(page, panel.replay.session_pick, session_label(other))
        page.get_by_role("button", name="Open recording").click()
        assert wait_until(lambda: (snap().replay or {}).get("file") == "other.sfr", 60)
        _has_text(page, "other marker")
    finally:
        s.close()


def test_the_record_tab_shows_the_figures_and_confirms_a_marker(port, tmp_path, page):
    s = InProcessStudio(port, tmp_path, recordings_dir=tmp_path / "rec")
    snap = s.pipeline.snapshot
    try:
        open_studio(page, s.app.url)
        assert wait_until(lambda: snap().samples_total > 0 and len(s.app.tabs) == 1, 60)
        s.pipeline.post(Command("record_start", {"name": "shown"}))
        assert wait_until(lambda: snap().recording_view is not None, 60)
        open_tab(page, "Record")
        _fill(page, s.app.tabs[0].panel.record.marker, "<i>lid</i> open")
        page.get_by_role("button", name="Add marker").click()
        assert wait_until(lambda: snap().recording_view.markers == 1, 60)
        _has_text(page, "marker 1 added at")
        _has_text(page, ": <i>lid</i> open")
        _has_text(page, "1 marker")
        assert "written" in page.inner_text("body")
    finally:
        s.close()
