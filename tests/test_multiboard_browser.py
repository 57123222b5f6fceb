"""Two simulated boards in headless Chromium: the Boards folder near the top, its table whole, the alignment kept
in view, and the side-by-side boards apart."""

from __future__ import annotations

import math
import threading
import time

import pytest

from studio.device import Device
from studio.pipeline import Pipeline, PipelineParams
from tests.browser import open_studio

pytestmark = pytest.mark.browser

TABLE_FITS_JS = """() => {
  const t = document.querySelector('table.sfs-figures'); if (!t) return null;
  const box = t.parentElement, cells = [...t.querySelectorAll('th, td')];
  const panel = t.getBoundingClientRect(), held = box.getBoundingClientRect();
  return {table: t.scrollWidth, room: box.clientWidth, right: panel.right, roomRight: held.right,
          cut: cells.filter(c => c.scrollWidth > c.clientWidth + 1).map(c => c.innerText),
          wrapped: [...t.querySelectorAll('th')].filter(th => { const r = document.createRange();
            r.selectNodeContents(th); return new Set([...r.getClientRects()].map(b => Math.round(b.top))).size > 1; })
            .map(th => th.innerText)};
}"""

NODE_POSITION_JS = """(name) => { const o = window.__viserMutable.nodeRefFromName[name];
  return o ? [o.position.x, o.position.y, o.position.z] : null; }"""


def _top(page, locator) -> float:
    return locator.first.bounding_box()["y"]


def _table_fits(page) -> dict:
    page.wait_for_function(f"() => ({TABLE_FITS_JS})() !== null", timeout=20000)
    return page.evaluate(TABLE_FITS_JS)


def test_boards_folder_table_alignment_spacing_and_overlay(port, tmp_path, page):
    """One rig of two simulated boards, the second mounted at (40°, 0°, 10°): the whole two-board view."""
    from tests.rotation_oracle import angle_deg
    from studio.transports.sim import mount_quat
    from web import multiboard as mb
    from web.app import StudioApp

    def pipe():
        return Pipeline(PipelineParams(calibration_dir=str(tmp_path)), opener=lambda u, d: Device.open(u, d),
                        algorithm="kalman9")

    a, b = pipe(), pipe()
    app = StudioApp(a, port=port, extra_pipelines=(b,))
    start = time.monotonic() + 0.5  # one rig: both simulated boards share the motion's clock
    a.start(f"sim://?profile=clean&seed=5&start={start}")
    b.start(f"sim://?profile=clean&seed=5&mount=40,0,10&noise_seed=9&start={start}")
    serve = threading.Thread(target=app.serve, daemon=True)
    serve.start()
    try:
        page.set_viewport_size({"width": 1600, "height": 1000})
        open_studio(page, app.url)
        page.wait_for_function("() => !!window.__viserMutable.nodeRefFromName['/boards/1']", timeout=60000)

        # the Boards folder stands under the readout, above the tab group and the charts
        boards_y = _top(page, page.get_by_text("Boards", exact=True))
        assert boards_y < _top(page, page.get_by_role("tablist"))
        assert boards_y < _top(page, page.get_by_text("Charts", exact=True))
        assert boards_y < 1000  # in view without scrolling

        # the figures table: every column within the panel, no cell's text cut, at both sizes
        for width, height in ((1600, 1000), (1280, 720)):
            page.set_viewport_size({"width": width, "height": height})
            page.wait_for_timeout(300)
            fits = _table_fits(page)
            assert fits["table"] <= fits["room"] and fits["right"] <= fits["roomRight"] + 1, (width, fits)
            assert fits["cut"] == [] and fits["wrapped"] == [], (width, fits)
        page.set_viewport_size({"width": 1600, "height": 1000})

        # side by side: the two boards' centres at least their bounding radii and the gap apart
        spacing = mb.PRIMARY_AXES_REACH_M + mb.BOARD_RADIUS_M + mb.SIDE_BY_SIDE_GAP_M
        page.wait_for_function(f"() => {{ const p = ({NODE_POSITION_JS})('/boards/1');"
                               f" return p && Math.hypot(...p) > 0.5; }}", timeout=60000)
        p0, p1 = page.evaluate(NODE_POSITION_JS, "/board"), page.evaluate(NODE_POSITION_JS, "/boards/1")
        assert math.dist(p0, p1) >= spacing - 1e-6 > 2 * mb.BOARD_RADIUS_M

        # the alignment, pressed on the page, stays written in the folder
        assert page.get_by_text("Not aligned yet", exact=False).is_visible()
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline:  # the chart windows fill as the rig tumbles
            page.get_by_role("button", name="Align mounting").click()
            try:
                page.wait_for_function("() => (document.querySelector('.sfs-alignment') || {}).innerText"
                                       "?.includes('mounted')", timeout=1500)
                break
            except Exception:
                page.wait_for_timeout(1000)
        result = page.locator(".sfs-alignment")
        assert "mounted" in result.inner_text(), result.inner_text()
        page.wait_for_timeout(3000)  # long after a toast would have gone
        assert result.is_visible() and "mounted" in result.inner_text() and "residual" in result.inner_text()
        assert 1 in app.boards.mounts
        assert angle_deg(app.boards.mounts[1].quat_wxyz, mount_quat(40, 0, 10)) < 2.0

        # overlaid: board 2 is drawn aligned onto board 1. The page (software WebGL on a busy machine) can
        # run a second or two behind: wait until the poses it has received for the two boards agree.
        app.boards.overlaid = True
        page.wait_for_function("""() => {
            const [a, b] = ['/board', '/boards/1'].map(n => window.__viserMutable.nodePoseData[n].wxyz);
            const dot = Math.abs(a[0]*b[0] + a[1]*b[1] + a[2]*b[2] + a[3]*b[3]);
            return 2 * Math.acos(Math.min(1, dot)) * 180 / Math.PI < 6.0; }""", timeout=60000)
    finally:
        app.stop()
        serve.join(5)
        a.stop()
        app.close()
