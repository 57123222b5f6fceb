"""The demo in headless Chromium: the PCB from the first frame, H/D/Q panels, a QR code a reader decodes, a smooth pose."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from studio.device import Device
from studio.pipeline import Pipeline, PipelineParams
from tests.browser import dismiss_notifications, open_studio, record_orientations

pytestmark = pytest.mark.browser

VIEWER_ADDRESS = "192.0.2.7"
"""A LAN address for the viewer link (TEST-NET-1: it is only encoded, never reached)."""

PANEL_SHOWN_JS = """(text) => [...document.querySelectorAll('*')].some(e => e.childElementCount === 0
  && e.textContent.trim() === text && e.checkVisibility && e.checkVisibility())"""

MODEL_PARTS_JS = """() => { const m = window.__viserMutable; if (!m) return [];
  return Object.keys(m.nodeRefFromName).filter(n => n.startsWith('/board/model/')); }"""


@pytest.fixture
def demo(port, tmp_path):
    from web.app import StudioApp

    made = []

    def make(url: str, host: str = "127.0.0.1", dial: bool = False):
        params = PipelineParams(calibration_dir=str(tmp_path / "cal"), recordings_dir=str(tmp_path / "rec"))
        pipeline = Pipeline(params, opener=lambda u, d: Device.open(u, d))
        app = StudioApp(pipeline, host=host, port=port, demo=True, dial=dial, list_ports=lambda: ["sim://"])
        pipeline.start(url)
        thread = threading.Thread(target=app.serve, daemon=True)
        thread.start()
        made.append((app, pipeline, thread))
        return app

    yield make
    for app, pipeline, thread in made:
        app.stop()
        thread.join(5)
        pipeline.stop()
        app.close()


def _shown(page, text: str) -> bool:
    return page.evaluate(PANEL_SHOWN_JS, text)


def _press(page, key: str) -> None:
    page.mouse.click(640, 300)  # the 3D view has the focus, not a field that would take the key
    page.keyboard.press(key)


def test_the_demo_has_its_pcb_at_once_and_keys_bring_controls_dial_and_qr_code(demo, page, artifacts):
    import zxingcpp

    app = demo("sim://?seed=11", host="127.0.0.1")
    viewer = app.share_on(VIEWER_ADDRESS)[1]
    page.set_viewport_size({"width": 1280, "height": 720})
    open_studio(page, app.url)
    # the bundled PCB with its chip, connector and pads, in the first frame that has the board at all
    parts = page.evaluate(MODEL_PARTS_JS)
    assert {"/board/model/pcb", "/board/model/chip", "/board/model/connector"} <= set(parts), parts
    dismiss_notifications(page)
    body = page.inner_text("body")
    assert "H: controls" in body and "D: heading dial" in body and "Q: viewer link QR code" in body
    assert not _shown(page, "Refresh ports") and not _shown(page, "Heading")  # hidden until asked for

    _press(page, "h")
    page.wait_for_function(PANEL_SHOWN_JS, arg="Refresh ports", timeout=90000)
    _press(page, "h")
    page.wait_for_function(f"() => !({PANEL_SHOWN_JS})('Refresh ports')", timeout=90000)

    _press(page, "d")
    page.wait_for_selector("[data-dial] [data-needle]", timeout=90000)
    needle_deg = float(page.get_attribute("[data-dial] [data-needle]", "data-needle"))
    compass_deg = app.pipeline.snapshot().orientations[app.pipeline.snapshot().algorithm].compass_deg
    # the page is a refresh or two behind the pipeline: the simulator turns at most ~90 °/s
    assert abs((needle_deg - compass_deg + 180) % 360 - 180) < 45

    _press(page, "q")
    page.wait_for_selector("[data-qr] svg", state="visible", timeout=90000)
    png = page.locator("[data-qr]").screenshot()
    import io
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("L"))
    found = [r.text for r in zxingcpp.read_barcodes(image)]
    assert found == [viewer], found  # an independent reader gets the viewer link back from the pixels
    page.screenshot(path=str(artifacts / "demo_panels_1280x720.png"), timeout=120000)


def test_without_a_lan_address_the_qr_panel_says_why_there_is_no_code(demo, page):
    app = demo("sim://?seed=3")
    open_studio(page, app.url)
    _press(page, "q")
    page.wait_for_selector("[data-share='none']", state="visible", timeout=90000)
    assert "--host 0.0.0.0" in page.inner_text("[data-share='none']")
    assert page.locator("[data-qr]").count() == 0


def test_a_25_hz_board_moves_at_the_display_rate(demo, page):
    """Interpolated between samples (web.smooth), the page gets a new pose far more often than the board
    reports one (counted on the websocket: headless software WebGL may draw only a few frames a second)."""
    app = demo("sim://?seed=4&rate=25")
    received = record_orientations(page)
    open_studio(page, app.url)
    page.wait_for_timeout(1500)
    before, n0 = app.pipeline.snapshot().samples_total, len(received)
    page.wait_for_timeout(3000)
    samples = app.pipeline.snapshot().samples_total - before
    poses = [q for _, q in received[n0:]]
    distinct = sum(1 for a, b in zip(poses, poses[1:]) if a != b)
    # without interpolation the page could get a new pose at most once per sample
    assert samples > 40 and distinct > 1.5 * samples, (distinct, samples)
