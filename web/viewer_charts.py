"""The read-only viewers' charts: one set in the broadcast GUI for all of them, shown in viewers' tabs only.

Every viewer shows the same charts (no viewer can change them). Each viewer's own copy cost the studio its
casts and its ~80 kB serialisation per redraw: fifty viewers' charts took about a fifth of the interpreter
that their poses needed (benchmarks/web.py --no-render, issue 29). Drawn once in viser's broadcast GUI,
they are computed once and, with web.broadcast_wire, serialised once for every tab.

The broadcast folder is created hidden, so a control tab (whose charts are a tab of its own panel) never
shows it. A viewer is sent `visible` for it in its own buffer once the broadcast backlog that creates the
folder has reached it (`BroadcastWire.on_backlog`): sent earlier, viser's page would drop the update of a
folder it does not know yet. This puts one message in a tab's viser buffer from viser's own loop
(`_websock_server._client_state_from_id`, as web.gate does).
"""

from __future__ import annotations

import viser
from viser import _messages as viser_messages

from studio.pipeline import StudioSnapshot
from web.charts import AnglesChart, RateChart, SensorChart

VIEWER_CHARTS_ORDER = 10_000.0
"""Where the viewers' Charts folder stands in the main panel: after everything a viewer's own panel adds."""


class ViewerCharts:
    """The charts every viewer watches: angles, the three sensors and the link rate, in one hidden broadcast folder."""

    def __init__(self, server: viser.ViserServer) -> None:
        self._server = server
        gui = server.gui
        self.folder = gui.add_folder("Charts", order=VIEWER_CHARTS_ORDER, expand_by_default=True, visible=False)
        with self.folder:
            self.angles = AnglesChart(gui)
            self.sensors = [SensorChart(gui, s) for s in ("accel", "gyro", "mag")]
            self.rate_chart = RateChart(gui)
        self.shown_to: set[int] = set()
        """Tabs (client ids) that were sent the folder's `visible` so far."""

    def show_to(self, client_id: int) -> None:
        """Shows the folder in one tab; on viser's loop, after its broadcast backlog was sent (see the module)."""
        state = self._server._websock_server._client_state_from_id.get(client_id)
        if state is None:
            return  # it closed meanwhile
        state.message_buffer.push(viser_messages.GuiUpdateMessage(self.folder._impl.uuid, {"visible": True}))
        state.message_buffer.flush()
        self.shown_to.add(client_id)

    def update_charts(self, snap: StudioSnapshot, shared: dict) -> None:
        """The four charts from `snap` (`shared`: the arrays the control tabs' charts computed from it)."""
        self.angles.update(snap.chart, snap.angle_history, (), snap.algorithm, shared)
        for chart in self.sensors:
            chart.update(snap.chart, shared=shared)

    def update_rate(self, snap: StudioSnapshot) -> None:
        """The link chart (at the panel rate, as each tab's)."""
        self.rate_chart.update(snap.host_t_s, snap.rate_hz, snap.errors_total)
