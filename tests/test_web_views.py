"""The studio in headless Chromium: offline page, panel controls, calibration sphere, tabs, demo mode."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from studio.device import Device
from studio.pipeline import Pipeline, PipelineParams
from tests.browser import board_quat, dismiss_notifications, open_studio, open_tab, uplot_lengths, wait_for_label
from tests.waiting import wait_until

pytestmark = pytest.mark.browser

NODE_COUNT_JS = """(name) => { const o = window.__viserMutable.nodeRefFromName[name]; if (!o) return -1;
  let n = 0; o.traverse(c => { if (c.geometry && c.geometry.attributes && c.geometry.attributes.position)
  n = Math.max(n, c.geometry.attributes.position.count); }); return n; }"""


class Studio:
    """An in-process studio on the simulator, served on `port`."""

    def __init__(self, port: int, url: str, tmp_path, demo: bool = False) -> None:
        from web.app import StudioApp

        params = PipelineParams(calibration_dir=str(tmp_path / "cal"), recordings_dir=str(tmp_path / "rec"))
        self.pipeline = Pipeline(params, opener=lambda u, d: Device.open(u, d))
        self.app = StudioApp(self.pipeline, port=port, demo=demo, list_ports=lambda: ["sim://", url])
        self.pipeline.start(url)
        self.thread = threading.Thread(target=self.app.serve, daemon=True)
        self.thread.start()

    def wait(self, predicate, timeout_s: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        self.app.stop()
        self.thread.join(5)
        self.pipeline.stop()
        self.app.close()


@pytest.fixture
def studio(port, tmp_path):
    made: list[Studio] = []

    def make(url="sim://?seed=11", demo=False):
        made.append(Studio(port, url, tmp_path, demo))
        return made[-1]

    yield make
    for s in made:
        s.close()


def _select(page, handle, option: str) -> None:
    page.locator(f"[id='{handle._impl.uuid}']").click()
    page.get_by_role("option", name=option, exact=True).click()


def test_the_page_loads_with_no_network_beyond_the_studio(studio, page, artifacts):
    s = studio()
    outside: list[str] = []

    def route(r):
        url = r.request.url
        if url.startswith(("http://127.0.0.1", "ws://127.0.0.1", "blob:", "data:")):
            r.continue_()
        else:
            outside.append(url)
            r.abort()

    page.route("**/*", route)
    open_studio(page, s.app.url)
    page.wait_for_timeout(1500)
    assert outside == []
    assert board_quat(page) is not None


def test_selecting_frame_and_algorithm_in_the_panel_changes_the_page(studio, page):
    s = studio()
    open_studio(page, s.app.url)
    assert s.wait(lambda: len(s.app.tabs) == 1)
    tab = s.app.tabs[0]
    open_tab(page, "Fusion")
    wait_for_label(page, "/board/axis_x", "x (NED)")
    _select(page, tab.panel.fusion.frame, "Android")
    wait_for_label(page, "/board/axis_x", "x (Android)")
    assert s.wait(lambda: s.pipeline.snapshot().frame == "Android")
    _select(page, tab.panel.fusion.algorithm, "tilt")
    assert s.wait(lambda: s.pipeline.snapshot().algorithm == "tilt")
    # tilt has no heading: the page's readout and the board's heading go to zero yaw
    page.wait_for_function("() => document.body.innerText.includes('yaw 0.0°')", timeout=90000)


def test_calibration_grows_the_raw_cloud_and_an_accepted_fit_appears(studio, page, artifacts):
    s = studio("sim://?seed=12&speed=4")
    open_studio(page, s.app.url)
    page.wait_for_function(f"() => ({NODE_COUNT_JS})('/mag/raw') > 1", timeout=90000)  # before any calibration
    open_tab(page, "Mag cal")
    page.get_by_role("button", name="Start / restart").click()
    assert s.wait(lambda: s.pipeline.snapshot().calibration.running, 10)
    page.wait_for_function(f"() => {{ const n = ({NODE_COUNT_JS})('/mag/raw'); return n > 1 && n < 400; }}",
                           timeout=90000)  # the collected cloud starts small...
    early = page.evaluate(NODE_COUNT_JS, "/mag/raw")
    page.wait_for_function(f"(n) => ({NODE_COUNT_JS})('/mag/raw') > n + 100", arg=early, timeout=40000)  # ...and grows
    assert s.wait(lambda: s.pipeline.snapshot().calibration.magnetic is not None, 60)
    page.get_by_role("button", name="Accept", exact=True).click()
    page.wait_for_timeout(500)
    if page.get_by_role("button", name="Accept anyway").count():  # not "ready" yet: the page asks first
        page.get_by_role("button", name="Accept anyway").click()
    assert s.wait(lambda: s.pipeline.snapshot().calibration.locked, 20)
    page.get_by_role("button", name="Save for this board").click()
    assert s.wait(lambda: s.pipeline.snapshot().calibration.saved_to is not None, 20)
    page.wait_for_function("() => !!window.__viserMutable.nodeRefFromName['/mag/fit']", timeout=90000)
    page.wait_for_function(f"() => ({NODE_COUNT_JS})('/mag/calibrated') > 50", timeout=90000)
    assert "Fit error" in page.inner_text("body")
    dismiss_notifications(page)
    page.screenshot(path=str(artifacts / "magcal.png"))


def test_charts_hold_data_and_a_screenshot_is_saved(studio, page, artifacts):
    s = studio()
    open_studio(page, s.app.url)
    open_tab(page, "Charts")  # the charts are a tab of the panel (#29), not a folder under every tab
    page.wait_for_function(
        "() => window.__viserTestpoints && Object.values(window.__viserTestpoints.uplots || {}).filter("
        "u => u.chart && u.chart.data[0].length > 50).length >= 4", timeout=90000)
    assert sorted(uplot_lengths(page))[-1] > 50
    assert dismiss_notifications(page) >= 0
    page.wait_for_timeout(300)
    path = artifacts / "studio.png"
    page.screenshot(path=str(path))
    assert path.stat().st_size > 10000


def test_several_tabs_have_their_own_view_and_a_closing_tab_costs_nothing(studio, browser_context):
    s = studio()
    pages = [browser_context.new_page() for _ in range(3)]
    try:
        for p in pages:
            open_studio(p, s.app.url)
        assert s.wait(lambda: len(s.app.tabs) == 3)
        tabs = list(s.app.tabs)
        tabs[0].set_ghosts(["gyro"])  # one tab compares algorithms, the others do not
        pages[0].wait_for_function("() => !!window.__viserMutable.nodeRefFromName['/ghosts/gyro']", timeout=90000)
        assert pages[1].evaluate("() => !!window.__viserMutable.nodeRefFromName['/ghosts/gyro']") is False
        pages[2].close()
        assert s.wait(lambda: len(s.app.tabs) == 2, 20)
        before = s.pipeline.snapshot().samples_total
        q1 = board_quat(pages[0])
        pages[0].wait_for_timeout(1000)
        assert s.pipeline.snapshot().samples_total > before + 50
        # the tab left keeps moving; a page drawn in software beside two suites can take seconds a frame
        assert wait_until(lambda: board_quat(pages[0]) != q1, 60), "the remaining tab's board stopped"
    finally:
        for p in pages[:2]:
            p.close()


def test_serving_the_lan_is_explicit_and_warns(port):
    proc = subprocess.Popen([sys.executable, "-m", "studio", "run", "--no-browser", "--host", "0.0.0.0",
                             "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (lines and lines[-1].startswith("Studio running")):
            lines.append(proc.stdout.readline())
        assert lines[-1].startswith(f"Studio running at http://0.0.0.0:{port}/?token=")
        control = next(line for line in lines if line.startswith("Control link: "))
        viewer = next(line for line in lines if line.startswith("Viewer link (read-only): "))
        assert f":{port}/?token=" in control and f":{port}/?token=" in viewer
        assert control.split("token=")[1] != viewer.split("token=")[1]
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=20)
    assert "WARNING" in err and "network" in err and "control link" in err
    assert proc.returncode == 0


def test_the_evaluate_folder_analyses_a_still_board_and_shows_timing(studio, page):
    s = studio("sim://?profile=still&seed=2&speed=20")
    open_studio(page, s.app.url)
    assert s.wait(lambda: s.pipeline.snapshot().samples_total > 6000 and len(s.app.tabs) == 1, 60)
    open_tab(page, "Evaluate")  # a tab of the panel (#29), no longer a folder
    page.get_by_role("button", name="Analyse noise (keep the board still)").click()
    page.wait_for_function("() => document.body.innerText.includes('gyro ARW')", timeout=90000)
    body = page.inner_text("body")
    assert "µg/√Hz" in body and "jitter" in body and "gaps" in body
    tab = s.app.tabs[0]
    data = tab.evaluate.allan.data
    assert len(data[0]) > 5  # τ grid of the Allan curve
    assert len(data) == 10  # τ, three axes, then each axis's 68 % lower and upper bound
    for axis in range(3):
        adev, lo, hi = data[1 + axis], data[4 + 2 * axis], data[5 + 2 * axis]
        assert np.all(lo < adev) and np.all(adev < hi)


def test_replay_tab_pauses_and_changes_speed(studio, page, tmp_path):
    from tests.test_replay import _record

    path = tmp_path / "r.sfr"
    _record(path, 20.0)
    s = studio(f"replay://{path}?speed=1&hold=1")
    open_studio(page, s.app.url)
    assert s.wait(lambda: s.pipeline.snapshot().replay is not None and len(s.app.tabs) == 1)
    tab = s.app.tabs[0]
    open_tab(page, "Replay")
    page.get_by_role("button", name="Pause").click()
    assert s.wait(lambda: s.pipeline.snapshot().replay["paused"], 10)
    page.wait_for_function("() => document.body.innerText.includes('paused')", timeout=90000)
    _select(page, tab.panel.replay.replay_speed, "max")
    page.get_by_role("button", name="Play").click()
    assert s.wait(lambda: s.pipeline.snapshot().replay["speed"] is None, 10)
    assert s.wait(lambda: s.pipeline.snapshot().replay["fraction"] > 0.99, 20)
