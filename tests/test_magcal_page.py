"""The Mag cal tab in headless Chromium: a foreign calibration is flagged, "ready" is one obvious cue,
Accept before "ready" asks first. Screenshots of each state go to test-artifacts/ (docs/ uses them)."""

from __future__ import annotations

import pytest

from studio.calibration import store
from studio.calibration.magnetic import MagCalibration
from tests.browser import dismiss_notifications, open_studio, open_tab, press
from tests.studio_harness import InProcessStudio
from tests.waiting import wait_until
from web.tabs.magcal import ReadyLatch

pytestmark = pytest.mark.browser

PHONE = MagCalibration(model=10, hard_iron_ut=(410.0, -220.0, 130.0), field_ut=48.0, fit_error_pct=1.5,
                       gaps_pct=2.0, variance_pct=1.0, wobble_pct=1.0, inclination_deg=65.0, points_used=600,
                       created_utc="2026-12-01T10:00:00Z")
"""A good calibration, but of a phone with a 410 µT hard iron: applied to another board it is 'fit 1.5 %'
beside a field of hundreds of µT."""


@pytest.fixture
def studio(port, tmp_path):
    made = []

    def make(url="sim://?seed=11"):
        made.append(InProcessStudio(port, tmp_path, url))
        return made[-1]

    yield make
    for s in made:
        s.close()


def _open_magcal(page, port):
    open_studio(page, f"http://127.0.0.1:{port}/")
    dismiss_notifications(page)
    open_tab(page, "Mag cal")


def _text(page) -> str:
    return page.evaluate("() => document.body.innerText")


def test_a_calibration_from_another_board_is_flagged_with_its_figures(studio, page, port, artifacts):
    s = studio()
    assert wait_until(lambda: s.pipeline.snapshot().calibration.board_key is not None, 60)
    key = s.pipeline.snapshot().calibration.board_key
    store.save_magnetic(key, PHONE, s.cal_dir)
    from studio.pipeline import Command

    s.pipeline.post(Command("connect", {"url": s.url}))  # reconnect: the stored calibration is loaded
    assert wait_until(lambda: s.pipeline.snapshot().mag_check is not None, 60)
    _open_magcal(page, port)
    page.wait_for_function("() => document.body.innerText.includes('does not fit this board now')", timeout=90000)
    text = _text(page)
    assert "calibrated in 48.0 µT" in text and "|B| now" in text
    assert "another board or another place" in text or "belongs to" in text
    assert f"Stored for this board as {key} (from its simulator profile and seed)" in text
    page.screenshot(path=str(artifacts / "magcal_foreign.png"))
    check = s.pipeline.snapshot().mag_check
    assert not check.check.fits and check.check.field_error_pct > 100
    page.get_by_role("button", name="Use it anyway").click()
    page.wait_for_function("() => document.body.innerText.includes('you chose to use it anyway')", timeout=90000)
    assert s.pipeline.snapshot().mag_check.ignored
    assert page.get_by_role("button", name="Use it anyway").count() == 0, "the choice is made: the buttons go"


def test_ready_is_one_obvious_cue_and_accept_then_needs_no_confirmation(studio, page, port, artifacts):
    # seed 11 is ready after 60-100 s of tumbling (by when the press starts it): 8-13 s at eight times real
    # time. At 25 Hz that is 200 samples/s, which the reader keeps up with beside a browser; 100 Hz at four
    # times (400/s, 17 algorithms each) fell 5 s behind on a loaded machine and shed samples: 26-45 s to ready
    s = studio("sim://?seed=11&rate=25&speed=8")
    _open_magcal(page, port)
    page.get_by_role("button", name="Start / restart").click()
    page.wait_for_function("() => document.body.innerText.includes('Calibrating: keep turning')", timeout=90000)
    page.screenshot(path=str(artifacts / "magcal_calibrating.png"))
    at_ready = []  # the progress at the moment it said ready: the board keeps turning, and so do its figures

    def ready() -> bool:
        p = s.pipeline.snapshot().calibration.progress
        if p.ready and not at_ready:
            at_ready.append(p)
        return p.ready

    assert wait_until(ready, 120), s.pipeline.snapshot().calibration.progress.ready_reasons
    page.wait_for_function("() => document.body.innerText.includes('Ready: accept it')", timeout=90000)
    page.screenshot(path=str(artifacts / "magcal_ready.png"))
    progress = at_ready[0]
    assert 15.0 <= progress.field_ut <= 80.0 and all(progress.figure_passes.values())
    # a press, retried if a loaded page let it come to nothing; a modal asking first would cover the button
    press(page, page.get_by_role("button", name="Accept", exact=True),
          lambda: s.pipeline.snapshot().calibration.locked)
    assert page.get_by_text("Accept before it is ready?").count() == 0


def test_accept_before_ready_asks_first(studio, page, port, artifacts):
    s = studio("sim://?seed=11&speed=4")
    _open_magcal(page, port)
    page.get_by_role("button", name="Start / restart").click()
    # a first fit is in use, but its figures do not vouch for it yet
    assert wait_until(lambda: s.pipeline.snapshot().calibration.magnetic is not None, 60)
    assert not s.pipeline.snapshot().calibration.progress.ready
    page.get_by_role("button", name="Accept", exact=True).click()
    page.wait_for_function("() => document.body.innerText.includes('Accept before it is ready?')", timeout=90000)
    page.screenshot(path=str(artifacts / "magcal_confirm.png"))
    page.get_by_role("button", name="Keep calibrating").click()
    page.wait_for_timeout(500)
    assert not s.pipeline.snapshot().calibration.locked, "nothing accepted without the confirmation"
    page.get_by_role("button", name="Accept", exact=True).click()
    page.get_by_role("button", name="Accept anyway").click()
    assert wait_until(lambda: s.pipeline.snapshot().calibration.locked, 60)


def test_the_calibration_in_use_downloads_for_x_io_fusion(studio, page, port):
    s = studio()
    assert wait_until(lambda: s.pipeline.snapshot().calibration.board_key is not None, 60)
    store.save_magnetic(s.pipeline.snapshot().calibration.board_key, PHONE, s.cal_dir)
    from studio.pipeline import Command

    s.pipeline.post(Command("connect", {"url": s.url}))
    assert wait_until(lambda: s.pipeline.snapshot().calibration.magnetic is not None, 60)
    _open_magcal(page, port)
    page.get_by_text("Export for your firmware").click()
    with page.expect_download(timeout=90000) as info:
        page.get_by_role("button", name="Download").click()
    download = info.value
    assert download.suggested_filename == "mag_calibration_fusion.h"
    text = open(download.path(), encoding="utf-8").read()
    assert "FusionVector hardIronOffset" in text and "410" in text, text


def test_ready_a_moment_ago_still_accepts_without_asking():
    latch = ReadyLatch(grace_s=5.0)
    assert not latch.update(running=True, ready=False, now_s=0.0), "never ready: ask first"
    assert latch.update(running=True, ready=True, now_s=1.0)
    assert latch.update(running=True, ready=False, now_s=5.9), "a figure dipped 4.9 s after ready"
    assert not latch.update(running=True, ready=False, now_s=6.1), "5.1 s after the last ready: ask"
    assert latch.update(running=True, ready=True, now_s=7.0)
    assert not latch.update(running=False, ready=True, now_s=7.5), "stopped: nothing running to accept"
    assert not latch.update(running=True, ready=False, now_s=8.0), "a restart starts unready"
