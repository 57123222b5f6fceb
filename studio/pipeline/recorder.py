"""Recording from the pipeline: the recording listener (its own writer thread), and starting, marking and
stopping it on command."""

from __future__ import annotations

import errno
import logging
import os
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Callable, Mapping

from studio.calibration.session import CalibrationView
from studio.markers import Marker
from studio.pipeline.command_table import AddMarker, StartRecording, StopRecording
from studio.pipeline.listeners import Listener, ListenerSet
from studio.samples import Event
from studio.session_list import check_name
from studio.wording import reason, size_text

log = logging.getLogger(__name__)

NOTE_MAX_CHARS = 2000
"""Longest note a recording started from the page may carry, characters (a longer one is refused)."""
MARKER_MAX_CHARS = 200
"""Longest marker text, characters (a longer one is refused, not cut)."""
RECORD_STOP_WAIT_S = 2.0
"""How long `record_stop` waits on the reader thread for the file to be closed, s; a slower disk finishes
in the background (and the pipeline's join waits for it)."""


@dataclass(frozen=True, slots=True)
class RecordingView:
    """A recording in progress, as the Record tab shows it."""

    path: str
    elapsed_s: float
    """Since the recording started, s."""
    file_bytes: int
    """Handed to the file so far (framing included): what the disk holds after the next flush."""
    markers: int
    last_marker: Marker | None
    """The newest marker added (None before the first)."""


def recording_path(folder: str, name: str) -> Path:
    """`folder/name.sfr` for a plain file name from the page; ValueError for anything path-like."""
    name = check_name(name.strip() or time.strftime("session-%Y%m%d-%H%M%S"))
    if not name.endswith(".sfr"):
        name += ".sfr"
    return Path(folder) / name


def calibration_json(view: CalibrationView) -> dict[str, Any]:
    """The calibrations in use, for a recording's header (each states its convention)."""
    return {
        "magnetic": view.magnetic.to_json() if view.magnetic is not None else None,
        "accel": view.accel.to_json() if view.accel is not None else None,
        "gyro": view.gyro.to_json() if view.gyro is not None else None,
    }


class RecordingListener(Listener):
    """Records the raw stream at the transport tap without ever blocking the reader thread.

    Chunks go into a queue; a writer thread appends them to the file and flushes at least every
    `flush_s` seconds, so a killed process leaves a file that replays up to its last flush.
    A write that fails (disk full, I/O error, a removed disk) ends the recording: the file is closed
    with what it took, `error` says why and `on_failure(listener, exc)` is called on the writer thread.
    opener: opens the file (default: RecordingWriter's); OSError from it is raised here.
    """

    label = "The recording"

    def __init__(self, path, header: Mapping[str, Any], flush_s: float = 0.5,
                 opener: Callable[[Path], BinaryIO] | None = None,
                 on_failure: Callable[["RecordingListener", BaseException], None] | None = None) -> None:
        from studio.recording import RecordingWriter

        self.writer = RecordingWriter(path, dict(header), opener=opener)
        self.flush_s = flush_s
        self.on_failure = on_failure
        self.error: BaseException | None = None
        """The write failure that ended the recording, or None."""
        self._accepting = True
        self._markers = 0
        self._last_marker: Marker | None = None
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._write_loop, name="studio-recorder", daemon=True)
        self._thread.start()

    @property
    def path(self):
        return self.writer.path

    def file_bytes(self) -> int:
        """The size of the file on disk (what the writer handed over, when the path cannot be read)."""
        try:
            return self.path.stat().st_size
        except OSError:
            return self.writer.bytes_written

    def on_raw(self, host_t_s: float, chunk: bytes) -> None:
        if self._accepting:  # after a stop or a failure nobody would take it off the queue
            self._queue.put(("data", host_t_s, chunk))

    def mark(self, info: Mapping[str, Any]) -> Marker:
        """A timestamped user's marker ({"marker": text}) in the recording; returns it, numbered and timed
        from the start of the recording. Called on the reader thread only. ValueError once it has stopped."""
        if not self._accepting:
            raise ValueError("the recording has stopped")
        host_t_s = time.monotonic()
        self._queue.put(("mark", host_t_s, dict(info)))
        self._markers += 1
        self._last_marker = Marker(self._markers, self.writer.relative(host_t_s), str(info.get("marker", "")))
        return self._last_marker

    def view(self) -> RecordingView:
        """Its figures now (the writer's byte count is read from another thread: an int, never torn)."""
        return RecordingView(str(self.path), self.writer.relative(None), self.writer.bytes_written,
                             self._markers, self._last_marker)

    def name_board(self, key: str, source: str | None) -> None:
        """The board's calibration key as a mark ({"board_key", "board_key_source"}, the header's fields on a
        page's recording), for a recording that began before the board said who it is (`studio record`):
        its replay loads that board's calibrations (`studio.transports.replay.recorded_board`)."""
        if self._accepting:
            self._queue.put(("mark", time.monotonic(), {"board_key": key, "board_key_source": source}))

    def on_event(self, item) -> None:
        if isinstance(item, Event) and item.kind == "link" and self._accepting:
            self._queue.put(("mark", time.monotonic(), {"link": dict(item.fields)}))

    def _write_loop(self) -> None:
        try:
            self._write_until_stopped()
            self.writer.close()
        except Exception as exc:  # OSError mostly: the recording ends, the studio goes on
            self._accepting = False
            self.error = exc
            self.writer.abort()
            log.warning("recording to %s stopped: %s", self.path, exc)
            if self.on_failure is not None:
                try:
                    self.on_failure(self, exc)
                except Exception:
                    log.exception("reporting the recording failure failed")

    def _write_until_stopped(self) -> None:
        last_flush = time.monotonic()
        while True:
            try:
                kind, host_t_s, payload = self._queue.get(timeout=self.flush_s)
            except queue.Empty:
                kind = None
            if kind == "stop":
                return
            if kind == "data":
                self.writer.write_data(host_t_s, payload)
            elif kind == "mark":
                self.writer.write_mark(host_t_s, payload)
            if time.monotonic() - last_flush >= self.flush_s:
                self.writer.flush()
                last_flush = time.monotonic()

    def request_stop(self) -> None:
        """Ends the recording after what is queued (closing flushes); never blocks."""
        if self._accepting:
            self._accepting = False
            self._queue.put(("stop", 0.0, b""))

    def join(self, deadline_monotonic_s: float) -> bool:
        self.request_stop()
        self._thread.join(max(0.0, deadline_monotonic_s - time.monotonic()))
        return not self._thread.is_alive()

    def stop(self, timeout_s: float = 10.0) -> None:
        self.join(time.monotonic() + timeout_s)


class Recording:
    """The recording started from the page: its commands run on the reader thread; `current` is read
    under the pipeline's lock (the snapshot's figures).

    header(note): the recording header for the source as it is now.
    """

    def __init__(self, lock: threading.Lock, listeners: ListenerSet, notify: Callable[[str, str], None],
                 folder: str, header: Callable[[str], dict[str, Any]],
                 opener: Callable[[Path], BinaryIO]) -> None:
        self._lock = lock
        self._listeners = listeners
        self._notify = notify
        self._folder = folder
        self._header = header
        self._opener = opener
        self.current: RecordingListener | None = None
        """The recording in progress, or None."""

    def view(self) -> RecordingView | None:
        return self.current.view() if self.current else None

    def forget(self, listener: Any) -> None:
        """A listener failed: when it was the recording, none is in progress any more."""
        with self._lock:
            if self.current is listener:
                self.current = None

    def start(self, command: StartRecording) -> None:
        if self.current is not None:
            raise ValueError(f"already recording to {self.current.path}")
        note = command.note
        if len(note) > NOTE_MAX_CHARS:
            raise ValueError(f"the note has {len(note)} characters; the limit is {NOTE_MAX_CHARS}")
        path = recording_path(self._folder, command.file_name)
        if path.exists():
            raise ValueError(f"{path} exists; choose another name")
        folder = path.parent
        if folder.exists() and not folder.is_dir():
            # mkdir would say "File exists", which reads as if the folder were there
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(folder))
        folder.mkdir(parents=True, exist_ok=True)
        recorder = RecordingListener(path, self._header(note), opener=self._opener, on_failure=self._failed)
        with self._lock:
            self.current = recorder
            self._listeners.add(recorder)
        self._notify("info", f"Recording started to {path}")

    def stop(self, command: StopRecording | None = None) -> None:
        with self._lock:
            recorder = self.current
            self._listeners.remove(recorder)
        if recorder is None:
            return
        recorder.request_stop()
        closed = recorder.join(time.monotonic() + RECORD_STOP_WAIT_S)
        with self._lock:
            self.current = None
            if not closed:
                self._listeners.retire(recorder)
        if recorder.error is not None:
            return  # the failure has its own notice
        if closed:
            self._notify("info", f"Recording stopped: {recorder.path}, {recorder.file_bytes()} bytes")
        else:
            self._notify("warning", f"Recording stopped: {recorder.path} is still being written to the disk")

    def mark(self, command: AddMarker) -> None:
        if self.current is None:
            raise ValueError("not recording")
        text = command.text
        if len(text) > MARKER_MAX_CHARS:
            raise ValueError(f"the marker has {len(text)} characters; the limit is {MARKER_MAX_CHARS}")
        marker = self.current.mark({"marker": text})
        self._notify("info", f"Marker {marker.number} added at {marker.at_s:.1f} s" + (f": {text}" if text else ""))

    def _failed(self, recorder: RecordingListener, exc: BaseException) -> None:
        """Called on the recorder's thread once a write failed and the file is closed."""
        with self._lock:
            self._listeners.remove(recorder)
            if self.current is recorder:
                self.current = None
        size = recorder.file_bytes()
        kept = f"{size_text(size)} recorded so far are kept in {recorder.path}" if size else \
            f"nothing could be kept in {recorder.path}"
        # a disk's own error ("the disk is full") says it all; anything else is a bug: name it
        self._notify("error", f"Recording stopped: {reason(exc, (), name_class=not isinstance(exc, OSError))}; {kept}")
