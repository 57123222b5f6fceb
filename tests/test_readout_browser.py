"""The pose readout in headless Chromium: the demo's large cells never clip or overlap; the panel's is on every tab."""

from __future__ import annotations

import time

import pytest

from tests.browser import dismiss_notifications, open_studio, open_tab
from tests.test_web_views import Studio

pytestmark = pytest.mark.browser

CELL_BOXES_JS = """() => [...document.querySelectorAll('[data-readout-cell]')].map(c => {
  const r = c.getBoundingClientRect(); const v = c.lastElementChild.getBoundingClientRect();
  const vis = c.checkVisibility ? c.checkVisibility() : true;
  return {label: c.dataset.readoutCell, x: r.left, y: r.top, w: r.width, h: r.height, visible: vis,
          valueLeft: v.left, valueRight: v.right, text: c.lastElementChild.innerText,
          valueOverflow: c.lastElementChild.scrollWidth > c.lastElementChild.clientWidth + 0.5};
}).filter(c => c.visible)"""


@pytest.fixture
def studio(port, tmp_path):
    made: list[Studio] = []

    def make(demo: bool) -> Studio:
        made.append(Studio(port, "sim://?seed=11", tmp_path, demo))
        return made[-1]

    yield make
    for s in made:
        s.close()


def _cells(page) -> list[dict]:
    try:
        page.wait_for_function(f"() => ({CELL_BOXES_JS})().length === 4", timeout=60000)
    except Exception as exc:  # say what the page showed instead
        raise AssertionError(f"no four readout cells; the page says: {page.inner_text('body')[:600]!r}") from exc
    return page.evaluate(CELL_BOXES_JS)


def _assert_clear(cells: list[dict], width: int, height: int) -> None:
    assert [c["label"] for c in cells] == ["yaw", "pitch", "roll", "compass"]
    for c in cells:
        assert c["text"].endswith("°"), c
        assert 0 <= c["x"] and c["x"] + c["w"] <= width and 0 <= c["y"] and c["y"] + c["h"] <= height, c
        # the numeral itself stays inside its own cell: it cannot run into the neighbour
        assert c["x"] - 0.5 <= c["valueLeft"] and c["valueRight"] <= c["x"] + c["w"] + 0.5, c
        assert not c["valueOverflow"], c
    for i, a in enumerate(cells):
        for b in cells[i + 1:]:
            apart = (a["x"] + a["w"] <= b["x"] + 0.5 or b["x"] + b["w"] <= a["x"] + 0.5
                     or a["y"] + a["h"] <= b["y"] + 0.5 or b["y"] + b["h"] <= a["y"] + 0.5)
            assert apart, (a, b)


WIDEST_JS = """() => { for (const c of document.querySelectorAll('[data-readout-cell]'))
  c.lastElementChild.innerText = '-179.9°'; }"""


@pytest.mark.parametrize("width,height", [(1280, 720), (1920, 1080)])
def test_demo_cells_stay_inside_the_viewport_and_apart(studio, page, artifacts, width, height):
    s = studio(demo=True)
    page.set_viewport_size({"width": width, "height": height})
    open_studio(page, s.app.url)
    dismiss_notifications(page)
    cells = _cells(page)
    _assert_clear(cells, width, height)
    assert min(c["h"] for c in cells) > 50  # the large size, not the panel's
    assert "|B|" in page.inner_text("body") and "magnetic:" in page.inner_text("body")
    # Stopped first: at 60 pose refreshes a second, software WebGL at 1920×1080 may not finish the
    # frame a screenshot waits for; and no refresh may put the live numbers back while the cells are measured.
    s.app.stop()
    page.screenshot(path=str(artifacts / f"demo_{width}x{height}.png"), timeout=120000)
    # the widest value in every cell at once (the live pose rarely shows it): still clear of its neighbours
    page.evaluate(WIDEST_JS)
    _assert_clear(_cells(page), width, height)


def test_the_panel_readout_shows_on_the_device_tab_the_page_opens_on_and_on_the_others(studio, page, artifacts):
    s = studio(demo=False)
    page.set_viewport_size({"width": 1280, "height": 720})
    open_studio(page, s.app.url)
    _assert_clear(_cells(page), 1280, 720)
    body = page.inner_text("body")
    assert "Refresh ports" in body  # the Device tab is the one open
    assert "|B|" in body and "|g|" in body and "magnetic:" in body
    dismiss_notifications(page)
    page.screenshot(path=str(artifacts / "panel_readout_1280x720.png"), timeout=120000)
    line_px = page.evaluate("() => document.querySelector('[data-readout-magnetic]').getBoundingClientRect().height")
    assert 0 < line_px < 2 * 11 * 1.35  # one line of the 11 px text, however long the reason
    open_tab(page, "Record")
    page.wait_for_function("() => document.body.innerText.includes('Start recording')", timeout=20000)
    _assert_clear(_cells(page), 1280, 720)


TAB_TOP_JS = """(name) => [...document.querySelectorAll('[role=tab]')].find(t => t.title === name)
  .getBoundingClientRect().top"""


def _settled_top(page, tab: str, still_s: float = 1.0, timeout_s: float = 60.0) -> float:
    """The tab's top once the panel has settled (the same to 0.1 px for `still_s`): the readout above the
    tabs takes its final height with the first samples, after the status already reads 'ok'."""
    deadline = time.monotonic() + timeout_s
    top, since = page.evaluate(TAB_TOP_JS, tab), time.monotonic()
    while time.monotonic() < deadline:
        page.wait_for_timeout(100)
        now = page.evaluate(TAB_TOP_JS, tab)
        if abs(now - top) > 0.1:
            top, since = now, time.monotonic()
        elif time.monotonic() - since >= still_s:
            return top
    raise AssertionError(f"the {tab} tab never stopped moving (last top {top} px)")


def test_the_tabs_stay_put_when_the_status_line_grows_to_three_lines(studio, page):
    """A loaded machine flips the status between one line and three; the tab strip must not move under the
    pointer each time (a press during the move lands on the wrong tab or on nothing)."""
    s = studio(demo=False)
    page.set_viewport_size({"width": 1280, "height": 800})
    open_studio(page, s.app.url)
    page.wait_for_function("() => document.querySelector('[data-studio-status]')?.dataset.studioStatus === 'ok'",
                           timeout=90000)
    one_line = page.evaluate("() => document.querySelector('[data-studio-status]').getBoundingClientRect().height")
    top = _settled_top(page, "Fusion")
    # the longest usual status, as the app words it when its refresh loop fails
    s.app.display_error = ("the studio's display loop stopped: deque mutated during iteration (RuntimeError); "
                           "restart the studio")
    page.wait_for_function("() => document.querySelector('[data-studio-status]').dataset.studioStatus === 'error'",
                           timeout=90000)
    three_lines = page.evaluate("() => document.querySelector('[data-studio-status]').getBoundingClientRect().height")
    assert three_lines >= 3 * 13 * 1.35 - 0.5  # it does fill three lines
    assert page.evaluate(TAB_TOP_JS, "Fusion") == pytest.approx(top, abs=0.5) and three_lines == one_line
