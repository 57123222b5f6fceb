"""The guided capture in headless Chromium: the 12 pictures and their states, the target ghost, no label cut.

Set STUDIO_DOCS_SCREENSHOTS=1 to also write docs/img/capture_grid.png (the tab mid-capture, ghost in view).
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from studio.calibration.guided import Phase
from tests.browser import LABEL_TEXT_JS, open_studio, open_tab, press
from tests.conftest import ROOT
from tests.rotation_oracle import rotation
from tests.test_web_views import Studio

pytestmark = pytest.mark.browser

GRID_JS = """() => {
  const cells = [...document.querySelectorAll('[data-capture-cell]')];
  const count = s => cells.filter(c => c.dataset.state === s).length;
  const gyro = document.querySelector('[data-capture-gyro]');
  return {cells: cells.length, done: count('done'), current: count('current'), left: count('left'),
          currentIndex: cells.filter(c => c.dataset.state === 'current').map(c => +c.dataset.captureCell),
          gyro: gyro ? gyro.dataset.state : null, gyroText: gyro ? gyro.innerText : ''};
}"""

CUT_JS = """() => {
  // Everything that shows a label in the open panel tab: a button (and its inner label), a grid cell's text.
  // viser's tabs have no tabpanel role: the tab's content is the smallest box holding its grid and its first button
  const grid0 = document.querySelector('[data-capture-grid]');
  const start = [...document.querySelectorAll('button')].find(b => b.innerText.trim() === 'Start 12-pose capture');
  if (!grid0 || !start || grid0.offsetParent === null) return ['the Accel/gyro tab is not open'];
  let panel = grid0; while (!panel.contains(start)) panel = panel.parentElement;
  const cut = [];
  const check = (el, what) => { if (el.clientWidth > 0 && el.scrollWidth > el.clientWidth + 0.5)
    cut.push(what + ': ' + el.innerText + ' (' + el.scrollWidth + ' > ' + el.clientWidth + ')'); };
  for (const b of panel.querySelectorAll('button')) {
    check(b, 'button');
    for (const inner of b.querySelectorAll('.mantine-Button-inner, .mantine-Button-label')) check(inner, 'button label');
  }
  for (const c of panel.querySelectorAll('[data-capture-cell], [data-capture-gyro], [data-capture-grid]')) {
    check(c, 'cell');
    for (const t of c.querySelectorAll('div, span')) check(t, 'cell text');
  }
  // the buttons stand clear of the panel's sides and of its overlaid scrollbar: the cells must too
  const edge = start.getBoundingClientRect();
  for (const c of panel.querySelectorAll('[data-capture-cell], [data-capture-gyro]')) {
    const r = c.getBoundingClientRect();
    if (r.left < edge.left - 0.5 || r.right > edge.right + 0.5) cut.push('a cell reaches past the buttons: ' + c.innerText);
  }
  if (panel.scrollWidth > panel.clientWidth + 0.5) cut.push('the panel scrolls sideways');
  return cut;
}"""

NODE_JS = "(name) => !!window.__viserMutable.nodeRefFromName[name]"
NODE_WXYZ_JS = """(name) => { const p = window.__viserMutable.nodePoseData[name];
  return p && p.wxyz ? Array.from(p.wxyz) : null; }"""
TOKENS = ("wrong_pose", "waiting:", "settling:", "averaging:", "Phase.")


def _button(page, name: str):
    """The shown button labelled `name`."""
    return page.get_by_role("button", name=name, exact=True)


def _grid(page) -> dict:
    return page.evaluate(GRID_JS)


def _wait_grid(page, done: int, current: int, timeout_ms: int = 60000) -> dict:
    try:
        page.wait_for_function(f"() => {{ const g = ({GRID_JS})(); return g.cells === 12 && g.done === {done} "
                               f"&& g.current === {current}; }}", timeout=timeout_ms)
    except Exception as exc:
        raise AssertionError(f"grid never showed {done} done, {current} current: {_grid(page)}") from exc
    return _grid(page)


def _assert_nothing_cut(page, width: int, height: int) -> None:
    page.set_viewport_size({"width": width, "height": height})
    try:  # the panel lays out again at the new size: a loaded machine's page takes its time
        page.wait_for_function(f"() => ({CUT_JS})().length === 0", timeout=90000)
    except Exception:
        pass  # the assertion below says what is cut
    assert page.evaluate(CUT_JS) == [], f"at {width}×{height}"


def test_guided_capture_shows_pictures_a_target_ghost_and_no_cut_label(port, tmp_path, page):
    t0 = time.monotonic()
    s = Studio(port, "sim://?profile=still&seed=3&speed=2", tmp_path)  # lies flat: pose 1 is captured at once
    def cal():
        return s.pipeline.snapshot().calibration

    try:
        page.set_viewport_size({"width": 1600, "height": 1000})
        open_studio(page, s.app.url)
        assert s.wait(lambda: len(s.app.tabs) == 1)
        open_tab(page, "Accel/gyro")
        grid = _wait_grid(page, 0, 0)
        assert grid["left"] == 12 and grid["gyro"] == "left" and "Not measured" in grid["gyroText"]
        assert page.evaluate(NODE_JS, "/capture_target") is False
        _assert_nothing_cut(page, 1600, 1000)
        # the check itself catches the label that used to be cut (put back at once)
        caught = page.evaluate("""() => { const b = [...document.querySelectorAll('button')]
          .find(b => b.offsetParent !== null && b.innerText.includes('NXP'));
          const label = b.querySelector('.mantine-Button-label') || b, was = label.innerText;
          // long enough to be cut in the wide (600 px) panel too
          label.innerText = 'NXP board: capture this pose on the board (PAnn) '.repeat(4);
          const cut = (""" + CUT_JS + """)(); label.innerText = was; return cut; }""")
        assert any("NXP board: capture this pose" in c for c in caught), caught

        press(page, _button(page, "Start 12-pose capture"), lambda: cal().guided is not None)
        # flat captured, "+X up" asked for: the pose is averaged over board time, which a loaded machine
        # stretches (the pipeline fuses its 17 estimators per sample first), so the wait is generous
        grid = _wait_grid(page, 1, 1, timeout_ms=90000)
        assert grid["left"] == 10 and grid["currentIndex"] == [1]
        page.wait_for_function(f"() => ({NODE_JS})('/capture_target')", timeout=60000)
        page.wait_for_function(f"() => ({LABEL_TEXT_JS})('/capture_target_label') === 'target: pose 2 of 12, +X up'",
                               timeout=60000)
        # the ghost stands the flat board on its -X edge: its +X points up
        wxyz = page.evaluate(NODE_WXYZ_JS, "/capture_target")
        assert wxyz is not None
        assert np.degrees(np.arccos(np.clip(rotation(wxyz).apply([1.0, 0.0, 0.0])[2], -1.0, 1.0))) < 5.0
        body = page.inner_text("body")
        assert Phase.WRONG_POSE.words in body and "1 captured · 1 asked now · 10 to do" in body
        assert not any(token in body for token in TOKENS), body

        press(page, _button(page, "Measure gyro offset"), lambda: cal().gyro_measuring)
        page.wait_for_function(f"() => ({GRID_JS})().gyro === 'done'", timeout=60000)
        assert "Measured" in _grid(page)["gyroText"]
        _assert_nothing_cut(page, 1600, 1000)
        if os.environ.get("STUDIO_DOCS_SCREENSHOTS"):
            # the notices' close buttons by script: a pointer click waits on the frames software WebGL starves
            page.evaluate("""() => { document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click());
              [...document.querySelectorAll('button')].find(b => b.innerText.trim() === 'Start 12-pose capture')
                .scrollIntoView({block: 'start'}); }""")
            page.wait_for_timeout(1000)
            page.screenshot(path=str(ROOT / "docs" / "img" / "capture_grid.png"), timeout=60000)
        _assert_nothing_cut(page, 1280, 720)

        press(page, _button(page, "Cancel capture"), lambda: cal().guided is None)
        page.wait_for_function(f"() => !({NODE_JS})('/capture_target') && !({NODE_JS})('/capture_target_label')",
                               timeout=60000)
        assert _wait_grid(page, 0, 0)["left"] == 12
    finally:
        s.close()
    print(f"capture browser test: {time.monotonic() - t0:.1f} s")
