"""The studio web app: a viser server on 127.0.0.1 that draws pipeline snapshots for every open tab.

Each control tab (browser client) gets its own view state: its own `/board` pose node (with its heading
offset and ghosts), panel and charts. Read-only viewers (the LAN viewer link) all watch one broadcast
scene (`server.scene`), whose `/board` a control tab's own shadows; each viewer has its own read-only
panel, and all of them one set of charts (web.viewer_charts). The magnetometer sphere is shared.
`StudioApp.serve()` runs the refresh loop in the calling thread: pose at ~60 Hz (computed once per frame
for every tab), charts at ~10 Hz, panel and sphere at ~4 Hz. It never calls the device: it reads
`pipeline.snapshot()` and posts commands.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable

import viser

from studio.pipeline import Pipeline, PoseSnapshot, StudioSnapshot
from studio.wording import reason
from web.access import VIEWER, AccessPolicy
from web.evaluate import LiveTiming
from web.gate import Gate
from web.magsphere import MagSphereView
from web.models import MeshPart
from web.multiboard import BoardsModel
from web.tab_view import FramePose, TabView, show_frame_pose
from web import viser_casts
from web.broadcast_wire import BroadcastWire
from web.viewer_charts import ViewerCharts
from web.wakes import Wakes, broadcast_buffer
from web.pose import PoseView, board_to_enu
from web.smooth import PoseSmoother
from web.refresh_clock import SAMPLE_WAIT_SHARE, RefreshClock

log = logging.getLogger(__name__)


MAX_BOARDS = 8
"""Boards shown at once, the first included: each costs a reader thread and about 9 MB."""


CONTROL_PANEL_WIDTH_PX = 600
"""Width of the control panel, CSS px: its nine tabs (the panel's seven, then Charts and Evaluate; no icons) in
one row, so that none moves to a second row under the pointer."""
DEMO_READOUT_WIDTH_PX = 1180
"""Width of the demo's readout along the foot of the page, CSS px: its four large cells (8 ch of 56 px
each) and their gaps in one row, inside a 1280 px wide window."""


VIEWER_CHART_EVERY = 2
"""The viewers' charts are redrawn on every second chart refresh (5 Hz at the default 10): they are drawn once for
all viewers (web.viewer_charts), but each redraw still sends every viewer ~80 kB. Where each viewer draws its own
(another viser than web.broadcast_wire knows), half of the viewers redraw on each: one tab's four charts cost
~0.55 ms of the studio's one interpreter per redraw, so fifty viewers at 10 Hz took ~27 % of a core and with it the
time the control tabs' poses needed. A control tab's charts stay at the full chart rate."""

VIEWER_POSE_EVERY = (1, 1, 0)
"""Which pose refreshes, in turn, also draw the broadcast scene's pose that every viewer watches (40 Hz at the
default 60): each costs a websocket frame to every tab, control tabs included (viser sends the broadcast scene to
all), ~0.1 ms of the studio's one interpreter each; sixty tabs at 60 Hz took ~35 % of a core. A viewer needs 30
a second; a control tab's own pose stays at the full pose rate. With no viewer open it is not drawn at all (a
viewer that opens is sent the last one, then the next)."""

SLOW_WORK_SHARE = 0.5
"""Share of each pose period the refresh loop spends on the queued charts and panels at most; the rest leaves the
interpreter to viser's loop, to send the poses just pushed (working up to the next pose, the loop got it only at
the interpreter's 5 ms switches, and control tabs' poses were merged before they left)."""


BUILD_ATTEMPTS = 3
"""Times a tab's view is built before the tab is told to reload."""
BUILD_RETRY_DELAY_S = 0.5
"""Wait before the second build of a tab, s; the third waits twice as long."""


class PortBusyError(RuntimeError):
    """The port asked for is taken (viser would silently move to the next one)."""


def probe_host(host: str) -> str:
    """Where this machine reaches a server bound to `host` (a wildcard means loopback)."""
    return {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(host, host)


def _default_ports() -> list[str]:
    from studio.transports import list_devices

    return [d.url for d in list_devices()]


class StudioApp:
    def __init__(self, pipeline: Pipeline, host: str = "127.0.0.1", port: int = 8080, demo: bool = False,
                 extra_pipelines: tuple[Pipeline, ...] = (),
                 pose_hz: float = 60.0, chart_hz: float = 10.0, panel_hz: float = 4.0,
                 list_ports: Callable[[], list[str]] = _default_ports, dial: bool = False,
                 model: list[MeshPart] | bytes | None = None) -> None:
        self.pipeline = pipeline
        self.dial = dial
        """The demo opens with its heading dial shown (D shows or hides it either way)."""
        self.model = model
        """The board model every tab draws (a customer's, from `studio run --model`); None: the bundled PCB."""
        self.viewer_link: str | None = None
        """The read-only viewer link on the LAN (set by `share_on`); the demo's QR code shows it."""
        self.boards = BoardsModel(pipeline)
        for extra in extra_pipelines:
            self.boards.add(extra)
        self.demo = demo
        self.list_ports = list_ports
        viser_casts.install()  # sixty tabs' assignments would spend a tenth of a core on typing (web.viser_casts)
        self.server = viser.ViserServer(host=host, port=port, label="Sensor Fusion Studio", verbose=False)
        actual = self.server.get_port()
        if port != 0 and actual != port:
            self.server.stop()
            raise PortBusyError(f"port {port} on {host} is already in use; choose another with --port")
        self.host, self.port = host, actual
        self.policy = AccessPolicy.for_host(host, actual)
        try:
            self.gate = Gate(self.server, self.policy, probe_host(host))
        except Exception:
            self.server.stop()
            raise
        self.wire = BroadcastWire(shadowed_nodes=frozenset({"/board"}))
        """The broadcast scene's frames, encoded once for every tab; control tabs are not sent the viewers' pose."""
        wired = self.wire.install(self.server)
        self.viewer_charts = ViewerCharts(self.server) if wired and not demo else None
        """The charts every viewer watches, drawn once for all (None: each viewer draws its own)."""
        self.wire.on_backlog = self._backlog_sent
        self._broadcast = broadcast_buffer(self.server)
        self.wakes = Wakes()
        """viser's loop woken once per pose refresh for every tab's pose (web.wakes)."""
        self.server.gui.configure_theme(control_width="large", show_share_button=False,
                                        dark_mode=demo)
        self.server.scene.set_up_direction("+z")
        self.server.scene.configure_default_lights(cast_shadow=False)
        self.sphere = MagSphereView(self.server)
        self.viewer_pose = PoseView(self.server.scene)
        """The broadcast scene's board, which every viewer watches (a control tab's own `/board` shadows it)."""
        if model is not None:
            self.viewer_pose.set_model(model)
        self.smoother = PoseSmoother()
        """The board's pose between samples, at the display rate (web.smooth), once for every tab."""
        self.live_timing = LiveTiming(pipeline)
        """The Evaluate tab's timing figures, computed once for every control tab."""
        if not demo:  # wide enough for the control panel's nine tabs in one row (24 em, "large", holds four)
            self.server.gui.main_panel.set_width(CONTROL_PANEL_WIDTH_PX)
        if demo:
            self.sphere.root.visible = False
            # along the foot of the page, below the board (the camera frames it above), all four cells in a row
            # right-aligned: viser's axes widget at the bottom left stays clear of it
            self.server.gui.main_panel.float(x=-16, y=-16, width=DEMO_READOUT_WIDTH_PX)
        self.periods_s = {"pose": 1.0 / pose_hz, "chart": 1.0 / chart_hz, "panel": 1.0 / panel_hz}
        self._stop = threading.Event()
        self._tabs: dict[int, TabView] = {}
        self._tabs_lock = threading.Lock()
        self._boards_lock = threading.Lock()
        """viser runs each press on a pool thread: two quick presses must not both pass the limit or add one port twice."""
        self._build_lock = threading.Lock()
        """viser builds each new tab on a pool thread: one at a time (_build_tab)."""
        self.refreshes = 0
        self.chart_refreshes = 0
        """Chart refreshes so far: which half of the viewers redraws its charts (VIEWER_CHART_EVERY)."""
        self.pose_refreshes = 0
        """Pose refreshes so far: which of them draw the viewers' pose (VIEWER_POSE_EVERY)."""
        self.build_failures = 0
        """Tab builds that failed so far (each was logged, told in its tab and tried again)."""
        self._queued: dict[int, tuple[TabView, set[str]]] = {}
        """Tabs whose charts or panel are due, in turn (client id -> tab, parts); the refresh loop's alone."""
        self._shared: tuple[StudioSnapshot | None, dict] = (None, {})
        """The snapshot the tabs draw now and what they share of it (shared_for)."""
        self._latest: tuple[StudioSnapshot, list[StudioSnapshot]] | None = None
        """The newest full snapshots (the primary board's, the further boards'), for the queued tabs."""
        self.display_error: str | None = None
        """Set when the refresh loop itself failed; every tab's status line says so in red."""
        self._logged_errors: set[str] = set()

        @self.server.on_client_connect
        def _(client: viser.ClientHandle) -> None:
            role = self.gate.role(client.client_id)
            if role is None:
                return  # refused by the gate (it closes the connection); never given a panel
            tab = self._build_tab(client, role)
            if tab is None:
                return  # gone meanwhile, or every attempt failed (the tab was told)
            with self._tabs_lock:
                self._tabs[client.client_id] = tab
            if not tab.read_only:  # its own /board hides the viewers': it is not sent their pose (web.broadcast_wire)
                self.wire.shadowing.add(client.client_id)
            pipeline.page_connected()  # a replay waiting for its page (studio replay) starts now

        @self.server.on_client_disconnect
        def _(client: viser.ClientHandle) -> None:
            with self._tabs_lock:
                self._tabs.pop(client.client_id, None)
            self.wire.shadowing.discard(client.client_id)
            if self.viewer_charts is not None:
                self.viewer_charts.shown_to.discard(client.client_id)

    def _backlog_sent(self, client_id: int) -> None:
        """On viser's loop: a tab has been sent the broadcast scene and GUI; a viewer is shown the viewers' charts."""
        if self.viewer_charts is not None and self.gate.role(client_id) == VIEWER:
            self.viewer_charts.show_to(client_id)

    def _build_tab(self, client: viser.ClientHandle, role: str) -> TabView | None:
        """The tab's view, built on the thread viser runs sync connect callbacks on (its pushes are made safe by
        web.gate.LoopSafeEvent). A failed build is logged and said in the tab, its half-built panel and
        scene are cleared and it is built again, up to BUILD_ATTEMPTS times."""
        for attempt in range(1, BUILD_ATTEMPTS + 1):
            try:
                # Built as one message batch: on a loaded machine building takes seconds, and a button the
                # page shows before its callback is attached would swallow the press without a word.
                # One build at a time: sixty tabs opening at once otherwise all missed viser's icon cache
                # together (each miss reads its 5,000-entry zip again: 143 reads, seconds of the interpreter)
                # and every panel came late rather than each in turn.
                with self._build_lock, client.atomic():
                    return TabView(client, self.pipeline, self, read_only=role == VIEWER)
            except Exception as exc:
                if client.client_id not in self.server.get_clients():
                    return None  # closed while it was built: nothing to tell
                self.build_failures += 1
                last = attempt == BUILD_ATTEMPTS
                why = reason(exc, expected=())
                log.warning("the panel of tab %d failed to build (attempt %d of %d): %s", client.client_id,
                            attempt, BUILD_ATTEMPTS, why, exc_info=True)
                try:
                    client.gui.reset()
                    client.scene.reset()
                    client.add_notification(
                        "This tab's panel did not build", f"{why}. " + (
                            "Reload the page to try again." if last else "Building it again…"),
                        color="red" if last else "yellow", auto_close_seconds=None if last else 8.0)
                except Exception:  # the tab is going away or broken: the log above has said it
                    log.debug("could not clear tab %d after a failed build", client.client_id, exc_info=True)
                if last or self._stop.wait(BUILD_RETRY_DELAY_S * attempt):
                    return None
        return None

    @property
    def url(self) -> str:
        """The URL to open: on a LAN it carries the control token."""
        return self.policy.url(self.host)

    def lan_urls(self, address: str) -> tuple[str, str]:
        """The control and the read-only viewer URLs at `address` (this machine's LAN address)."""
        return self.policy.url(address), self.policy.url(address, VIEWER)

    def share_on(self, address: str) -> tuple[str, str]:
        """The control and viewer URLs at `address`; tabs opened from now on show the viewer's as a QR code."""
        control, viewer = self.lan_urls(address)
        self.viewer_link = viewer
        return control, viewer

    @property
    def tabs(self) -> list[TabView]:
        with self._tabs_lock:
            return list(self._tabs.values())

    def add_board(self, url: str) -> Pipeline:
        """Connects one more board (its own pipeline), shown beside the primary one.

        ValueError when MAX_BOARDS are shown already or `url` is one of them.
        """
        with self._boards_lock:
            pipelines = [self.pipeline, *self.boards.extra]
            if len(pipelines) >= MAX_BOARDS:
                raise ValueError(f"{MAX_BOARDS} boards are shown already; that is the limit")
            if url in {p.snapshot().device_url for p in pipelines}:
                raise ValueError(f"{url} is shown already")
            pipe = Pipeline(self.pipeline.params, algorithm=self.pipeline.snapshot().algorithm,
                            frame=self.pipeline.snapshot().frame, opener=self.pipeline.opener)
            pipe.start(url)
            self.boards.add(pipe)
            return pipe

    def refresh(self, parts: set[str], deadline_s: float | None = None) -> None:
        """Refreshes `parts` of every tab: the pose of all of them at once, then their charts and panels in
        turn until `deadline_s` (time.monotonic(); None: all now). The rest wait for the next call, so that
        sixty tabs' panels never hold back the pose of any (the pose is computed once per frame for all)."""
        # Most refreshes are pose-only (60 Hz against the panel's 4): those copy no chart windows, so
        # eight boards leave the reader threads their share of the interpreter.
        full = bool(parts - {"pose"})
        snap = self.pipeline.snapshot() if full else self.pipeline.pose_snapshot()
        extra = [p.snapshot() if full else p.pose_snapshot() for p in self.boards.extra]
        if "panel" in parts and not self.demo:
            self.sphere.update(snap)
        if "pose" in parts and extra:
            self.boards.update(snap, extra)
        connected = set(self.server.get_clients())
        tabs = [tab for tab in self.tabs if tab.client.client_id in connected]  # the others closed since
        if "pose" in parts:
            shown = self.frame_pose(snap, tabs)
            # the control tabs' own poses first: viser's loop sends in the order it was woken, and on a
            # busy loop the last to be sent are the ones a newer pose replaces before they leave
            viewers = self.viewers_pose_due() and any(tab.read_only for tab in tabs)  # none: nobody watches it
            held = [tab.buffer for tab in tabs if not tab.read_only] + ([self._broadcast] if viewers else [])
            # every pose set before viser's loop is woken, once, to send them all (web.wakes): now, rather
            # than at viser's next 1/60 s window, and not one tab at a time
            with self.wakes.held(held):
                for tab in tabs:
                    self._guarded(tab, lambda tab=tab: self._refresh_tab_pose(tab, snap, extra, shown))
                if viewers:
                    show_frame_pose(self.viewer_pose, shown, [])
            self.pose_refreshes += 1
        slow = parts - {"pose"}
        if slow:
            self._latest = (snap, extra)
            self.chart_refreshes += "chart" in slow
            if self.viewer_charts is not None and any(tab.read_only for tab in tabs):  # none: nobody watches them
                self._refresh_viewer_charts(snap, slow)
            for tab in tabs:  # a tab still waiting keeps its turn, with both parts
                due = self.parts_due(tab, slow)
                if due:
                    _, waiting = self._queued.get(tab.client.client_id, (tab, set()))
                    self._queued[tab.client.client_id] = (tab, waiting | due)
        self.work_through(deadline_s)
        self.refreshes += 1

    def _refresh_viewer_charts(self, snap: StudioSnapshot, slow: set[str]) -> None:
        """The viewers' charts, once for all of them: on every VIEWER_CHART_EVERY-th chart refresh, the link chart
        at the panel rate."""
        try:
            with self.wakes.held([self._broadcast]):
                if "chart" in slow and self.chart_refreshes % VIEWER_CHART_EVERY == 0:
                    self.viewer_charts.update_charts(snap, self.shared_for(snap))
                if "panel" in slow:
                    self.viewer_charts.update_rate(snap)
        except Exception as exc:  # the charts stand still; the poses and panels go on
            self._log_once(f"the viewers' charts failed: {reason(exc, expected=())}")

    def viewers_pose_due(self) -> bool:
        """Whether this pose refresh draws the broadcast scene's pose too (VIEWER_POSE_EVERY)."""
        return bool(VIEWER_POSE_EVERY[self.pose_refreshes % len(VIEWER_POSE_EVERY)])

    def parts_due(self, tab: TabView, slow: set[str]) -> set[str]:
        """Which of this refresh's `slow` parts `tab` redraws: all, but a viewer's charts on every
        VIEWER_CHART_EVERY-th chart refresh only (its turn set by its client id, so that the viewers take turns)."""
        if "chart" in slow and tab.read_only and tab.angles is not None \
                and (self.chart_refreshes + tab.client.client_id) % VIEWER_CHART_EVERY:
            return slow - {"chart"}
        return slow

    def _refresh_tab_pose(self, tab: TabView, snap, extra: list, shown: FramePose) -> None:
        if extra:
            tab.refresh_boards(extra, snap, {"pose"})
        tab.refresh_pose(snap, shown)

    def work_through(self, deadline_s: float | None = None) -> None:
        """The queued tabs' charts and panels from the newest full snapshot, oldest first, until `deadline_s`
        (at least one tab per call, so that every tab gets its turn)."""
        if not self._queued:
            return
        snap, extra = self._latest
        connected = set(self.server.get_clients())
        with self.wakes.together():  # one wake of viser's loop for all the tabs of this call (web.wakes)
            while self._queued:
                client_id = next(iter(self._queued))
                tab, parts = self._queued.pop(client_id)
                if client_id in connected:
                    self._guarded(tab, lambda: self._refresh_tab_slow(tab, snap, extra, parts))
                if deadline_s is not None and time.monotonic() >= deadline_s:
                    break

    def _refresh_tab_slow(self, tab: TabView, snap: StudioSnapshot, extra: list, parts: set[str]) -> None:
        # one message window for all of it, woken with the other tabs of this call (web.wakes): each message
        # pushed outside a batch wakes viser's loop (a write to its self-pipe, which hands the interpreter over)
        # and may leave in a window of its own. The wake flushes too: charts and panel right behind the pose, not
        # at viser's next send window (the page's worker paces batches to the server's send rhythm, and a
        # stray late batch held the next pose back: sample-to-pixel p95 53.6 -> 48.9 ms, medians of 4 runs each)
        with self.wakes.held([tab.buffer]):
            if extra:
                tab.refresh_boards(extra, snap, parts)
            if "chart" in parts:
                tab.refresh_charts(snap)
            if "panel" in parts:
                tab.refresh_panel(snap)
                tab.refresh_error = None

    def _guarded(self, tab: TabView, refresh: Callable[[], None]) -> None:
        """Runs one tab's refresh; its failure is said in its status line and must not stop the others."""
        try:
            refresh()
        except Exception as exc:
            if tab.client.client_id not in set(self.server.get_clients()):
                return  # it closed mid-update: nothing to report
            tab.refresh_error = f"the display of this tab failed: {reason(exc, expected=())}"
            self._log_once(tab.refresh_error)

    def frame_pose(self, snap: StudioSnapshot | PoseSnapshot, tabs: list[TabView]) -> FramePose:
        """This frame's poses, once for every tab: the board's between samples, and the ghosts some tab shows."""
        o = snap.orientations.get(snap.algorithm)
        board = None if o is None else self.smoother.pose(board_to_enu(o), snap.samples_total, o.t_s,
                                                          snap.sample_host_t_s, time.monotonic())
        names = {name for tab in tabs for name in tab.ghost_names}
        return FramePose(snap.frame, board, {name: board_to_enu(snap.orientations[name]) for name in names
                                             if name in snap.orientations})

    def shared_for(self, snap: StudioSnapshot) -> dict:
        """What the tabs drawing `snap` can share (chart arrays, panel texts): computed by the first, lent to the
        rest. One dict per snapshot; the refresh loop's alone."""
        if self._shared[0] is not snap:
            self._shared = (snap, {})
        return self._shared[1]

    def _log_once(self, message: str) -> None:
        """Logs a refresh failure with its traceback the first time it happens (it may repeat at 60 Hz)."""
        if message not in self._logged_errors:
            self._logged_errors.add(message)
            log.warning("%s", message, exc_info=True)

    def serve(self, duration_s: float | None = None, stop: threading.Event | None = None) -> None:
        """Refreshes until `stop()` or the `stop` event (or for `duration_s`)."""
        start = time.monotonic()
        clock = RefreshClock(self.periods_s, start)
        slow_until = start
        """Charts and panels are worked through until then (SLOW_WORK_SHARE of the pose period after a pose)."""
        try:
            while not self._stop.is_set() and not (stop is not None and stop.is_set()):
                now = time.monotonic()
                if duration_s is not None and now - start >= duration_s:
                    break
                parts = clock.take_due(now)
                if "pose" in parts:  # drawn as the next sample is fused, if one comes soon (web.refresh_clock)
                    self.pipeline.wait_for_next_sample(SAMPLE_WAIT_SHARE * self.periods_s["pose"])
                    slow_until = min(clock.due_s["pose"], time.monotonic() + SLOW_WORK_SHARE * self.periods_s["pose"])
                if parts:
                    self.refresh(parts, deadline_s=slow_until)
                elif now < slow_until:
                    self.work_through(deadline_s=slow_until)
                (stop or self._stop).wait(max(0.0, clock.next_s() - time.monotonic()))
        except Exception as exc:
            # The page must not keep saying "streaming" over a pose nobody updates any more.
            self.display_error = f"the studio's display loop stopped: {reason(exc, expected=())}; restart the studio"
            log.exception("the refresh loop failed")
            self._tell_every_tab()
            # Stay up, so the red line stays on screen until the user stops the studio; then report it.
            (stop or self._stop).wait()
            raise

    def _tell_every_tab(self) -> None:
        snap = self.pipeline.snapshot()
        for tab in self.tabs:
            try:
                tab.refresh_panel(snap)
                tab.client.flush()
            except Exception:
                pass  # the loop is already failing; this is a last word, not a second error

    def stop(self) -> None:
        self._stop.set()

    @property
    def pipelines(self) -> list[Pipeline]:
        return [self.pipeline, *self.boards.extra]

    def close(self, timeout_s: float = 2.5) -> bool:
        """Stops every board's pipeline and the server against one deadline; True if everything stopped.

        Every pipeline is asked first, then the server stops while they wind down, then each is joined
        until the deadline: the wait is the slowest one's, not the sum.
        """
        deadline = time.monotonic() + timeout_s
        self._stop.set()
        for pipe in self.pipelines:
            pipe.request_stop()
        # viser's stop waits on each websocket's close; one whose page stopped reading never closes
        self.gate.close_connections(min(0.5, timeout_s / 4))
        self.server.stop()
        return all([pipe.join(deadline) for pipe in self.pipelines])
