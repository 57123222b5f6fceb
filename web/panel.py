"""The control panel of one browser tab: the status line and readout above a tab group, one module per tab.

The tabs stand in one row (the panel's width, web.app, is chosen for that, hence no icons on them); the
app adds the Charts and Evaluate tabs (`Panel.tab`), so that those are not repeated under every tab.

Each tab (web.tabs.*) owns its controls, their callbacks and its part of the snapshot. The read-only
viewer's panel (the LAN viewer link) shows the same figures with no controls.
"""

from __future__ import annotations

from typing import Callable

from studio.pipeline import Pipeline, StudioSnapshot
from web.magcal_view import quality_html
from web.markup import esc
from web.readout import PANEL, readout_html
from web.tabs.accelgyro import AccelGyroTab
from web.tabs.device import DeviceTab, board_text, link_html
from web.tabs.fusion import FusionTab, angles_html
from web.tabs.magcal import MagCalTab
from web.tabs.record import RecordTab, recording_html
from web.tabs.replay import ReplayTab
from web.tabs.state import TabState
from web.tabs.view import ViewTab


class Panel:
    """One browser tab's control panel: the status line, the readout (in view whichever tab is open), the tabs."""

    def __init__(self, gui, pipeline: Pipeline, view: TabState, list_ports: Callable[[], list[str]],
                 readout: bool = True) -> None:
        self.status = gui.add_html("<b>Status:</b> starting…")
        # the demo's controls (H) have none: its large readout is the one readout on the page
        self.readout = gui.add_html("") if readout else None
        self._tab_group = tabs = gui.add_tab_group()
        with tabs.add_tab("Device"):
            self.device = DeviceTab(gui, pipeline, view, list_ports)
        with tabs.add_tab("Fusion"):
            self.fusion = FusionTab(gui, pipeline, view)
        with tabs.add_tab("Mag cal"):
            self.magcal = MagCalTab(gui, pipeline)
        with tabs.add_tab("Accel/gyro"):
            self.accelgyro = AccelGyroTab(gui, pipeline)
        with tabs.add_tab("Record"):
            self.record = RecordTab(gui, pipeline)
        with tabs.add_tab("Replay"):
            self.replay = ReplayTab(gui, pipeline)
        with tabs.add_tab("View"):
            self.view = ViewTab(gui, view)
        self.tabs = (self.device, self.fusion, self.magcal, self.accelgyro, self.record, self.replay, self.view)

    def tab(self, label: str):
        """One more tab after the panel's own, for the app's parts (Charts, Evaluate); enter it to fill it."""
        return self._tab_group.add_tab(label)

    def readout_html(self, snap: StudioSnapshot) -> str | None:
        """What this panel's readout shows of `snap` (None: it has none), for `update`."""
        return None if self.readout is None else readout_html(snap, PANEL)

    def update(self, snap: StudioSnapshot, status_html: str, readout: str | None = None) -> None:
        """Shows `snap`; `status_html` is the tab's status line (web.status), already escaped; `readout` is
        `readout_html(snap)` when the caller has it (one for every tab), else it is made here."""
        self.status.content = status_html
        if self.readout is not None:
            self.readout.content = readout if readout is not None else self.readout_html(snap)
        for tab in self.tabs:
            tab.update(snap)


class ViewerPanel:
    """The read-only panel of a viewer's tab (the LAN viewer link): status, angles, calibration, link; no controls."""

    def __init__(self, gui) -> None:
        self.status = gui.add_html("<b>Status:</b> starting…")
        self.readout = gui.add_html("")
        gui.add_html("<i>Read-only view: open the control link to change anything.</i>")
        self.device = gui.add_html("")
        self.angles = gui.add_html("")
        self.quality = gui.add_html("")
        self.link = gui.add_html("")
        self.recording = gui.add_html("")

    def update(self, snap: StudioSnapshot, status_html: str) -> None:
        self.show(status_html, self.contents(snap))

    @staticmethod
    def contents(snap: StudioSnapshot) -> tuple[str, ...]:
        """What the panel shows of `snap` below its status line (the same for every viewer), escaped HTML."""
        name = board_text(snap.board) if snap.board else ""
        angles, state = angles_html(snap)
        return (readout_html(snap, PANEL),
                f"<code>{esc(snap.device_url or '')}</code> · {esc(snap.dialect or '')} · {esc(name)} · "
                f"{snap.rate_hz:.1f} Hz",
                angles + (f"<br>{state}" if state else ""), quality_html(snap.calibration), link_html(snap.link),
                recording_html(snap))

    def show(self, status_html: str, contents: tuple[str, ...]) -> None:
        """Shows the status line and `contents` (from `contents`)."""
        self.status.content = status_html
        for handle, content in zip((self.readout, self.device, self.angles, self.quality, self.link, self.recording),
                                   contents, strict=True):
            handle.content = content
