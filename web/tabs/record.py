"""The Record tab: record the session with a name and notes, add markers, and see the recording grow."""

from __future__ import annotations

import viser

from studio.pipeline import Command, Pipeline, StudioSnapshot
from studio.wording import size_text
from web.markup import esc


class RecordTab:
    """File name, notes, start/stop, markers, and the recording's elapsed time, bytes and markers."""

    def __init__(self, gui, pipeline: Pipeline) -> None:
        post = pipeline.post
        self.record_name = gui.add_text("File name", initial_value="")
        self.record_note = gui.add_text("Notes", initial_value="")
        record_start = gui.add_button("Start recording", icon=viser.Icon.PLAYER_RECORD, color="red")
        # pressable only while recording: there is nothing to stop or to mark otherwise
        self.record_stop = record_stop = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP, disabled=True)
        self.marker = gui.add_text("Marker", initial_value="")
        self.add_marker = add_marker = gui.add_button("Add marker", disabled=True,
                                                      hint="a note at this moment of the recording")
        self.record_status = gui.add_html("")
        record_start.on_click(lambda _e: post(Command("record_start", {"name": self.record_name.value,
                                                                        "note": self.record_note.value})))
        record_stop.on_click(lambda _e: post(Command("record_stop")))

        @add_marker.on_click
        def _(_e) -> None:
            post(Command("record_mark", {"text": self.marker.value}))
            self.marker.value = ""  # ready for the next one; the Record tab confirms this one

    def update(self, snap: StudioSnapshot) -> None:
        self.record_status.content = recording_html(snap)
        self.record_stop.disabled = self.add_marker.disabled = not snap.recording


def recording_html(snap: StudioSnapshot) -> str:
    """The recording in progress: file, elapsed time, bytes written, markers, and the newest marker confirmed."""
    r = snap.recording_view
    if r is None:
        return f"recording to <code>{esc(snap.recording)}</code>" if snap.recording else "not recording"
    line = (f"<span style='color:#c92a2a'>●</span> recording to <code>{esc(r.path)}</code><br>"
            f"{r.elapsed_s:.1f} s · {esc(size_text(r.file_bytes))} written · "
            f"{r.markers} marker{'' if r.markers == 1 else 's'}")
    m = r.last_marker
    if m is not None:
        line += f"<br>marker {m.number} added at {m.at_s:.1f} s" + (f": {esc(m.text)}" if m.text else "")
    return line
