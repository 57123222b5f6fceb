"""The studio web app: a viser server on 127.0.0.1 that draws pipeline snapshots for every open tab.

Each tab (browser client) gets its own view state: its own `/board` pose node (with its heading
offset and ghosts), panel and charts. The magnetometer sphere is shared. `StudioApp.serve()` runs
the refresh loop in the calling thread: pose at ~30 Hz, charts at ~15 Hz, panel and sphere at
~4 Hz. It never calls the device: it reads `pipeline.snapshot()` and posts commands.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable

import viser

from studio.pipeline import Pipeline, StudioSnapshot
from web.charts import AnglesChart, RateChart, SensorChart
from web.evaluate import EvaluateTab
from web.magsphere import MagSphereView
from web.models import ModelError, load_user_model
from web.multiboard import BoardsModel, BoardsTab
from web.panel import Panel, TabState
from web.pose import PoseView, board_to_enu

log = logging.getLogger(__name__)


class PortBusyError(RuntimeError):
    """The port asked for is taken (viser would silently move to the next one)."""


def _default_ports() -> list[str]:
    from studio.transports import list_devices

    return [d.url for d in list_devices()]


class TabView(TabState):
    """Everything one browser tab shows."""

    def __init__(self, client: viser.ClientHandle, pipeline: Pipeline, app: "StudioApp") -> None:
        self.client = client
        self.app = app
        self.pose = PoseView(client.scene)
        self.ghost_names: list[str] = []
        self.boards_tab: BoardsTab | None = None
        if app.demo:
            self.readout = client.gui.add_html("")
            self.panel = None
            self.angles = None
            self.sensors = []
            self.rate_chart = None
            self.evaluate = None
        else:
            self.readout = None
            self.panel = Panel(client.gui, pipeline, self, app.list_ports)
            with client.gui.add_folder("Charts", expand_by_default=True):
                self.angles = AnglesChart(client.gui)
                self.sensors = [SensorChart(client.gui, s) for s in ("accel", "gyro", "mag")]
                self.rate_chart = RateChart(client.gui)
            self.evaluate = EvaluateTab(client.gui, pipeline)
        if app.demo:  # the board fills the view; north points away from the viewer
            client.camera.position = (0.0, -1.3, 0.8)
            client.camera.look_at = (0.0, 0.0, 0.0)
        else:  # the board and the magnetometer sphere beside it
            client.camera.position = (-0.9, -2.4, 1.6)
            client.camera.look_at = (-0.6, 0.2, 0.0)

    # --- view state (TabState) ------------------------------------------------------------------
    def set_ghosts(self, names: list[str]) -> None:
        self.ghost_names = names
        self.pose.set_ghosts(names)

    def align(self) -> None:
        self.pose.align_with_display()

    def unalign(self) -> None:
        self.pose.clear_alignment()

    def set_raw_charts(self, raw: bool) -> None:
        for chart in self.sensors:
            chart.raw = raw

    def set_sphere_visible(self, visible: bool) -> None:
        # A client-scoped node shadows the shared one for this tab only.
        self.client.scene.add_frame("/mag", show_axes=False, visible=visible, position=self.app.sphere.root.position)

    def load_model(self, filename: str | None, data: bytes | None, client=None) -> None:
        if filename is None or data is None:
            self.pose.set_model(None)
            return
        try:
            self.pose.set_model(load_user_model(filename, data))
        except (ModelError, UnicodeDecodeError) as exc:
            self.client.add_notification("Cannot load that model", str(exc), color="red", auto_close_seconds=8.0)

    def add_board(self, url: str) -> None:
        self.app.add_board(url)

    def _boards(self) -> BoardsTab | None:
        if self.boards_tab is None and self.app.boards.extra and not self.app.demo:
            self.boards_tab = BoardsTab(self.client, self.app.boards, self._notify)
        return self.boards_tab

    def _notify(self, title: str, body: str) -> None:
        self.client.add_notification(title, body, auto_close_seconds=8.0)

    # --- refresh ------------------------------------------------------------------------------------
    def refresh_boards(self, snaps: list[StudioSnapshot], primary: StudioSnapshot, parts: set[str]) -> None:
        boards = self._boards()
        if boards is None:
            return
        if "pose" in parts:
            boards.refresh_pose(snaps, self.pose.heading_offset)
        if "panel" in parts:
            boards.refresh_panel(primary, snaps)

    def refresh_pose(self, snap: StudioSnapshot) -> None:
        o = snap.orientations.get(snap.algorithm)
        self.pose.show_axes(snap.frame)
        if o is not None:
            self.pose.show(board_to_enu(o))
        for name in self.ghost_names:
            g = snap.orientations.get(name)
            if g is not None:
                self.pose.show_ghost(name, board_to_enu(g))

    def refresh_charts(self, snap: StudioSnapshot) -> None:
        if self.angles is None:
            return
        self.angles.update(snap.chart)
        for chart in self.sensors:
            chart.update(snap.chart)

    def refresh_panel(self, snap: StudioSnapshot) -> None:
        if self.panel is not None:
            self.panel.update(snap)
            self.rate_chart.update(snap.host_t_s, snap.rate_hz, snap.errors_total)
            self.evaluate.refresh()
        if self.readout is not None:
            self.readout.content = demo_readout(snap)


def demo_readout(snap: StudioSnapshot) -> str:
    """The kiosk view's big yaw/pitch/roll numbers."""
    o = snap.orientations.get(snap.algorithm)
    if o is None:
        body = f"<div style='font-size:20px;color:#868e96'>{snap.status}</div>"
    else:
        cells = "".join(
            f"<div style='text-align:center'><div style='font-size:16px;color:#868e96'>{name}</div>"
            f"<div style='font-size:44px;font-weight:700;font-variant-numeric:tabular-nums'>{value:6.1f}°</div></div>"
            for name, value in (("yaw", o.yaw_deg), ("pitch", o.pitch_deg), ("roll", o.roll_deg)))
        body = f"<div style='display:flex;justify-content:space-around'>{cells}</div>"
    return f"<div style='padding:6px'>{body}</div>"


class StudioApp:
    def __init__(self, pipeline: Pipeline, host: str = "127.0.0.1", port: int = 8080, demo: bool = False,
                 extra_pipelines: tuple[Pipeline, ...] = (),
                 pose_hz: float = 60.0, chart_hz: float = 10.0, panel_hz: float = 4.0,
                 list_ports: Callable[[], list[str]] = _default_ports) -> None:
        self.pipeline = pipeline
        self.boards = BoardsModel(pipeline)
        for extra in extra_pipelines:
            self.boards.add(extra)
        self.demo = demo
        self.list_ports = list_ports
        self.server = viser.ViserServer(host=host, port=port, label="Sensor Fusion Studio", verbose=False)
        actual = self.server.get_port()
        if port != 0 and actual != port:
            self.server.stop()
            raise PortBusyError(f"port {port} on {host} is already in use; choose another with --port")
        self.host, self.port = host, actual
        self.server.gui.configure_theme(control_width="large" if demo else "medium", show_share_button=False,
                                        dark_mode=demo)
        self.server.scene.set_up_direction("+z")
        self.sphere = MagSphereView(self.server)
        if demo:
            self.sphere.root.visible = False
        self.periods_s = {"pose": 1.0 / pose_hz, "chart": 1.0 / chart_hz, "panel": 1.0 / panel_hz}
        self._stop = threading.Event()
        self._tabs: dict[int, TabView] = {}
        self._tabs_lock = threading.Lock()
        self.refreshes = 0

        @self.server.on_client_connect
        def _(client: viser.ClientHandle) -> None:
            tab = TabView(client, pipeline, self)
            with self._tabs_lock:
                self._tabs[client.client_id] = tab

        @self.server.on_client_disconnect
        def _(client: viser.ClientHandle) -> None:
            with self._tabs_lock:
                self._tabs.pop(client.client_id, None)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    @property
    def tabs(self) -> list[TabView]:
        with self._tabs_lock:
            return list(self._tabs.values())

    def add_board(self, url: str) -> Pipeline:
        """Connects one more board (its own pipeline), shown beside the primary one."""
        pipe = Pipeline(self.pipeline.params, algorithm=self.pipeline.snapshot().algorithm,
                        frame=self.pipeline.snapshot().frame, opener=self.pipeline.opener)
        pipe.start(url)
        self.boards.add(pipe)
        return pipe

    def refresh(self, parts: set[str]) -> None:
        snap = self.pipeline.snapshot()
        extra = [p.snapshot() for p in self.boards.extra]
        if "panel" in parts and not self.demo:
            self.sphere.update(snap)
        if "pose" in parts and extra:
            self.boards.update(snap, extra)
        connected = set(self.server.get_clients())
        for tab in self.tabs:
            if tab.client.client_id not in connected:
                continue  # closed since the last refresh: its disconnect handler drops it next
            try:
                if extra:
                    tab.refresh_boards(extra, snap, parts)
                if "pose" in parts:
                    tab.refresh_pose(snap)
                    tab.client.flush()  # send the pose now rather than at viser's next 1/60 s window
                if "chart" in parts:
                    tab.refresh_charts(snap)
                if "panel" in parts:
                    tab.refresh_panel(snap)
            except Exception:  # a tab closing mid-update must not stop the others
                log.debug("refresh of a tab failed", exc_info=True)
        self.refreshes += 1

    def serve(self, duration_s: float | None = None, stop: threading.Event | None = None) -> None:
        """Refreshes until `stop()` or the `stop` event (or for `duration_s`)."""
        start = time.monotonic()
        due = {name: start for name in self.periods_s}
        while not self._stop.is_set() and not (stop is not None and stop.is_set()):
            now = time.monotonic()
            if duration_s is not None and now - start >= duration_s:
                break
            parts = {name for name, t in due.items() if now >= t}
            if parts:
                self.refresh(parts)
                for name in parts:
                    due[name] = now + self.periods_s[name]
            (stop or self._stop).wait(max(0.0, min(due.values()) - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._stop.set()
        for pipe in self.boards.extra:
            pipe.stop()
        self.server.stop()
