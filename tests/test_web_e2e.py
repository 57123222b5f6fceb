"""End to end in headless Chromium: `studio run` serves a page whose board follows the simulator."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from studio.device import Device
from studio.pipeline import Pipeline
from tests.browser import board_quat, dismiss_notifications, open_studio, open_tab, uplot_lengths
from tests.rotation_oracle import angle_deg

pytestmark = pytest.mark.browser


def _start_studio(port: int, *extra: str) -> tuple[subprocess.Popen, str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "studio", "run", "--no-browser", "--port", str(port), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith("Studio running at "):
            return proc, line.split("at ", 1)[1].strip()
        if proc.poll() is not None:
            break
    proc.kill()
    raise AssertionError(f"studio did not start: {proc.stderr.read()}")


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()


def test_studio_run_serves_a_moving_board_and_a_live_chart(page, port, artifacts):
    proc, url = _start_studio(port)
    try:
        assert url == f"http://127.0.0.1:{port}/"
        open_studio(page, url)
        first = board_quat(page)
        page.wait_for_timeout(1500)
        second = board_quat(page)
        assert first is not None and second is not None
        assert abs(np.linalg.norm(second) - 1.0) < 1e-3
        assert angle_deg(tuple(first), tuple(second)) > 1.0, "the board must move"
        open_tab(page, "Charts")  # the charts are a tab of the panel (#29)
        page.wait_for_function("() => window.__viserTestpoints && Object.keys(window.__viserTestpoints.uplots||{}).length > 0",
                               timeout=90000)
        page.wait_for_function(
            "() => Object.values(window.__viserTestpoints.uplots).some(u => u.chart && u.chart.data[0].length > 50)",
            timeout=90000)
        assert max(uplot_lengths(page)) > 50
        dismiss_notifications(page)
        page.screenshot(path=str(artifacts / "studio_run.png"))
    finally:
        _stop(proc)
    assert proc.returncode == 0


def test_board_in_the_page_follows_the_simulator_truth(page, port):
    from web.app import StudioApp

    devices: list[Device] = []

    def opener(url, dialect):
        devices.append(Device.open(url, dialect))
        return devices[-1]

    pipeline = Pipeline(opener=opener)
    app = StudioApp(pipeline, port=port)
    pipeline.start("sim://?profile=clean&seed=3")
    serve = threading.Thread(target=app.serve, daemon=True)
    serve.start()
    try:
        open_studio(page, app.url)
        page.wait_for_timeout(1000)
        sim = devices[0].transport
        errors = []
        for _ in range(8):
            shown = page.evaluate("() => Array.from(window.__viserMutable.nodePoseData['/board'].wxyz)")
            now = time.monotonic()
            # The page lags the board by the websocket and its worker's pacing (seconds when software
            # WebGL loads the machine): the pose it received must lie on the truth of the last 3 s.
            recent = [q for t, q in list(sim.truth_history) if now - 3.0 <= t <= now]
            errors.append(min(angle_deg(tuple(shown), q) for q in recent))
            page.wait_for_timeout(400)
        assert np.median(errors) < 5.0, errors
    finally:
        app.stop()
        serve.join(5)
        pipeline.stop()
        app.close()


def test_a_busy_port_is_a_clear_error_not_another_port(port):
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()
        proc = subprocess.run([sys.executable, "-m", "studio", "run", "--no-browser", "--port", str(port)],
                              capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert f"port {port}" in proc.stderr and "already in use" in proc.stderr
    assert "Studio running" not in proc.stdout
