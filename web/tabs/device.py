"""The Device tab: pick a port, connect or add it as another board, and see what answered and how the link is."""

from __future__ import annotations

from typing import Callable

import viser

from studio.pipeline import Command, Pipeline, StudioSnapshot
from web.markup import esc
from web.tabs.state import TabState


class DeviceTab:
    """Port choice, connect/disconnect, the identified device and its link statistics."""

    def __init__(self, gui, pipeline: Pipeline, view: TabState, list_ports: Callable[[], list[str]]) -> None:
        self.ports = gui.add_dropdown("Port", options=tuple(list_ports()) or ("sim://",))
        refresh = gui.add_button("Refresh ports", icon=viser.Icon.REFRESH)
        connect = gui.add_button("Connect", icon=viser.Icon.PLUG, color="teal")
        disconnect = gui.add_button("Disconnect", icon=viser.Icon.PLUG_OFF)
        add_board = gui.add_button("Add as another board", icon=viser.Icon.PLUS,
                                   hint="connect this port too, shown beside the first board for comparison")
        self.device = gui.add_text("Device", initial_value="", disabled=True)
        self.dialect = gui.add_text("Dialect", initial_value="", disabled=True)
        self.board = gui.add_text("Board", initial_value="", disabled=True)
        self.rate = gui.add_number("Rate [Hz]", initial_value=0.0, disabled=True, step=0.1)
        self.link = gui.add_html("")

        @refresh.on_click
        def _(_e) -> None:
            self.ports.options = tuple(list_ports()) or ("sim://",)

        self._connected_to: str | None = None
        """The source the studio reads (from the last snapshot shown), None when it reads none."""

        @connect.on_click
        def _(event) -> None:
            url = self.listed_port()
            if not url:
                return
            if self._connected_to is None:
                pipeline.post(Command("connect", {"url": url}))
            else:  # connecting again ends this session: its fit, chart and pose start over
                self._confirm_connect(event.client, pipeline, url)

        disconnect.on_click(lambda _e: pipeline.post(Command("disconnect")))

        @add_board.on_click
        def _(_e) -> None:
            if self.listed_port():
                view.add_board(self.listed_port())

    def _confirm_connect(self, client, pipeline: Pipeline, url: str) -> None:
        with client.gui.add_modal("Restart the session?") as modal:
            client.gui.add_html(f"<div style='font-size:13px'>The studio is reading <code>{esc(self._connected_to)}"
                                f"</code>. Connecting to <code>{esc(url)}</code> starts the session again: the "
                                "live calibration fit, the charts and the pose begin from nothing.</div>")
            go = client.gui.add_button("Connect and restart", color="red")
            cancel = client.gui.add_button("Keep this session")

            @go.on_click
            def _(_e) -> None:
                pipeline.post(Command("connect", {"url": url}))
                modal.close()

            cancel.on_click(lambda _e: modal.close())

    def listed_port(self) -> str | None:
        """The chosen port, if the studio listed it: the page may pick nothing else."""
        url = self.ports.value
        return url if url in self.ports.options else None

    def update(self, snap: StudioSnapshot) -> None:
        self.device.value = snap.device_url or ""
        self._connected_to = snap.device_url or None
        self.dialect.value = snap.dialect or ""
        if snap.board is not None:
            self.board.value = board_text(snap.board)
        self.rate.value = round(snap.rate_hz, 1)
        self.link.content = link_html(snap.link)


def board_text(board) -> str:
    """The board's identity in one line: name, firmware, frame (the parts it told)."""
    return " ".join(x for x in (board.name, board.firmware, board.frame or "") if x)


def link_html(link) -> str:
    """Link statistics (numbers only)."""
    return (f"{link.get('bytes_per_s', 0) / 1e3:.1f} kB/s · {link.get('messages_per_s', 0):.0f} msg/s · "
            f"errors {int(link.get('errors', 0))} · reconnects {int(link.get('reconnects', 0))} · "
            f"period jitter {link.get('period_std_ms', 0):.2f} ms (max {link.get('period_max_ms', 0):.1f})"
            + (f" · seq gaps {int(link['seq_gaps'])}" if "seq_gaps" in link else "")
            + (f" · not fused {int(link['not_fused'])} (this computer fell behind)" if link.get("not_fused") else ""))
