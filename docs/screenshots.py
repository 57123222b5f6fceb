"""Saves the docs' screenshots: every control-panel tab at 1600×1000, and the demo at 1280×720 and 1920×1080.

    python docs/screenshots.py [--out docs/img] [--fill-s 6]

Runs the studio in this process on the simulated board (as benchmarks/web.py does) and photographs
it in headless Chromium (Debian's /usr/bin/chromium through playwright): docs/img/tab_device.png,
tab_fusion.png, tab_magcal.png, tab_accelgyro.png, tab_record.png, tab_replay.png, tab_view.png,
tab_charts.png, tab_evaluate.png, two_boards.png (a second simulated board on the same rig, mounted at 40°, 0°,
10°, with the Boards folder), demo_1280x720.png, demo_panels_1280x720.png (with the dial and the QR code) and
demo_1920x1080.png (overwritten). Calibrations and recordings go to a
throwaway folder, so the pictures show a fresh install and nothing of this machine's saved state.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from studio.device import Device  # noqa: E402
from studio.pipeline import Pipeline, PipelineParams  # noqa: E402
from tests.browser import dismiss_notifications, open_studio, open_tab, press  # noqa: E402
from tests.conftest import CHROMIUM, CHROMIUM_FLAGS  # noqa: E402

TABS = [("Device", "tab_device.png"), ("Fusion", "tab_fusion.png"), ("Mag cal", "tab_magcal.png"),
        ("Accel/gyro", "tab_accelgyro.png"), ("Record", "tab_record.png"), ("Replay", "tab_replay.png"),
        ("View", "tab_view.png"), ("Charts", "tab_charts.png"), ("Evaluate", "tab_evaluate.png")]
"""Each control-panel tab's name (as the page shows it) and its picture's file name."""

TAB_VIEWPORT = {"width": 1600, "height": 1000}
DEMO_VIEWPORTS = [{"width": 1280, "height": 720}, {"width": 1920, "height": 1080}]
SIM_URL = "sim://?seed=11"
EXAMPLE_LAN_ADDRESS = "192.0.2.7"
"""The viewer link's address in the demo's QR code picture (TEST-NET-1: documentation only)."""
SETTLE_MS = 1500
"""After a tab is clicked, or a refresh pause begins: the panel's 4 Hz refresh and the last frame land."""
SCREENSHOT_TIMEOUT_MS = 120000
"""Software WebGL on a loaded machine can take tens of seconds for a 1920×1080 frame."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Studio:
    """The studio on the simulator; its refresh loop can be paused so a screenshot sees a still page."""

    def __init__(self, demo: bool, state_dir: Path, url: str = SIM_URL) -> None:
        from web.app import StudioApp

        params = PipelineParams(calibration_dir=str(state_dir / "calibrations"),
                                recordings_dir=str(state_dir / "recordings"),
                                simulator_knows_its_iron=True)  # as `studio run` does: what a new user sees
        self.pipeline = Pipeline(params, opener=lambda u, d: Device.open(u, d))
        self.app = StudioApp(self.pipeline, port=free_port(), demo=demo, list_ports=lambda: ["sim://", url])
        self.pipeline.start(url)
        self._pause = threading.Event()
        self._thread: threading.Thread | None = None
        self.resume()

    def resume(self) -> None:
        self._pause.clear()
        self._thread = threading.Thread(target=self.app.serve, kwargs={"stop": self._pause}, daemon=True)
        self._thread.start()

    def pause(self) -> None:
        """Stops refreshing the page (the pipeline runs on): at 60 pose refreshes a second, software
        WebGL may never finish the frame a screenshot waits for."""
        self._pause.set()
        self._thread.join(10)

    def close(self) -> None:
        self.pause()
        self.app.close()


CLOSE_NOTIFICATIONS_JS = """() => { const b = [...document.querySelectorAll('.mantine-Notification-closeButton')];
  b.forEach(x => x.click()); return b.length; }"""


def close_notifications(page, timeout_ms: int = 10000) -> None:
    """Closes every notice on screen, until none is left (the WebGL one may come seconds late, and a
    playwright click on a loaded machine can time out, which tests.browser.dismiss_notifications forgives)."""
    dismiss_notifications(page, wait_ms=500)
    deadline_s = time.monotonic() + timeout_ms / 1000
    while page.evaluate(CLOSE_NOTIFICATIONS_JS) and time.monotonic() < deadline_s:
        page.wait_for_timeout(300)  # the close animation runs before the notice leaves the DOM


def still_screenshot(page, studio: Studio, path: Path) -> None:
    studio.pause()
    close_notifications(page)
    page.wait_for_timeout(SETTLE_MS)
    page.screenshot(path=str(path), timeout=SCREENSHOT_TIMEOUT_MS)
    studio.resume()
    print(f"saved {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}", flush=True)


def shoot_tabs(ctx, out: Path, state_dir: Path, fill_s: float) -> None:
    studio = Studio(demo=False, state_dir=state_dir)
    page = ctx.new_page()
    try:
        page.set_viewport_size(TAB_VIEWPORT)
        open_studio(page, studio.app.url)
        dismiss_notifications(page)
        page.wait_for_timeout(fill_s * 1000)  # the pose moves and the chart windows fill
        for name, filename in TABS:
            open_tab(page, name)
            page.wait_for_timeout(SETTLE_MS)
            still_screenshot(page, studio, out / filename)
    finally:
        page.close()
        studio.close()


def shoot_two_boards(ctx, out: Path, state_dir: Path, fill_s: float) -> None:
    """Two simulated boards of one rig (they share the motion's clock), the second mounted at (40°, 0°, 10°)."""
    start = time.monotonic() + 0.5
    studio = Studio(demo=False, state_dir=state_dir, url=f"sim://?profile=clean&seed=5&start={start}")
    studio.app.add_board(f"sim://?profile=clean&seed=5&mount=40,0,10&noise_seed=9&start={start}")
    page = ctx.new_page()
    try:
        page.set_viewport_size(TAB_VIEWPORT)
        open_studio(page, studio.app.url)
        page.wait_for_function("() => !!window.__viserMutable.nodeRefFromName['/boards/1']", timeout=120000)
        dismiss_notifications(page)
        page.wait_for_timeout(max(fill_s, 12.0) * 1000)  # the mounting fit needs turns of both boards
        press(page, page.get_by_role("button", name="Align mounting"),
              lambda: studio.app.boards.alignments)  # as a user does: the table's mount column fills
        page.wait_for_timeout(SETTLE_MS)
        still_screenshot(page, studio, out / "two_boards.png")
    finally:
        page.close()
        studio.close()


def shoot_demo(ctx, out: Path, state_dir: Path, fill_s: float) -> None:
    studio = Studio(demo=True, state_dir=state_dir)
    studio.app.share_on(EXAMPLE_LAN_ADDRESS)  # so that Q shows a QR code (of a link nobody can reach)
    try:
        for i, viewport in enumerate(DEMO_VIEWPORTS):
            page = ctx.new_page()
            try:
                page.set_viewport_size(viewport)
                open_studio(page, studio.app.url)
                dismiss_notifications(page)
                page.wait_for_timeout(fill_s * 1000)
                size = f"{viewport['width']}x{viewport['height']}"
                still_screenshot(page, studio, out / f"demo_{size}.png")
                if i == 0:  # the same view with the heading dial (D) and the viewer link's QR code (Q)
                    tab = studio.app.tabs[-1]
                    tab.toggle(tab.dial_panel)
                    tab.toggle(tab.share_panel)
                    page.wait_for_timeout(SETTLE_MS)
                    still_screenshot(page, studio, out / f"demo_panels_{size}.png")
            finally:
                page.close()
    finally:
        studio.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    ap.add_argument("--fill-s", type=float, default=6.0, help="seconds of streaming before the first picture")
    args = ap.parse_args()
    if not os.path.exists(CHROMIUM):
        print(f"{CHROMIUM} is missing (apt-get install -y chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    args.out.mkdir(parents=True, exist_ok=True)
    state_dir = Path(tempfile.mkdtemp(prefix="studio-screenshots-"))
    started_s = time.monotonic()
    try:
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(str(state_dir / "chromium"), executable_path=CHROMIUM,
                                                       headless=True, args=CHROMIUM_FLAGS)
            try:
                shoot_tabs(ctx, args.out, state_dir, args.fill_s)
                shoot_two_boards(ctx, args.out, state_dir, args.fill_s)
                shoot_demo(ctx, args.out, state_dir, args.fill_s)
            finally:
                ctx.close()
    finally:
        shutil.rmtree(state_dir, ignore_errors=True)
    print(f"done in {time.monotonic() - started_s:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
