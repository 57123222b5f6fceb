"""The studio web app: a viser server on 127.0.0.1 that draws pipeline snapshots.

`StudioApp.serve()` runs the refresh loop in the calling thread: pose at ~30 Hz, charts at
~15 Hz, panel at ~5 Hz. It never calls the device; it reads `pipeline.snapshot()`.
"""

from __future__ import annotations

import threading
import time

import viser

from studio.pipeline import Pipeline
from web.charts import AnglesChart
from web.panel import Panel
from web.pose import PoseView, board_to_enu


class PortBusyError(RuntimeError):
    """The port asked for is taken (viser would silently move to the next one)."""


class StudioApp:
    def __init__(self, pipeline: Pipeline, host: str = "127.0.0.1", port: int = 8080,
                 pose_hz: float = 30.0, chart_hz: float = 15.0, panel_hz: float = 5.0) -> None:
        self.pipeline = pipeline
        self.server = viser.ViserServer(host=host, port=port, label="Sensor Fusion Studio", verbose=False)
        actual = self.server.get_port()
        if port != 0 and actual != port:
            self.server.stop()
            raise PortBusyError(f"port {port} on {host} is already in use; choose another with --port")
        self.host, self.port = host, actual
        self.server.gui.configure_theme(control_width="medium", show_share_button=False, dark_mode=False)
        self.pose = PoseView(self.server)
        self.panel = Panel(self.server, pipeline)
        self.angles_chart = AnglesChart(self.server)
        self.periods_s = {"pose": 1.0 / pose_hz, "chart": 1.0 / chart_hz, "panel": 1.0 / panel_hz}
        self._stop = threading.Event()

        @self.server.on_client_connect
        def _(client: viser.ClientHandle) -> None:
            # A view from the south-east, above the desk: the board fills the view, north points away.
            client.camera.position = (0.9, -1.5, 1.1)
            client.camera.look_at = (0.0, 0.0, 0.0)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def refresh(self, parts: set[str]) -> None:
        snap = self.pipeline.snapshot()
        if "pose" in parts:
            o = snap.orientations.get(snap.algorithm)
            if o is not None:
                self.pose.show(board_to_enu(o))
        if "chart" in parts:
            self.angles_chart.update(snap.chart)
        if "panel" in parts:
            self.panel.update(snap)

    def serve(self, duration_s: float | None = None) -> None:
        """Refreshes until `stop()` (or for `duration_s`)."""
        start = time.monotonic()
        due = {name: start for name in self.periods_s}
        while not self._stop.is_set():
            now = time.monotonic()
            if duration_s is not None and now - start >= duration_s:
                break
            parts = {name for name, t in due.items() if now >= t}
            if parts:
                self.refresh(parts)
                for name in parts:
                    due[name] = now + self.periods_s[name]
            self._stop.wait(max(0.0, min(due.values()) - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._stop.set()
        self.server.stop()
