"""The angles chart in Chromium: ticking algorithms to compare overlays their angles, unticking takes them off."""

from __future__ import annotations

import pytest

from tests.browser import dismiss_notifications, open_studio, open_tab, press
from tests.studio_harness import InProcessStudio
from tests.waiting import wait_until
from web.compare import ghost_colour
from web.tabs.fusion import COMPARABLE

pytestmark = pytest.mark.browser

OVERLAID = ("vqf", "gyro")
"""A reference algorithm and an NXP one."""

ANGLES_UPLOT_JS = """(uuid) => {
  const u = window.__viserTestpoints && window.__viserTestpoints.uplots && window.__viserTestpoints.uplots[uuid];
  if (!u || !u.chart) return null;
  const c = u.chart, n = c.series.length;
  const arrays = c.data.slice(0, n);
  return {labels: c.series.map(s => s.label), strokes: c.series.map(s => typeof s.stroke === 'function' ?
            s.stroke(c, 0) : s.stroke),
          arrays: arrays.length, rows: arrays[0] ? arrays[0].length : 0,
          // the reference algorithms start a few samples after the selected one: finite from their first value on
          finite: arrays.length === n && arrays.every(a => { const v = Array.from(a || []),
            first = v.findIndex(Number.isFinite);
            return v.length > 1 && first >= 0 && first < v.length / 10 && v.slice(first).every(Number.isFinite); }),
          legend: Array.from(u.chart.root.querySelectorAll('.u-legend .u-label')).map(e => e.textContent)};
}"""


CHART_BOX_JS = """(uuid) => { const r = window.__viserTestpoints.uplots[uuid].chart.root; r.scrollIntoView();
  const b = r.getBoundingClientRect(); return {x: b.x, y: b.y, width: b.width, height: b.height}; }"""


@pytest.fixture
def studio(port, tmp_path):
    s = InProcessStudio(port, tmp_path)
    yield s
    s.close()


def _chart(page, uuid):
    return page.evaluate(ANGLES_UPLOT_JS, uuid)


def test_ticked_algorithms_are_overlaid_on_the_angles_chart_and_leave_it_when_unticked(studio, page, artifacts):
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.set_viewport_size({"width": 1280, "height": 900})
    open_studio(page, studio.app.url)
    dismiss_notifications(page, wait_ms=2000)
    assert wait_until(lambda: len(studio.app.tabs) == 1, 60)
    tab = studio.app.tabs[0]
    uuid = tab.angles.handle._impl.uuid
    open_tab(page, "Charts")  # the charts are a tab of the panel (#29): drawn once it has been opened
    page.wait_for_function(f"(u) => {{ const c = ({ANGLES_UPLOT_JS})(u); return c && c.rows > 10; }}", arg=uuid,
                           timeout=90000)
    before = _chart(page, uuid)
    assert before["labels"] == ["t [s]", "yaw", "pitch", "roll"]

    open_tab(page, "Fusion")
    box = {n: page.locator(f"[id='{tab.panel.fusion.compare[n]._impl.uuid}']") for n in OVERLAID}
    press(page, page.get_by_text("Compare with", exact=True), lambda: box[OVERLAID[0]].is_visible())
    for name in OVERLAID:
        press(page, box[name], lambda: tab.panel.fusion.compare[name].value)
    open_tab(page, "Charts")  # where the overlay is seen (#29: the charts are a tab of their own)
    page.wait_for_function(f"(u) => {{ const c = ({ANGLES_UPLOT_JS})(u); return c && c.labels.length === 10; }}",
                           arg=uuid, timeout=90000)
    in_folder_order = sorted(OVERLAID, key=COMPARABLE.index)
    overlaid = [f"{angle} · {name}" for name in in_folder_order for angle in ("yaw", "pitch", "roll")]
    page.wait_for_function(f"(u) => ({ANGLES_UPLOT_JS})(u).finite", arg=uuid, timeout=90000)
    shown = _chart(page, uuid)
    assert shown["labels"] == ["t [s]", "yaw", "pitch", "roll", *overlaid]
    assert shown["arrays"] == 1 + 3 + 3 * len(OVERLAID) and shown["rows"] > 10 and shown["finite"]
    assert all(label in shown["legend"] for label in overlaid), shown["legend"]
    assert shown["strokes"][4:] == ["#%02x%02x%02x" % ghost_colour(n) for n in in_folder_order for _ in range(3)]
    page.screenshot(path=str(artifacts / "chart_overlay.png"), clip=page.evaluate(CHART_BOX_JS, uuid))

    open_tab(page, "Fusion")
    for name in OVERLAID:
        press(page, box[name], lambda: not tab.panel.fusion.compare[name].value)
    page.wait_for_function(f"(u) => {{ const c = ({ANGLES_UPLOT_JS})(u); return c && c.labels.length === 4; }}",
                           arg=uuid, timeout=90000)
    after = _chart(page, uuid)
    assert after["labels"] == ["t [s]", "yaw", "pitch", "roll"] and after["arrays"] == 4
    page.wait_for_function(f"(u) => ({ANGLES_UPLOT_JS})(u).finite", arg=uuid, timeout=90000)
    assert errors == []
