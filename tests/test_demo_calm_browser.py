"""The demo opens calm in headless Chromium: a calibrated simulator, the board framed above the one readout, no label on it."""

from __future__ import annotations

import time

import pytest

from tests.browser import dismiss_notifications, open_studio
from tests.studio_harness import InProcessStudio

pytestmark = pytest.mark.browser

BOARD_RADIUS_M = 0.48
"""The bundled PCB's bounding sphere about the board's origin (its farthest vertex is 0.472 m out)."""

FRAMING_JS = """(radius) => {
  // Where the board's bounding sphere and the compass labels fall on the canvas, through the page's camera,
  // and whether anything (a panel) covers the sphere's screen box.
  const m = window.__viserMutable, cam = m.camera; cam.updateMatrixWorld();
  const rect = m.canvas.getBoundingClientRect();
  const apply = (e, v) => [0, 1, 2, 3].map(r => e[r] * v[0] + e[4 + r] * v[1] + e[8 + r] * v[2] + e[12 + r] * v[3]);
  const world = (name) => { const o = m.nodeRefFromName[name]; o.updateWorldMatrix(true, false); return o.matrixWorld.elements; };
  const pixel = (p, parent) => { const c = apply(cam.projectionMatrix.elements, apply(cam.matrixWorldInverse.elements,
                                                                                    apply(world(parent), [p[0], p[1], p[2], 1])));
    return [rect.left + (c[0] / c[3] + 1) / 2 * rect.width, rect.top + (1 - c[1] / c[3]) / 2 * rect.height, c[3]]; };
  const xs = [], ys = [], n = 12;
  for (let i = 0; i <= n; i++) for (let j = 0; j < 2 * n; j++) {
    const th = Math.PI * i / n, ph = Math.PI * j / n;
    const [x, y] = pixel([radius * Math.sin(th) * Math.cos(ph), radius * Math.sin(th) * Math.sin(ph), radius * Math.cos(th)], '/board');
    xs.push(x); ys.push(y);
  }
  const box = {left: Math.min(...xs), right: Math.max(...xs), top: Math.min(...ys), bottom: Math.max(...ys)};
  let covered = 0, points = 0;
  for (let i = 0; i <= 8; i++) for (let j = 0; j <= 8; j++) {
    const x = box.left + (box.right - box.left) * i / 8, y = box.top + (box.bottom - box.top) * j / 8;
    points++;
    if (x < 0 || y < 0 || x >= innerWidth || y >= innerHeight) { covered++; continue; }
    const hit = document.elementFromPoint(x, y);
    if (hit !== m.canvas) covered++;
  }
  const poses = m.nodePoseData, labels = {};
  for (const name of ['N', 'E', 'S', 'W']) {
    const pose = poses['/world/compass/' + name];
    const parent = ['/world/compass', '/world', ''].find(n => m.nodeRefFromName[n]);
    if (pose) labels[name] = pixel(pose.position, parent);
  }
  return {box, covered, points, labels, width: innerWidth, height: innerHeight};
}"""

STATES_JS = "() => [...document.querySelectorAll('[data-readout-magnetic]')].map(e => e.dataset.readoutMagnetic)"

LABEL_HALF_PX = (12, 10)
"""Half the width and height of a one-letter compass label at its screen scale, px (with a margin)."""


@pytest.fixture
def demo(port, tmp_path):
    s = InProcessStudio(port, tmp_path, "sim://?seed=11", demo=True, knows_iron=True)
    yield s
    s.close()


def _assert_framed(frame: dict) -> None:
    box = frame["box"]
    assert frame["covered"] == 0, frame  # nothing covers the board: the readout stands below it
    for name, (x, y, w) in frame["labels"].items():
        if w <= 0 or not (0 <= x <= frame["width"] and 0 <= y <= frame["height"]):
            continue  # behind the camera or out of view
        apart = (x + LABEL_HALF_PX[0] < box["left"] or x - LABEL_HALF_PX[0] > box["right"]
                 or y + LABEL_HALF_PX[1] < box["top"] or y - LABEL_HALF_PX[1] > box["bottom"])
        assert apart, (name, x, y, box)


def test_the_demo_opens_calm_framed_and_with_one_readout(demo, page):
    page.set_viewport_size({"width": 1280, "height": 720})
    open_studio(page, demo.app.url)
    page.wait_for_selector("[data-readout-magnetic]", timeout=60000)
    # from the first pose the page has: the board above the readout, no compass label on it
    _assert_framed(page.evaluate(FRAMING_JS, BOARD_RADIUS_M))
    dismiss_notifications(page)
    seen = set()
    deadline = time.monotonic() + 4.0
    while time.monotonic() < deadline:  # a simulated board knows its iron: calibrated throughout
        seen |= set(page.evaluate(STATES_JS))
        page.wait_for_timeout(250)
    assert seen == {"calibrated"}, seen
    lines = page.evaluate("() => [...document.querySelectorAll('[data-readout-magnetic]')].map(e => "
                          "[e.getBoundingClientRect().height, parseFloat(getComputedStyle(e).fontSize)])"
                          ".filter(([h]) => h > 0)")
    assert len(lines) == 1, lines
    height_px, font_px = lines[0]
    line_px = 1.35 * font_px
    assert height_px < 1.5 * line_px, (height_px, line_px)  # one line, whatever it says
    _assert_framed(page.evaluate(FRAMING_JS, BOARD_RADIUS_M))

    page.mouse.click(640, 200)  # the 3D view has the focus, not a field that would take the key
    page.keyboard.press("h")
    page.wait_for_function("() => [...document.querySelectorAll('*')].some(e => e.textContent.trim() === "
                           "'Refresh ports' && e.checkVisibility())", timeout=90000)
    shown = page.evaluate("() => [...document.querySelectorAll('[data-readout]')].filter(e => e.checkVisibility()).length")
    assert shown == 1  # the controls carry no readout of their own


LINES_JS = """() => [...document.querySelectorAll('[data-readout-magnetic], [data-magcal-magnetic]')]
  .filter(e => e.checkVisibility()).map(e => [e.dataset.readoutMagnetic ? 'readout' : 'magcal',
                                              e.dataset.readoutMagnetic || e.dataset.magcalMagnetic, e.innerText])"""


def test_after_accept_the_readout_and_the_mag_cal_banner_say_the_same(port, tmp_path, page):
    from studio.pipeline import Command
    from tests.browser import open_tab
    from tests.waiting import wait_until

    s = InProcessStudio(port, tmp_path, "sim://?seed=11", knows_iron=True)
    try:
        page.set_viewport_size({"width": 1280, "height": 800})
        open_studio(page, s.app.url)
        dismiss_notifications(page)
        open_tab(page, "Mag cal")
        assert wait_until(lambda: s.pipeline.snapshot().magnetic is not None, 60)
        s.pipeline.post(Command("mag_accept"))
        page.wait_for_function("() => document.body.innerText.includes('Calibrated (accepted)')", timeout=60000)
        page.wait_for_function(f"() => ({LINES_JS})().length === 2 && ({LINES_JS})().every(l => l[2].includes('dip'))",
                               timeout=90000)
        lines = page.evaluate(LINES_JS)
        (_, state_a, text_a), (_, state_b, text_b) = sorted(lines)
        assert state_a == state_b == "calibrated" and text_a == text_b, lines  # one truth, in the same words
        dip = float(text_a.split("dip ")[1].split("°")[0])
        # the simulated field dips 65° below the horizon; every dip on the page is positive down
        assert 55.0 < dip < 75.0, text_a
        body = page.inner_text("body")
        for part in body.split("dip now ")[1:]:
            assert float(part.split("°")[0]) > 0, part[:40]
    finally:
        s.close()
