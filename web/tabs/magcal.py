"""The Mag cal tab: fit, judge, accept, store, send and export the magnetometer calibration."""

from __future__ import annotations

import math
import time

import viser

from studio.calibration import formats
from studio.pipeline import Command, Pipeline, StudioSnapshot
from web.magcal_view import cue_html, history_html, quality_html, warning_html
from web.magsphere import legend_html
from web.markup import esc
from web.readout import magnetic_status

EXPORT_FILES = {"fusion": "mag_calibration_fusion.h", "fusion-1.1": "mag_calibration_fusion_1_1.h",
                "adafruit": "mag_calibration_adafruit.h",
                "ardupilot": "mag_calibration.param", "json": "mag_calibration.json"}
"""The file name the page downloads for each of `studio magcal --export`'s formats."""

READY_GRACE_S = 5.0
"""How long after the figures last said "ready" Accept still takes it without asking [s]. "Ready" is
"every figure passes now" and the board keeps turning, so a figure can dip just over its limit between
the user reading "Ready: accept it" and the press; asking "before it is ready?" then would be wrong."""


class ReadyLatch:
    """Whether the running fit was ready within the last `grace_s` seconds (stopping forgets it)."""

    def __init__(self, grace_s: float = READY_GRACE_S) -> None:
        self.grace_s = grace_s
        self._seen_s = -math.inf

    def update(self, running: bool, ready: bool, now_s: float) -> bool:
        if not running:
            self._seen_s = -math.inf
        elif ready:
            self._seen_s = now_s
        return now_s - self._seen_s <= self.grace_s


class MagCalTab:
    """The live fit's cue, figures and warning; accept (asking first when not ready), save, send, export."""

    def __init__(self, gui, pipeline: Pipeline) -> None:
        self.pipeline = pipeline
        post = pipeline.post
        self.mag_cue = gui.add_html("")
        self.mag_warning = gui.add_html("")
        self.recalibrate = gui.add_button("Recalibrate", icon=viser.Icon.REFRESH, color="red", visible=False,
                                          hint="forget this calibration and start a new one")
        self.use_anyway = gui.add_button("Use it anyway", visible=False,
                                         hint="keep applying it: you know why the field differs")
        # a stored calibration of another board that fits this one, which has none: offered by name
        self.other_text = gui.add_html("")
        self.use_other = gui.add_button("Use that calibration", icon=viser.Icon.CHECK, color="teal", visible=False,
                                        hint="put it in use for this board; Save for this board stores it here too")
        self._other_key: str | None = None
        start = gui.add_button("Start / restart", icon=viser.Icon.PLAYER_PLAY, color="teal")
        reset = gui.add_button("Reset (raw data)", icon=viser.Icon.TRASH)
        self.coverage = gui.add_progress_bar(0.0, animated=False, color="teal")
        self.quality = gui.add_html("")
        gui.add_html(legend_html())
        self.accept = gui.add_button("Accept", icon=viser.Icon.CHECK, color="gray", disabled=True,
                                     hint="keep this calibration in use and stop refitting (pressable once "
                                          "there is a fit that is not accepted yet)")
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
        self._ready = False
        self._latch = ReadyLatch()
        self._ready_reasons: tuple[str, ...] = ()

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

        @self.use_other.on_click
        def _(_e) -> None:
            if self._other_key is not None:
                post(Command("mag_use_other", {"name": self._other_key}))

        self.recalibrate.on_click(lambda _e: post(Command("mag_start")))
        self.use_anyway.on_click(lambda _e: post(Command("mag_use_anyway")))
        save.on_click(lambda _e: post(Command("mag_save")))
        send.on_click(lambda _e: post(Command("mag_send")))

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

    def update(self, snap: StudioSnapshot) -> None:
        cal, check = snap.calibration, snap.mag_check
        self.coverage.value = float(cal.progress.coverage_pct)
        self.quality.content = quality_html(cal)
        self.send_status.content = f"Send: {esc(cal.send.message)}" if cal.send.state != "idle" else ""
        self._ready = self._latch.update(cal.running, cal.progress.ready, time.monotonic())
        self._ready_reasons = tuple(cal.progress.ready_reasons)
        self.mag_cue.content = cue_html(cal, check, magnetic_status(snap))
        self.mag_warning.content = warning_html(check)
        warn = check is not None and check.warn
        other = snap.mag_other_fit
        self._other_key = other.board_key if other is not None else None
        self.other_text.content = ("" if other is None else
                                   f"<div style='font-size:12px' data-other-board>{esc(other.text())}</div>")
        self.use_other.visible = other is not None
        self.recalibrate.visible = self.use_anyway.visible = warn
        self.accept.color = "green" if self._ready else "gray"
        # nothing to accept: no fit yet, or the one in use is accepted already
        self.accept.disabled = cal.locked or cal.magnetic is None or not cal.magnetic.is_calibrated
        key = cal.board_key
        self.board_key.content = ("" if not key else
                                  f"<div style='font-size:11px;color:#868e96'>Stored for this board as <code>{esc(key)}</code>"
                                  + (f" (from its {esc(cal.board_key_source)})" if cal.board_key_source else "")
                                  + "</div>")
        expected = cal.expected_field
        self.expected_text.content = ("" if expected is None else
                                      f"<div style='font-size:11px'>expected {expected.field_ut:.1f} µT"
                                      + (f", dip {expected.inclination_deg:.1f}°" if expected.inclination_deg is not None else "")
                                      + f" ({esc(expected.source)})</div>")
        h = snap.mag_history
        self.history.content = history_html([c.to_json() for c in h.calibrations] if h else (),
                                            h.drift.to_json() if h else None, snap.mag_change)

    def _confirm_accept(self, client) -> None:
        with client.gui.add_modal("Accept before it is ready?") as modal:
            missing = "".join(f"<li>{esc(r)}</li>" for r in self._ready_reasons) or "<li>the fit is still settling</li>"
            client.gui.add_html(f"<div style='font-size:13px'>The figures do not vouch for this calibration yet:"
                                f"<ul style='margin:4px 0 0 16px;padding:0'>{missing}</ul></div>")
            anyway = client.gui.add_button("Accept anyway", color="red")
            cancel = client.gui.add_button("Keep calibrating")

            @anyway.on_click
            def _(_e) -> None:
                self.pipeline.post(Command("mag_accept"))
                modal.close()

            cancel.on_click(lambda _e: modal.close())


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
