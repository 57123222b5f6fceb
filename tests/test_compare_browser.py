"""Comparing algorithms in Chromium: coloured ghosts whose labels never meet, the live table, the frame notes."""

from __future__ import annotations

import itertools
import math

import pytest

from studio import fusion
from studio.pipeline import BOARD_FUSION
from tests.browser import dismiss_notifications, open_studio, open_tab, press
from tests.studio_harness import InProcessStudio
from tests.waiting import wait_until
from web.compare import ghost_colour

pytestmark = pytest.mark.browser

COMPARED = [n for n in (*fusion.ALGORITHMS, BOARD_FUSION) if n not in ("altitude", BOARD_FUSION)]
"""Every "Compare with" box that the simulator gives an orientation for (it sends no on-board fusion)."""

WORLD_POSITION_JS = """(name) => {
  // Labels are drawn without a node ref: compose the poses the page holds, root to `name`.
  const poses = window.__viserMutable.nodePoseData, tree = window.__viserSceneTree.getState();
  if (!tree[name]) return null;
  const rot = (q, v) => { const [w, x, y, z] = q, t = [2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]),
    2 * (x * v[1] - y * v[0])];
    return [v[0] + w * t[0] + y * t[2] - z * t[1], v[1] + w * t[1] + z * t[0] - x * t[2],
            v[2] + w * t[2] + x * t[1] - y * t[0]]; };
  const mul = (a, b) => [a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
    a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2], a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
    a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]];
  let p = [0, 0, 0], q = [1, 0, 0, 0], path = '';
  for (const part of name.split('/').slice(1)) {
    path += '/' + part; const pose = poses[path];
    if (!pose) continue;  // a node at the origin
    const d = rot(q, pose.position); p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]]; q = mul(q, pose.wxyz);
  }
  return p; }"""

LABEL_PIXELS_JS = """(names) => {
  // Each ghost label's anchor on the canvas, in pixels, through the page's own camera.
  const m = window.__viserMutable, cam = m.camera; cam.updateMatrixWorld();
  const apply = (e, v) => [0, 1, 2, 3].map(r => e[r] * v[0] + e[4 + r] * v[1] + e[8 + r] * v[2] + e[12 + r] * v[3]);
  const rect = m.canvas.getBoundingClientRect();
  return names.map(n => {
    const g = m.nodeRefFromName['/ghost_labels/' + n]; g.updateWorldMatrix(true, false);
    const p = m.nodePoseData['/ghost_labels/' + n + '/text'].position;
    const c = apply(cam.projectionMatrix.elements, apply(cam.matrixWorldInverse.elements,
                                                          apply(g.matrixWorld.elements, [p[0], p[1], p[2], 1])));
    return [(c[0] / c[3] + 1) / 2 * rect.width, (1 - c[1] / c[3]) / 2 * rect.height];
  }); }"""
"""Labels are text about 7 px a character wide and 14 px high (viser's screen-size font)."""

SENT_COLOUR_JS = """(name) => { const n = window.__viserSceneTree.getState()[name];
  return n && n.message.props.color ? Array.from(n.message.props.color) : null; }"""


@pytest.fixture
def studio(port, tmp_path):
    # calibrated from its own iron, as `studio run` does, so the screenshot shows a calm board (docs/web.md)
    s = InProcessStudio(port, tmp_path, knows_iron=True)
    yield s
    s.close()


def test_compared_ghosts_have_own_colours_apart_labels_and_a_table(studio, page, artifacts):
    page.set_viewport_size({"width": 1280, "height": 800})  # room for the scene beside the panel
    open_studio(page, studio.app.url)
    dismiss_notifications(page)
    assert wait_until(lambda: len(studio.app.tabs) == 1, 60)
    panel = studio.app.tabs[0].panel
    open_tab(page, "Fusion")
    box = {n: page.locator(f"[id='{panel.fusion.compare[n]._impl.uuid}']") for n in COMPARED}
    press(page, page.get_by_text("Compare with", exact=True), lambda: box[COMPARED[0]].is_visible())
    for name in COMPARED:  # as a user does: one box after another
        press(page, box[name], lambda: panel.fusion.compare[name].value)
    assert wait_until(lambda: all(panel.fusion.compare[n].value for n in COMPARED), 60)
    for name in COMPARED:
        page.wait_for_function(f"(n) => ({WORLD_POSITION_JS})(n) !== null", arg=f"/ghost_labels/{name}/text",
                               timeout=90000)

    # labels: pairwise apart in the scene the browser draws
    places = {n: page.evaluate(WORLD_POSITION_JS, f"/ghost_labels/{n}/text") for n in COMPARED}
    closest = min(math.dist(places[a], places[b]) for a, b in itertools.combinations(COMPARED, 2))
    assert closest >= 0.3, places

    # ... and on screen, from the studio's camera: no two boxes of text overlap
    pixels = dict(zip(COMPARED, page.evaluate(LABEL_PIXELS_JS, COMPARED)))
    for a, b in itertools.combinations(COMPARED, 2):
        (xa, ya), (xb, yb) = pixels[a], pixels[b]
        assert abs(ya - yb) >= 14 or abs(xa - xb) >= 3.5 * (len(a) + len(b)), (a, b, pixels)

    # colours: the page draws each ghost board in its own palette colour
    drawn = {n: page.evaluate(SENT_COLOUR_JS, f"/ghosts/{n}/model/pcb") for n in COMPARED}
    assert drawn == {n: list(ghost_colour(n)) for n in COMPARED}
    assert len({tuple(c) for c in drawn.values()}) == len(COMPARED)

    # the table: one row per shown algorithm, the selected one first, refreshing
    selected = studio.pipeline.snapshot().algorithm
    table = page.locator("table.compare-table")
    table.wait_for(timeout=90000)
    page.wait_for_function("(n) => document.querySelectorAll('table.compare-table tr').length === n",
                           arg=len(set(COMPARED) | {selected}) + 1, timeout=90000)
    first = table.locator("tr").nth(1).inner_text()
    assert first.split()[0] == selected and "selected" in first
    before = table.inner_text()
    page.wait_for_function("(t) => document.querySelector('table.compare-table').innerText !== t", arg=before,
                           timeout=90000)

    # the frame notes and the axes of the gyro offset
    body = page.inner_text("body")
    assert "compass = 360° − yaw" in body and "Android: yaw ψ is the heading of board y" in body
    assert selected == "kalman9"  # the default: it estimates a gyro offset, in the frame's axes
    assert "°/s in frame axes (NED x, y, z = board y, x, −z)" in body
    # folded again: the table and the notes in view
    press(page, page.get_by_text("Compare with", exact=True), lambda: not box[COMPARED[0]].is_visible())
    dismiss_notifications(page, wait_ms=0)  # viser's own was closed above: waiting for one to come cost 5 s
    page.wait_for_timeout(500)
    page.screenshot(path=str(artifacts / "compare_ghosts.png"))
    assert panel.accelgyro.gyro_text.content.startswith("Gyro offset, board axes (x, y, z): ")  # the Accel/gyro tab's

    press(page, page.get_by_text("Compare with", exact=True), lambda: box["gyro"].is_visible())

    # unticking removes the ghost and its label
    press(page, box["gyro"], lambda: not panel.fusion.compare["gyro"].value)
    page.wait_for_function(f"(n) => ({WORLD_POSITION_JS})(n) === null", arg="/ghost_labels/gyro/text",
                           timeout=90000)
    page.wait_for_function(f"(n) => ({WORLD_POSITION_JS})(n) === null", arg="/ghosts/gyro", timeout=90000)
