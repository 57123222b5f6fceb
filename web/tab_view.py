"""One browser tab's view: its pose scene, panel, charts and notices (a control tab's own, or a viewer's), and the demo's parts.

`web.app.StudioApp` builds a `TabView` for each tab that connects and refreshes it from the pipeline's
snapshots; everything one tab shows and may change for itself lives here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import viser

from studio.pipeline import Pipeline, PoseSnapshot, StudioSnapshot
from web.charts import AnglesChart, RateChart, SensorChart
from web.evaluate import EvaluateTab
from web.models import ModelError, load_user_model
from web.multiboard import BoardsTab
from web.near_clip import Ball, Box, near_plane_m
from web.panel import Panel, ViewerPanel
from web.tabs.state import TabState
from web.wakes import client_buffer
from web.pose import PoseView
from web.target_pose import TargetPoseView
from web.dial import heading_dial_svg
from studio.samples import Quat
from web.readout import DEMO, readout_html
from web.share import share_html
from web.status import notice_colour, status_html, status_level


DEMO_CONTROLS_WIDTH_PX = 480
"""Width of the demo's control panel (H), CSS px: its seven tabs (no icons, 50-85 px each; the demo has no
Charts or Evaluate tab) in one row."""
DEMO_CONTROLS_HEIGHT_PX = 430
"""Height of the demo's control panel (H), CSS px: it ends above the readout in a 1280×720 window."""
DEMO_DIAL_WIDTH_PX = 280
"""Width of the demo's heading dial panel (D), CSS px: the dial (web.dial.DIAL_PX) and its margins."""
DEMO_SHARE_WIDTH_PX = 300
"""Width of the demo's QR code panel (Q), CSS px: the code (web.share) and its margins."""

STUDIO_CAMERA_M, STUDIO_LOOK_AT_M = (0.3, -3.3, 2.2), (1.1, 0.2, 0.0)
"""The studio's camera and where it looks, m: the board and the magnetometer sphere beside it, left of the panel."""
DEMO_CAMERA_M = (0.0, -1.09, 1.30)
"""The demo camera, m: 1.7 m from the board, 50° above its horizon, on the south side."""
DEMO_LOOK_AT_M = (0.0, 0.0, -0.85)
"""Where the demo camera looks, m: below the board, so that at viser's 75° field of view the board stands
in the upper half of the page (y 95–386 px of 720), clear of the readout along its foot."""


@dataclass(frozen=True, slots=True)
class FramePose:
    """What one display frame shows of the board, computed once for every tab (each adds its heading offset)."""

    frame: str
    """The frame whose device axes are drawn."""
    board: Quat | None
    """The board-to-ENU pose to draw now (web.smooth), None before the first pose."""
    ghosts: dict[str, Quat] = field(default_factory=dict)
    """Board-to-ENU pose of each algorithm some tab shows as a ghost."""


class TabView(TabState):
    """Everything one browser tab shows."""

    def __init__(self, client: viser.ClientHandle, pipeline: Pipeline, app,
                 read_only: bool = False) -> None:
        self.client = client
        self.buffer = client_buffer(client)
        """viser's message buffer of this tab (web.wakes holds it while this tab's messages are pushed)."""
        self.app = app
        """The `web.app.StudioApp` that built this tab: its shared scene parts, gate and settings (not imported
        here, as the app imports this module)."""
        self.read_only = read_only
        """A viewer's tab (the LAN viewer link): everything is shown, nothing can be pressed."""
        if read_only:
            self.pose = app.viewer_pose  # every viewer watches the one broadcast scene
        else:
            self.pose = PoseView(client.scene)
            if app.model is not None:
                self.pose.set_model(app.model)
        self.target = TargetPoseView(client.scene)
        """The ghost of the pose a guided accelerometer capture asks for (web.target_pose)."""
        self.ghost_names: list[str] = []
        self.boards_tab: BoardsTab | None = None
        self.shown_model = app.model
        """The model this tab draws as its board (None: the bundled PCB); the further boards stand clear of it."""
        self.notices_seen = max((n.id for n in pipeline.snapshot().notices), default=0)
        """The newest pipeline notice this tab has shown (older ones predate the tab)."""
        self.refresh_error: str | None = None
        """Why this tab's last refresh failed, shown in its status line until one succeeds."""
        self.panel = None
        self.viewer_panel = None
        self.angles = None
        self.sensors = []
        self.rate_chart = None
        self.evaluate = None
        self.controls = self.dial_panel = self.dial = self.share_panel = None
        if app.demo:
            self._build_demo(client, pipeline, read_only)
        else:
            self.readout = None
            if read_only:
                self.viewer_panel = ViewerPanel(client.gui)
            else:
                self.panel = Panel(client.gui, pipeline, self, app.list_ports)
            # a control tab's charts and evaluation are tabs of its panel (not under every tab); a viewer's
            # read-only panel has no tabs, and its charts are the ones every viewer watches (web.viewer_charts)
            if not read_only or app.viewer_charts is None:
                charts = self.panel.tab("Charts") if self.panel else client.gui.add_folder("Charts",
                                                                                           expand_by_default=True)
                with charts:
                    self.angles = AnglesChart(client.gui)
                    self.sensors = [SensorChart(client.gui, s) for s in ("accel", "gyro", "mag")]
                    self.rate_chart = RateChart(client.gui)
            if not read_only:
                with self.panel.tab("Evaluate"):
                    self.evaluate = EvaluateTab(client.gui, pipeline, app.live_timing)
        # Set in the tab's first message batch, so the first frame is framed: the cameras are chosen so
        # that the board's bounding sphere stays clear of the demo's readout and of the compass letters
        # (tests/test_demo_calm_browser.py measures both through the page's own camera).
        if app.demo:  # the board in the upper half, above the readout; north points away from the viewer
            camera_m, look_at_m = DEMO_CAMERA_M, DEMO_LOOK_AT_M
        else:  # the board and the magnetometer sphere beside it, left of the (wide) control panel
            camera_m, look_at_m = STUDIO_CAMERA_M, STUDIO_LOOK_AT_M
        client.camera.position = camera_m
        client.camera.look_at = look_at_m
        client.camera.near = near_plane_m(camera_m, self.drawn_volumes())
        client.camera.on_update(self._camera_moved)

    def drawn_volumes(self) -> list[Ball | Box]:
        """Where this tab's scene draws something (web.near_clip): its world and board, the sphere, further boards."""
        volumes = self.pose.volumes() + [self.app.sphere.volume()]
        if self.boards_tab is not None:
            volumes += self.boards_tab.volumes()
        return volumes

    async def _camera_moved(self, camera) -> None:
        # on viser's event loop, where it takes scene and camera messages
        camera.near = near_plane_m(camera.position, self.drawn_volumes())

    def _build_demo(self, client: viser.ClientHandle, pipeline: Pipeline, read_only: bool) -> None:
        """The demo: the 3D view fills the page, the large readout (the main panel) runs along its foot,
        and the controls, the heading dial and the viewer link's QR code are panels of their own that a
        key shows or hides (viser offers no key events, but a command-palette command takes a hotkey)."""
        gui = client.gui
        self.readout = gui.add_html("")
        if not read_only:
            self.controls = gui.add_panel(visible=False)
            with self.controls.add_tab("Controls", icon=viser.Icon.ADJUSTMENTS):
                self.panel = Panel(gui, pipeline, self, self.app.list_ports, readout=False)
            # short enough to leave the readout at the foot of a 720 px window in view (it scrolls)
            self.controls.float(x=16, y=16, width=DEMO_CONTROLS_WIDTH_PX, height=DEMO_CONTROLS_HEIGHT_PX)
        self.dial_panel = gui.add_panel(visible=self.app.dial)
        with self.dial_panel.add_tab("Heading", icon=viser.Icon.COMPASS):
            self.dial = gui.add_html(heading_dial_svg(None))
        self.dial_panel.float(x=-16, y=16, width=DEMO_DIAL_WIDTH_PX)
        self.share_panel = gui.add_panel(visible=False)
        with self.share_panel.add_tab("Viewer link", icon=viser.Icon.QRCODE):
            gui.add_html(share_html(self.app.viewer_link, self.app.host))
        self.share_panel.float(x=-(16 + DEMO_DIAL_WIDTH_PX + 16), y=16, width=DEMO_SHARE_WIDTH_PX)  # beside the dial
        keys = [("D", "Show or hide the heading dial", "a compass card with the board's heading", self.dial_panel),
                ("Q", "Show or hide the viewer link's QR code", "for a phone in the audience (read-only)",
                 self.share_panel)]
        if self.controls is not None:
            keys.insert(0, ("H", "Show or hide the controls", "the studio's control panel over the 3D view",
                            self.controls))
        for key, label, description, panel in keys:
            command = gui.add_command(label, hotkey=key, description=description)
            command.on_trigger(lambda _e, panel=panel: self.toggle(panel))
        self.demo_keys = tuple(key for key, *_ in keys)
        """The demo's hotkeys, named under its readout."""

    def toggle(self, panel) -> None:
        """Shows one of the demo's panels (controls, dial, QR code), or hides it."""
        panel.visible = not panel.visible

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
            self.shown_model = None
            return
        refused = self.app.gate.refused_upload(self.client.client_id, filename)
        if refused is not None:
            limit_mb = self.app.gate.max_upload_bytes / 2**20
            self.client.add_notification("Model not loaded", f"{filename} is {refused / 2**20:.1f} MB; "
                                         f"the limit is {limit_mb:.0f} MB.", color="red", auto_close_seconds=10.0)
            return
        try:
            self.shown_model = load_user_model(filename, data)
            self.pose.set_model(self.shown_model)
        except (ModelError, UnicodeDecodeError) as exc:
            self.client.add_notification("Cannot load that model", str(exc), color="red", auto_close_seconds=8.0)

    def add_board(self, url: str) -> None:
        try:
            self.app.add_board(url)
        except ValueError as exc:
            self.client.add_notification("Board not added", str(exc), color="red", auto_close_seconds=8.0)

    def _boards(self) -> BoardsTab | None:
        if self.boards_tab is None and self.app.boards.extra and not self.app.demo:
            panel = self.panel or self.viewer_panel  # the Boards folder goes just under its readout
            self.boards_tab = BoardsTab(self.client, self.app.boards, self._notify,
                                        order=panel.readout.order + 0.5 if panel else None,
                                        user_model=lambda: self.shown_model, read_only=self.read_only)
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

    def refresh_pose(self, snap: StudioSnapshot | PoseSnapshot, shown: FramePose) -> None:
        """This tab's pose at `shown` (a viewer's is the broadcast scene's, drawn once for all of them)."""
        if not self.read_only:
            show_frame_pose(self.pose, shown, self.ghost_names)
        self.target.follow(self.pose.shown)  # re-sent only when the target moved (60 Hz here)

    def refresh_charts(self, snap: StudioSnapshot) -> None:
        if self.readout is not None:  # the demo's numerals and dial follow the board at the chart rate
            self.refresh_demo(snap)
        if self.angles is None:
            return
        shared = self.app.shared_for(snap)
        self.angles.update(snap.chart, snap.angle_history, self.ghost_names, snap.algorithm, shared)
        for chart in self.sensors:
            chart.update(snap.chart, shared=shared)

    def refresh_panel(self, snap: StudioSnapshot) -> None:
        shared = self.app.shared_for(snap)
        error = self.refresh_error or self.app.display_error
        if ("status", error) not in shared:
            shared[("status", error)] = status_html(snap, error)
        status = shared[("status", error)]
        if self.panel is not None:
            if "panel readout" not in shared:  # the same for every control tab
                shared["panel readout"] = self.panel.readout_html(snap)
            self.panel.update(snap, status, shared["panel readout"])
        if self.evaluate is not None:
            self.evaluate.refresh()
        if self.viewer_panel is not None:
            if "viewer panel" not in shared:  # the same for every viewer
                shared["viewer panel"] = ViewerPanel.contents(snap)
            self.viewer_panel.show(status, shared["viewer panel"])
        if self.rate_chart is not None:
            self.rate_chart.update(snap.host_t_s, snap.rate_hz, snap.errors_total)
        self.target.ask(snap.calibration)
        self.show_notices(snap)

    def refresh_demo(self, snap: StudioSnapshot) -> None:
        """The demo's readout, and its dial when shown."""
        error = self.refresh_error or self.app.display_error
        self.readout.content = demo_readout(snap, status_html(snap, error), error, self.demo_keys)
        if self.dial_panel.visible:
            o = snap.orientations.get(snap.algorithm)
            self.dial.content = heading_dial_svg(None if o is None else o.compass_deg)

    def show_notices(self, snap: StudioSnapshot) -> None:
        """Each pipeline notice newer than this tab has seen, once, as a notification (plain text)."""
        for notice in snap.notices:
            if notice.id <= self.notices_seen:
                continue
            self.notices_seen = notice.id
            if self.read_only and notice.level == "info":
                continue
            self.client.add_notification(notice.level.capitalize(), notice.text, color=notice_colour(notice.level),
                                         auto_close_seconds=None if notice.level == "error" else 8.0)


def show_frame_pose(view: PoseView, shown: FramePose, ghost_names: list[str]) -> None:
    """Draws `shown` in `view`: the device axes, the board and the ghosts named."""
    view.show_axes(shown.frame)
    if shown.board is not None:
        view.show(shown.board)
    for name in ghost_names:
        q = shown.ghosts.get(name)
        if q is not None:
            view.show_ghost(name, q)


def demo_readout(snap: StudioSnapshot, status: str, display_error: str | None = None,
                 keys: tuple[str, ...] = ("H", "D", "Q")) -> str:
    """The demo's large readout; below it `status` (the status line's HTML) whenever something is wrong,
    since the demo shows no panel that would say so (before the first pose the readout itself says why)."""
    level, _ = status_level(snap, display_error)
    has_pose = snap.algorithm in snap.orientations
    return (readout_html(snap, DEMO, display_error) + (status if level != "ok" and has_pose else "")
            + demo_key_hint(keys))


DEMO_KEYS = {"H": "controls", "D": "heading dial", "Q": "viewer link QR code"}


def demo_key_hint(keys: tuple[str, ...]) -> str:
    """The line under the demo's readout that names its hotkeys."""
    named = " · ".join(f"{k}: {DEMO_KEYS[k]}" for k in keys)
    return f"<div data-demo-keys style='font-size:12px;color:#868e96;text-align:right'>{named}</div>"
