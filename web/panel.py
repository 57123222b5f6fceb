"""The control panel of one browser tab: device, fusion, calibrations, recording and view settings.

Callbacks only post commands to the pipeline (device state is shared by every tab) or change this
tab's own view state (heading offset, ghosts, raw/calibrated charts, the board model).
"""

from __future__ import annotations

import html
import math
from typing import Callable

import viser

from studio import fusion
from studio.calibration import formats
from studio.calibration.session import CalibrationView
from studio.pipeline import BOARD_FUSION, Command, Pipeline, StudioSnapshot
from studio.session_list import RecordingEntry, list_recordings
from studio.wording import size_text
from studio.fusion.frames import device_vec
from web.compare import BOARD_AXES_TEXT, comparison_html, frame_axes_text, frame_notes_html
from web.magcal_view import cue_html, history_html, quality_html, warning_html
from web.magsphere import legend_html
from web.readout import PANEL, readout_html

EXPORT_FILES = {"fusion": "mag_calibration_fusion.h", "adafruit": "mag_calibration_adafruit.h",
                "ardupilot": "mag_calibration.param", "json": "mag_calibration.json"}
"""The file name the page downloads for each of `studio magcal --export`'s formats."""

REPLAY_SPEEDS = ("0.25", "0.5", "1", "2", "5", "10", "max")
NO_MARKERS = "(no markers)"
NO_RECORDINGS = "(no recordings)"

class Panel:
    """GUI handles and their callbacks for one tab."""

    def __init__(self, gui, pipeline: Pipeline, view: "TabState", list_ports: Callable[[], list[str]]) -> None:
        self.pipeline = pipeline
        self.view = view
        self._list_ports = list_ports
        self.status = gui.add_html("<b>Status:</b> starting…")
        self.readout = gui.add_html("")  # above the tabs: the pose is in view whichever tab is open
        tabs = gui.add_tab_group()
        with tabs.add_tab("Device", icon=viser.Icon.CPU):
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
        with tabs.add_tab("Fusion", icon=viser.Icon.COMPASS):
            snap = pipeline.snapshot()
            self.algorithm = gui.add_dropdown("Algorithm", options=tuple(fusion.ALGORITHMS) + (BOARD_FUSION,),
                                              initial_value=snap.algorithm,
                                              hint=f"'{BOARD_FUSION}' is the board's own on-board fusion, when it sends one")
            self.frame = gui.add_dropdown("Frame", options=fusion.FRAMES, initial_value=snap.frame)
            self.angles = gui.add_html("")
            self.comparison = gui.add_html("")
            with gui.add_folder("Compare with", expand_by_default=False):
                self.compare = {name: gui.add_checkbox(name, initial_value=False)
                                for name in (*fusion.ALGORITHMS, BOARD_FUSION) if name != "altitude"}
            align = gui.add_button("Align with display", icon=viser.Icon.ARROW_UP)
            unalign = gui.add_button("Reset alignment")
            self.extras = gui.add_html("")
            self.frame_notes = gui.add_html("")
        with tabs.add_tab("Mag cal", icon=viser.Icon.MAGNET):
            self.mag_cue = gui.add_html("")
            self.mag_warning = gui.add_html("")
            self.recalibrate = gui.add_button("Recalibrate", icon=viser.Icon.REFRESH, color="red", visible=False,
                                              hint="forget this calibration and start a new one")
            self.use_anyway = gui.add_button("Use it anyway", visible=False,
                                             hint="keep applying it: you know why the field differs")
            start = gui.add_button("Start / restart", icon=viser.Icon.PLAYER_PLAY, color="teal")
            reset = gui.add_button("Reset (raw data)", icon=viser.Icon.TRASH)
            self.coverage = gui.add_progress_bar(0.0, animated=False, color="teal")
            self.quality = gui.add_html("")
            gui.add_html(legend_html())
            self.accept = gui.add_button("Accept", icon=viser.Icon.CHECK, color="gray",
                                         hint="keep this calibration in use and stop refitting")
            save = gui.add_button("Save for this board", icon=viser.Icon.DEVICE_FLOPPY,
                                  hint="store it; it is loaded again whenever this board connects")
            send = gui.add_button("Send to board", icon=viser.Icon.UPLOAD)
            self.send_status = gui.add_html("")
            self.board_key = gui.add_html("")
            with gui.add_folder("Expected field", expand_by_default=False):
                self.expected_ut = gui.add_number("Field [µT]", initial_value=0.0, min=0.0, max=80.0, step=0.1,
                                                  hint="the local field strength, if known (0: unknown)")
                self.location = gui.add_text("or lat, lon [°]", initial_value="",
                                             hint="e.g. 52.5, 13.4: the World Magnetic Model gives the field there")
                set_expected = gui.add_button("Set expected field")
                self.expected_text = gui.add_html("")
            with gui.add_folder("History", expand_by_default=False):
                self.history = gui.add_html("")
            with gui.add_folder("Export for your firmware", expand_by_default=False):
                self.export_format = gui.add_dropdown("Format", options=tuple(EXPORT_FILES), initial_value="fusion")
                download = gui.add_button("Download", icon=viser.Icon.DOWNLOAD)
        with tabs.add_tab("Accel/gyro", icon=viser.Icon.CUBE):
            accel_start = gui.add_button("Start 12-position capture", icon=viser.Icon.PLAYER_PLAY)
            accel_skip = gui.add_button("Skip this pose")
            accel_accept = gui.add_button("Accept accelerometer fit", icon=viser.Icon.CHECK)
            board_capture = gui.add_button("NXP board: capture this pose on the board (PAnn)",
                                           hint="the board averages 2 s itself and reports its result (type 8)")
            self.accel_progress = gui.add_progress_bar(0.0)
            self.accel_text = gui.add_html("")
            gyro_start = gui.add_button("Measure gyro offset (keep still)", icon=viser.Icon.PLAYER_PLAY)
            gyro_accept = gui.add_button("Accept gyro offset", icon=viser.Icon.CHECK)
            self.gyro_text = gui.add_html("")
        with tabs.add_tab("Record", icon=viser.Icon.PLAYER_RECORD):
            self.record_name = gui.add_text("File name", initial_value="")
            self.record_note = gui.add_text("Notes", initial_value="")
            record_start = gui.add_button("Start recording", icon=viser.Icon.PLAYER_RECORD, color="red")
            record_stop = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP)
            self.marker = gui.add_text("Marker", initial_value="")
            add_marker = gui.add_button("Add marker")
            self.record_status = gui.add_html("")
        with tabs.add_tab("Replay", icon=viser.Icon.PLAYER_PLAY):
            self.replay_info = gui.add_html("not replaying a recording (see <code>studio replay FILE</code>)")
            self.replay_toggle = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE, disabled=True)
            self.replay_speed = gui.add_dropdown("Speed", options=REPLAY_SPEEDS, initial_value="1", disabled=True)
            self.replay_position = gui.add_slider("Position", min=0.0, max=1.0, step=0.001, initial_value=0.0,
                                                  disabled=True)
            self.replay_markers = gui.add_html("")
            self.replay_marker_pick = gui.add_dropdown("Jump to", options=(NO_MARKERS,), disabled=True)
            self.replay_go = gui.add_button("Go to marker", icon=viser.Icon.FLAG, disabled=True)
            self.session_pick = gui.add_dropdown("Recording", options=(NO_RECORDINGS,),
                                                 hint="the recordings in the studio's recordings folder")
            session_open = gui.add_button("Open recording", icon=viser.Icon.FOLDER_OPEN)
            session_refresh = gui.add_button("Refresh list", icon=viser.Icon.REFRESH)
        with tabs.add_tab("View", icon=viser.Icon.EYE):
            self.raw_charts = gui.add_checkbox("Raw sensor charts", initial_value=False)
            self.show_sphere = gui.add_checkbox("Magnetometer sphere", initial_value=True)
            upload = gui.add_upload_button("Load board model (.glb .obj .stl)", icon=viser.Icon.UPLOAD)
            default_model = gui.add_button("Default board model")

        post = pipeline.post

        @refresh.on_click
        def _(_e) -> None:
            self.ports.options = tuple(self._list_ports()) or ("sim://",)

        def listed_port() -> str | None:
            # The page may only pick a port the studio listed itself; anything else is refused.
            url = self.ports.value
            return url if url in self.ports.options else None

        @connect.on_click
        def _(_e) -> None:
            if listed_port():
                post(Command("connect", {"url": listed_port()}))

        @disconnect.on_click
        def _(_e) -> None:
            post(Command("disconnect"))

        @add_board.on_click
        def _(_e) -> None:
            if listed_port():
                self.view.add_board(listed_port())

        @self.algorithm.on_update
        def _(_e) -> None:
            if self.algorithm.value != self.view.algorithm_seen:
                post(Command("select_algorithm", {"name": self.algorithm.value}))

        @self.frame.on_update
        def _(_e) -> None:
            if self.frame.value != self.view.frame_seen:
                post(Command("select_frame", {"frame": self.frame.value}))

        for name, box in self.compare.items():
            box.on_update(lambda _e: self.view.set_ghosts([n for n, b in self.compare.items() if b.value]))

        align.on_click(lambda _e: self.view.align())
        unalign.on_click(lambda _e: self.view.unalign())
        start.on_click(lambda _e: post(Command("mag_start")))
        reset.on_click(lambda _e: post(Command("mag_reset")))
        @self.accept.on_click
        def _(event) -> None:
            # Accepting before "ready" keeps a calibration the figures do not vouch for: ask first.
            mag = pipeline.snapshot().calibration.magnetic
            if self._ready or mag is None or not mag.is_calibrated:
                post(Command("mag_accept"))  # nothing fitted yet: the refusal says so, no question needed
            else:
                self._confirm_accept(event.client)

        @set_expected.on_click
        def _(_e) -> None:
            post(Command("mag_expected", expected_field_args(self.location.value, self.expected_ut.value)))

        self.recalibrate.on_click(lambda _e: post(Command("mag_start")))
        self.use_anyway.on_click(lambda _e: post(Command("mag_use_anyway")))
        save.on_click(lambda _e: post(Command("mag_save")))

        @download.on_click
        def _(event) -> None:
            cal = pipeline.snapshot().calibration.magnetic
            name = self.export_format.value
            if cal is None or not cal.is_calibrated or name not in EXPORT_FILES:
                event.client.add_notification("Nothing to export", "There is no calibration in use yet.",
                                              color="red", auto_close_seconds=6.0)
                return
            event.client.send_file_download(EXPORT_FILES[name], formats.export_text(cal, name).encode("utf-8"),
                                            save_immediately=True)
        send.on_click(lambda _e: post(Command("mag_send")))
        accel_start.on_click(lambda _e: post(Command("accel_start")))
        accel_skip.on_click(lambda _e: post(Command("accel_skip")))
        accel_accept.on_click(lambda _e: post(Command("accel_accept")))
        board_capture.on_click(lambda _e: post(Command("accel_board_capture")))
        gyro_start.on_click(lambda _e: post(Command("gyro_start")))
        gyro_accept.on_click(lambda _e: post(Command("gyro_accept")))
        record_start.on_click(lambda _e: post(Command("record_start", {"name": self.record_name.value,
                                                                        "note": self.record_note.value})))
        record_stop.on_click(lambda _e: post(Command("record_stop")))

        @add_marker.on_click
        def _(_e) -> None:
            post(Command("record_mark", {"text": self.marker.value}))
            self.marker.value = ""  # ready for the next one; the Record tab confirms this one

        self._replay_shown_position = 0.0
        self._replay_paused = False
        self._replay_markers_shown: tuple | None = None
        self._marker_times: dict[str, float] = {}
        """Each marker dropdown label → its time, s."""
        self._session_names: dict[str, str] = {}
        """Each recording dropdown label → its file name (the pipeline checks the name again)."""
        self._refresh_sessions()
        self._ready = False
        self._ready_reasons: tuple[str, ...] = ()
        self._gui = gui

        @self.replay_toggle.on_click
        def _(_e) -> None:
            post(Command("replay_play" if self._replay_paused else "replay_pause"))

        @self.replay_speed.on_update
        def _(_e) -> None:
            if self.replay_speed.value in REPLAY_SPEEDS:
                post(Command("replay_speed", {"speed": self.replay_speed.value}))

        @self.replay_position.on_update
        def _(_e) -> None:
            # Our own refreshes also land here: only a move by the user (away from what we showed) seeks.
            if abs(self.replay_position.value - self._replay_shown_position) > 0.002:
                post(Command("replay_seek", {"fraction": float(self.replay_position.value)}))

        @self.replay_go.on_click
        def _(_e) -> None:
            at_s = self._marker_times.get(self.replay_marker_pick.value)
            if at_s is not None:
                post(Command("replay_seek", {"at_s": at_s}))

        @session_open.on_click
        def _(_e) -> None:
            name = self._session_names.get(self.session_pick.value)
            if name is not None:  # only a name the studio listed itself
                post(Command("replay_open", {"name": name}))

        session_refresh.on_click(lambda _e: self._refresh_sessions())

        self.raw_charts.on_update(lambda _e: self.view.set_raw_charts(self.raw_charts.value))
        self.show_sphere.on_update(lambda _e: self.view.set_sphere_visible(self.show_sphere.value))
        default_model.on_click(lambda _e: self.view.load_model(None, None))

        @upload.on_upload
        def _(event) -> None:
            f = upload.value
            self.view.load_model(f.name, f.content, event.client)

    def update(self, snap: StudioSnapshot, status_html: str) -> None:
        """Shows `snap`; `status_html` is the tab's status line (web.status), already escaped."""
        self.status.content = status_html
        self.readout.content = readout_html(snap, PANEL)
        self.device.value = snap.device_url or ""
        self.dialect.value = snap.dialect or ""
        if snap.board is not None:
            b = snap.board
            self.board.value = " ".join(x for x in (b.name, b.firmware, b.frame or "") if x)
        self.rate.value = round(snap.rate_hz, 1)
        link = snap.link
        self.link.content = link_html(link)
        # Show the pipeline's choice only when it changed (another tab, a command): a refresh that lands
        # between the user's pick and its callback must not put the old value back and lose the pick.
        if snap.algorithm != self.view.algorithm_seen:
            self.view.algorithm_seen = snap.algorithm
            self.algorithm.value = snap.algorithm
        if snap.frame != self.view.frame_seen:
            self.view.frame_seen = snap.frame
            self.frame.value = snap.frame
        self.angles.content, self.extras.content = angles_html(snap)
        self.comparison.content = comparison_html(snap.orientations, snap.algorithm,
                                                  [n for n, box in self.compare.items() if box.value])
        self.frame_notes.content = frame_notes_html(snap.frame)
        cal = snap.calibration
        self.coverage.value = float(cal.progress.coverage_pct)
        self.quality.content = quality_html(cal)
        self._update_magcal(snap)
        self.send_status.content = f"Send: {_esc(cal.send.message)}" if cal.send.state != "idle" else ""
        # the studio's Kalman estimate (the reference algorithms have offsets of their own, not shown here)
        kalman = next((o for name, o in snap.orientations.items()
                       if name in ("kalman9", "kalman6") and "gyro_offset_dps" in o.extras), None)
        # its offset is in the frame's axes: shown in board axes, beside the calibration's
        self._update_accel(cal, None if kalman is None else device_vec(kalman.frame, kalman.extras["gyro_offset_dps"]))
        self.record_status.content = recording_html(snap)
        self._update_replay(snap)

    def _update_magcal(self, snap: StudioSnapshot) -> None:
        cal, check = snap.calibration, snap.mag_check
        self._ready = bool(cal.running and cal.progress.ready)
        self._ready_reasons = tuple(cal.progress.ready_reasons)
        self.mag_cue.content = cue_html(cal, check)
        self.mag_warning.content = warning_html(check)
        warn = check is not None and check.warn
        self.recalibrate.visible = self.use_anyway.visible = warn
        self.accept.color = "green" if self._ready else "gray"
        key = cal.board_key
        self.board_key.content = ("" if not key else
                                  f"<div style='font-size:11px;color:#868e96'>Stored for this board as <code>{_esc(key)}</code>"
                                  + (f" (from its {_esc(cal.board_key_source)})" if cal.board_key_source else "")
                                  + "</div>")
        expected = cal.expected_field
        self.expected_text.content = ("" if expected is None else
                                      f"<div style='font-size:11px'>expected {expected.field_ut:.1f} µT"
                                      + (f", dip {expected.inclination_deg:.1f}°" if expected.inclination_deg is not None else "")
                                      + f" ({_esc(expected.source)})</div>")
        h = snap.mag_history
        self.history.content = history_html([c.to_json() for c in h.calibrations] if h else (),
                                            h.drift.to_json() if h else None, snap.mag_change)

    def _confirm_accept(self, client) -> None:
        with client.gui.add_modal("Accept before it is ready?") as modal:
            missing = "".join(f"<li>{_esc(r)}</li>" for r in self._ready_reasons) or "<li>the fit is still settling</li>"
            client.gui.add_html(f"<div style='font-size:13px'>The figures do not vouch for this calibration yet:"
                                f"<ul style='margin:4px 0 0 16px;padding:0'>{missing}</ul></div>")
            anyway = client.gui.add_button("Accept anyway", color="red")
            cancel = client.gui.add_button("Keep calibrating")

            @anyway.on_click
            def _(_e) -> None:
                self.pipeline.post(Command("mag_accept"))
                modal.close()

            cancel.on_click(lambda _e: modal.close())

    def _update_replay(self, snap: StudioSnapshot) -> None:
        r = snap.replay
        for handle in (self.replay_toggle, self.replay_speed, self.replay_position):
            handle.disabled = r is None
        markers = tuple(r["markers"]) if r is not None else ()
        self.replay_marker_pick.disabled = self.replay_go.disabled = not markers
        if r is None:
            return
        self._replay_paused = bool(r["paused"])
        self.replay_toggle.label = "Play" if r["paused"] else "Pause"
        self.replay_info.content = replay_info_html(r)
        self._replay_shown_position = round(float(r["fraction"]), 3)
        self.replay_position.value = self._replay_shown_position
        shown = (r["file"], r["note"], markers)
        if shown != self._replay_markers_shown:  # once per recording, not at every refresh
            self._replay_markers_shown = shown
            self.replay_markers.content = markers_html(markers, r["note"], r["duration_s"])
            self._marker_times = {marker_label(m): m.at_s for m in markers}
            self.replay_marker_pick.options = tuple(self._marker_times) or (NO_MARKERS,)

    def _refresh_sessions(self) -> None:
        """Lists the recordings folder again (on the page's request: never per refresh)."""
        entries = list_recordings(self.pipeline.params.recordings_dir)
        self._session_names = {session_label(e): e.name for e in entries}
        self.session_pick.options = tuple(self._session_names) or (NO_RECORDINGS,)

    def _update_accel(self, cal: CalibrationView, kalman_offset_dps=None) -> None:
        g = cal.guided
        if g is None:
            self.accel_text.content = "in use: " + (f"{cal.accel.model}-element" if cal.accel else "none")
            self.accel_progress.value = 0.0
        else:
            done = sum(g.captured)
            fit = f" · fit {g.fit.model}-element, {g.fit.residual_mg:.2f} mg" if g.fit and g.fit.accepted else ""
            self.accel_text.content = f"<b>{done}/12 poses</b> · {_esc(g.phase.words)}: {_esc(g.message)}{fit}"
            self.accel_progress.value = 100.0 * g.progress
        board = cal.board_accel_cal
        if board is not None:
            offset = ", ".join(f"{1000 * v:.1f}" for v in board.get("offset_g", ()))
            where = f"pose {board['location']}" if board.get("measured") else "at reset"
            self.accel_text.content += f"<br>NXP board's own result ({_esc(where)}): offset {_esc(offset)} mg"
        if cal.gyro_measuring:
            measured = cal.gyro_measured
            text = (f"measured {', '.join(f'{v:.3f}' for v in measured.offset_dps)} °/s" if measured
                    else f"{_esc(cal.gyro_reason)} ({100 * cal.gyro_progress:.0f} %)")
        else:
            text = "in use: " + (", ".join(f"{v:.3f}" for v in cal.gyro.offset_dps) + " °/s" if cal.gyro else "none")
        if kalman_offset_dps is not None:
            text += " · Kalman run-time estimate " + ", ".join(f"{v:.3f}" for v in kalman_offset_dps) + " °/s"
        self.gyro_text.content = f"Gyro offset, {BOARD_AXES_TEXT}: {text}"


def _esc(text) -> str:
    """Board-, page- and exception-originated text as HTML text, never markup."""
    return html.escape(str(text))


def expected_field_args(location: str, field_ut: float) -> dict:
    """The `mag_expected` command's arguments from the page's two fields: a location wins over a number;
    both empty clears it. The pipeline validates the values; text that is not two numbers is sent as NaN
    so that the refusal says what is wrong."""
    text = location.strip()
    if text:
        parts = [p.strip() for p in text.replace(";", ",").split(",")]
        try:
            lat, lon = (float(p) for p in parts) if len(parts) == 2 else (math.nan, math.nan)
        except ValueError:
            lat, lon = math.nan, math.nan
        return {"lat_deg": lat, "lon_deg": lon}
    return {"field_ut": float(field_ut)} if field_ut else {}


def link_html(link) -> str:
    """Link statistics (numbers only)."""
    return (f"{link.get('bytes_per_s', 0) / 1e3:.1f} kB/s · {link.get('messages_per_s', 0):.0f} msg/s · "
            f"errors {int(link.get('errors', 0))} · reconnects {int(link.get('reconnects', 0))} · "
            f"period jitter {link.get('period_std_ms', 0):.2f} ms (max {link.get('period_max_ms', 0):.1f})"
            + (f" · seq gaps {int(link['seq_gaps'])}" if "seq_gaps" in link else "")
            + (f" · not fused {int(link['not_fused'])} (this computer fell behind)" if link.get("not_fused") else ""))


def angles_html(snap: StudioSnapshot) -> tuple[str, str]:
    """(angles, extras) of the selected algorithm as HTML; empty strings before it has an orientation."""
    o = snap.orientations.get(snap.algorithm)
    if o is None:
        return "", ""
    angles = (f"roll <b>{o.roll_deg:.1f}°</b> · pitch <b>{o.pitch_deg:.1f}°</b> · "
              f"yaw <b>{o.yaw_deg:.1f}°</b> · compass <b>{o.compass_deg:.1f}°</b>")
    extras = []
    if "gyro_offset_dps" in o.extras:
        extras.append("gyro offset " + ", ".join(f"{v:.2f}" for v in o.extras["gyro_offset_dps"])
                      + f" °/s in {frame_axes_text(o.frame)}")
    if o.extras.get("accel_rejected"):
        extras.append("accelerometer ignored (the board is accelerating)")
    ms = o.mag_status
    if ms is not None and ms.disturbed:
        since = f" since t = {ms.since_s:.1f} s" if ms.since_s is not None else ""
        extras.append(f"<span style='color:#c92a2a'>heading held on the gyro{_esc(since)}: "
                      f"{_esc(ms.reason or 'magnetometer ignored')}</span>")
    elif o.extras.get("mag_rejected"):  # an estimator that keeps no MagStatus (the reference algorithms)
        extras.append(f"<span style='color:#c92a2a'>{_esc(o.extras.get('mag_rejected_reason') or 'magnetometer ignored')}</span>")
    if o.extras.get("at_rest"):
        extras.append("at rest")
    if o.extras.get("fast_rotation"):
        extras.append(f"turning fast ({o.extras.get('turn_rate_dps', 0.0):.0f} °/s)")
    go = o.extras.get("android_get_orientation_deg")
    if go:
        extras.append("getOrientation: " + ", ".join(f"{_esc(k)} {v:.1f}°" for k, v in go.items()))
    return angles, " · ".join(extras)


def recording_html(snap: StudioSnapshot) -> str:
    """The recording in progress: file, elapsed time, bytes written, markers, and the newest marker confirmed."""
    r = snap.recording_view
    if r is None:
        return f"recording to <code>{_esc(snap.recording)}</code>" if snap.recording else "not recording"
    line = (f"<span style='color:#c92a2a'>●</span> recording to <code>{_esc(r.path)}</code><br>"
            f"{r.elapsed_s:.1f} s · {_esc(size_text(r.file_bytes))} written · "
            f"{r.markers} marker{'' if r.markers == 1 else 's'}")
    m = r.last_marker
    if m is not None:
        line += f"<br>marker {m.number} added at {m.at_s:.1f} s" + (f": {_esc(m.text)}" if m.text else "")
    return line


def replay_info_html(r) -> str:
    """Where the replay is (`StudioSnapshot.replay`): file, position, and why it is not playing."""
    state = (" · waiting for the page" if r["waiting_for_page"] else
             " · at the end (Play starts over)" if r["at_end"] else " · paused" if r["paused"] else "")
    return f"<code>{_esc(r['file'])}</code> {r['position_s']:.1f} / {r['duration_s']:.1f} s{state}"


def marker_label(m) -> str:
    """A marker as a dropdown option (unique: it starts with the marker's number)."""
    text = m.text if len(m.text) <= 40 else m.text[:39] + "…"
    return f"{m.number}. {m.at_s:.1f} s" + (f" {text}" if text else "")


def markers_html(markers, note: str, duration_s: float) -> str:
    """The recording's note and its markers on a strip under the position slider, then listed (escaped)."""
    parts = [f"<div style='font-size:12px'><b>Note:</b> {_esc(note)}</div>"] if note else []
    if not markers:
        return "".join(parts) + "<div style='font-size:11px;color:#868e96'>no markers in this recording</div>"
    span = max(duration_s, 1e-9)
    ticks = "".join(f"<div title='{_esc(marker_label(m))}' style='position:absolute;left:{min(100.0, 100 * m.at_s / span):.2f}%;"
                    "top:0;width:2px;height:10px;background:#e8590c'></div>" for m in markers)
    parts.append(f"<div style='position:relative;height:10px;margin:2px 0 4px;background:#f1f3f5'>{ticks}</div>")
    rows = "".join(f"<li>{m.at_s:.1f} s: {_esc(m.text) or '<i>(no text)</i>'}</li>" for m in markers)
    parts.append(f"<ol style='margin:0 0 0 18px;padding:0;font-size:12px'>{rows}</ol>")
    return "".join(parts)


def session_label(entry: RecordingEntry) -> str:
    """A recording as a dropdown option: its name, length (when the file says it cheaply) and size."""
    length = f" · {entry.duration_s:.1f} s" if entry.duration_s is not None else " · cut short"
    return f"{entry.name}{length} · {size_text(entry.file_bytes)}"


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
        self.status.content = status_html
        self.readout.content = readout_html(snap, PANEL)
        board = snap.board
        name = " ".join(x for x in (board.name, board.firmware, board.frame or "") if x) if board else ""
        self.device.content = (f"<code>{_esc(snap.device_url or '')}</code> · {_esc(snap.dialect or '')} · "
                               f"{_esc(name)} · {snap.rate_hz:.1f} Hz")
        angles, extras = angles_html(snap)
        self.angles.content = angles + (f"<br>{extras}" if extras else "")
        self.quality.content = quality_html(snap.calibration)
        self.link.content = link_html(snap.link)
        self.recording.content = recording_html(snap)


class TabState:
    """The view state a panel changes for its own tab (implemented by web.app.TabView)."""

    algorithm_seen: str = ""
    frame_seen: str = ""

    def set_ghosts(self, names: list[str]) -> None: ...

    def align(self) -> None: ...

    def unalign(self) -> None: ...

    def set_raw_charts(self, raw: bool) -> None: ...

    def set_sphere_visible(self, visible: bool) -> None: ...

    def load_model(self, filename: str | None, data: bytes | None, client=None) -> None: ...

    def add_board(self, url: str) -> None: ...
