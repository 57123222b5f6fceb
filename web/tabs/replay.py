"""The Replay tab: play, pause, seek and change speed; jump to markers; open another recording from the folder."""

from __future__ import annotations

import math
import threading
import time
from typing import Callable

import viser

from studio.pipeline import Command, Pipeline, StudioSnapshot
from studio.session_list import RecordingEntry, list_recordings
from studio.wording import size_text
from web.markup import esc

REPLAY_SPEEDS = ("0.25", "0.5", "1", "2", "5", "10", "max")
NO_MARKERS = "(no markers)"
NO_RECORDINGS = "(no recordings)"
POSITION_STEP_S = 0.1
"""The position slider's step, s."""
USER_HOLD_S = 1.5
"""After the user sets the position, the refresh leaves the field alone this long, s: the page sends each key
typed ("1", then "12"), and a refresh between two keys would replace what is being typed."""


class ReplayTab:
    """The replay's controls, its note and markers on the timeline, and the recordings folder's list."""

    def __init__(self, gui, pipeline: Pipeline, clock: Callable[[], float] = time.monotonic) -> None:
        self.pipeline = pipeline
        self._clock = clock
        post = pipeline.post
        self.replay_info = gui.add_html("not replaying a recording (see <code>studio replay FILE</code>)")
        self.replay_toggle = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE, disabled=True)
        self.replay_speed = gui.add_dropdown("Speed", options=REPLAY_SPEEDS, initial_value="1", disabled=True)
        # in seconds of the recording: its maximum becomes the recording's length once one is open
        self.replay_position = gui.add_slider("Position [s]", min=0.0, max=1.0, step=POSITION_STEP_S,
                                              initial_value=0.0, disabled=True)
        self.replay_markers = gui.add_html("")
        self.replay_marker_pick = gui.add_dropdown("Jump to", options=(NO_MARKERS,), disabled=True)
        self.replay_go = gui.add_button("Go to marker", icon=viser.Icon.FLAG, disabled=True)
        self.session_pick = gui.add_dropdown("Recording", options=(NO_RECORDINGS,),
                                             hint="the recordings in the studio's recordings folder")
        session_open = gui.add_button("Open recording", icon=viser.Icon.FOLDER_OPEN)
        session_refresh = gui.add_button("Refresh list", icon=viser.Icon.REFRESH)
        self._shown_position = 0.0
        """The position last shown on the slider or last sought from it, s: the slider holding another is the user's."""
        self._duration_s = 0.0
        """The recording's length, s (the slider's end is rounded up to its step)."""
        self._user_until_s = -math.inf
        """The refresh leaves the position alone until then (`clock()`)."""
        self._position_lock = threading.RLock()
        """The slider's callback (viser's thread pool) and the refresh (its own thread) compare and write the
        position under it; re-entrant, as a write by the refresh runs the callback at once, in its thread."""
        self._paused = False
        self._markers_shown: tuple | None = None
        self._marker_times: dict[str, float] = {}
        """Each marker dropdown label → its time, s."""
        self._session_names: dict[str, str] = {}
        """Each recording dropdown label → its file name (the pipeline checks the name again)."""
        self.refresh_sessions()

        @self.replay_toggle.on_click
        def _(_e) -> None:
            post(Command("replay_play" if self._paused else "replay_pause"))

        @self.replay_speed.on_update
        def _(_e) -> None:
            if self.replay_speed.value in REPLAY_SPEEDS:
                post(Command("replay_speed", {"speed": self.replay_speed.value}))

        self.replay_position.on_update(lambda _e: self._seek_to_users_position())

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

        session_refresh.on_click(lambda _e: self.refresh_sessions())

    def update(self, snap: StudioSnapshot) -> None:
        r = snap.replay
        for handle in (self.replay_toggle, self.replay_speed, self.replay_position):
            handle.disabled = r is None
        markers = tuple(r["markers"]) if r is not None else ()
        self.replay_marker_pick.disabled = self.replay_go.disabled = not markers
        if r is None:
            return
        self._paused = bool(r["paused"])
        # the button shows what a press does: its own glyph for each
        self.replay_toggle.label = "Play" if r["paused"] else "Pause"
        self.replay_toggle.icon = viser.Icon.PLAYER_PLAY if r["paused"] else viser.Icon.PLAYER_PAUSE
        self.replay_info.content = replay_info_html(r)
        self._duration_s = float(r["duration_s"])
        duration_s = max(round(self._duration_s, 1), POSITION_STEP_S)
        if self.replay_position.max != duration_s:
            self.replay_position.max = duration_s
        with self._position_lock:
            # viser stores the user's value before its thread pool runs the callback: this refresh may come
            # in between, and writing the replay's position over it would lose the seek
            self._seek_to_users_position()
            if self._clock() >= self._user_until_s:
                self._shown_position = min(round(float(r["position_s"]), 1), duration_s)
                self.replay_position.value = self._shown_position
        shown = (r["file"], r["note"], markers)
        if shown != self._markers_shown:  # once per recording, not at every refresh
            self._markers_shown = shown
            self.replay_markers.content = markers_html(markers, r["note"], r["duration_s"])
            self._marker_times = {marker_label(m): m.at_s for m in markers}
            self.replay_marker_pick.options = tuple(self._marker_times) or (NO_MARKERS,)

    def _seek_to_users_position(self) -> None:
        """Seeks to the position the slider holds when the user set it (it is not the one shown), once: within
        the recording; a value that is not a number is dropped, and the next refresh shows the position again."""
        with self._position_lock:
            at_s = float(self.replay_position.value)
            if abs(at_s - self._shown_position) <= POSITION_STEP_S / 2 or not math.isfinite(at_s):
                return  # our own refresh (its write lands here too), a value already sought, or no number
            self._shown_position = at_s
            self._user_until_s = self._clock() + USER_HOLD_S
            self.pipeline.post(Command("replay_seek", {"at_s": min(max(at_s, 0.0), self._duration_s)}))

    def refresh_sessions(self) -> None:
        """Lists the recordings folder again (on the page's request: never per refresh)."""
        entries = list_recordings(self.pipeline.params.recordings_dir)
        self._session_names = {session_label(e): e.name for e in entries}
        self.session_pick.options = tuple(self._session_names) or (NO_RECORDINGS,)


def replay_info_html(r) -> str:
    """Where the replay is (`StudioSnapshot.replay`): file, position, and why it is not playing."""
    state = (" · waiting for the page" if r["waiting_for_page"] else
             " · at the end (Play starts over)" if r["at_end"] else " · paused" if r["paused"] else "")
    return f"<code>{esc(r['file'])}</code> {r['position_s']:.1f} / {r['duration_s']:.1f} s{state}"


def marker_label(m) -> str:
    """A marker as a dropdown option (unique: it starts with the marker's number)."""
    text = m.text if len(m.text) <= 40 else m.text[:39] + "…"
    return f"{m.number}. {m.at_s:.1f} s" + (f" {text}" if text else "")


def markers_html(markers, note: str, duration_s: float) -> str:
    """The recording's note and its markers on a strip under the position slider, then listed (escaped)."""
    parts = [f"<div style='font-size:12px'><b>Note:</b> {esc(note)}</div>"] if note else []
    if not markers:
        return "".join(parts) + "<div style='font-size:11px;color:#868e96'>no markers in this recording</div>"
    span = max(duration_s, 1e-9)
    ticks = "".join(f"<div title='{esc(marker_label(m))}' style='position:absolute;left:{min(100.0, 100 * m.at_s / span):.2f}%;"
                    "top:0;width:2px;height:10px;background:#e8590c'></div>" for m in markers)
    parts.append(f"<div style='position:relative;height:10px;margin:2px 0 4px;background:#f1f3f5'>{ticks}</div>")
    rows = "".join(f"<li>{m.at_s:.1f} s: {esc(m.text) or '<i>(no text)</i>'}</li>" for m in markers)
    parts.append(f"<ol style='margin:0 0 0 18px;padding:0;font-size:12px'>{rows}</ol>")
    return "".join(parts)


def session_label(entry: RecordingEntry) -> str:
    """A recording as a dropdown option: its name, length (when the file says it cheaply) and size."""
    length = f" · {entry.duration_s:.1f} s" if entry.duration_s is not None else " · cut short"
    return f"{entry.name}{length} · {size_text(entry.file_bytes)}"
