"""The pipeline: the one place with threads. A reader thread per device decodes, calibrates and fuses.

    Device.poll() → Sample → calibration.apply → every estimator.update → listeners + snapshot state

The web layer never touches the device: it reads immutable `StudioSnapshot`s (`snapshot()`)
and posts commands (`post(Command)`), which the reader thread executes between reads.

Nothing a command, a listener or a decoder does can end the reader thread: a failure becomes a
`Notice` in the snapshot (and `last_error`) and streaming goes on. Should the thread end anyway, the
snapshot says so (`reader_alive`, and the status). Stopping is two steps, so that many pipelines stop
in parallel against one deadline: `request_stop()` never blocks, `join(deadline)` waits at most until
then (`stop_all` does both for a set of pipelines).

This module keeps the threads and their lifecycle; the work is done by plain objects it owns: the
`Reader` (link, backlog, fusing), the `Recording`, the `ReplayControl` and the `CalibrationControl`,
each command going to the one handler its type has (`command_table`).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable

from studio.device import Device
import studio.pipeline.command_table as ct
from studio.pipeline.command_table import EXPECTED_ERRORS, Command, TypedCommand, command_title, typed_command
from studio.pipeline.listeners import Listener, ListenerSet, failure_text
from studio.pipeline.notices import Notices
from studio.pipeline.params import PipelineParams
from studio.pipeline.reader import Reader
from studio.pipeline.recorder import Recording
from studio.pipeline.replay import ReplayControl
from studio.pipeline.snapshot import PoseSnapshot, StudioSnapshot, pose_snapshot, studio_snapshot
from studio.pipeline.windows import ChartWindows
from studio.transports.base import TransportError
from studio.wording import reason

log = logging.getLogger(__name__)


class Pipeline:
    """Owns the reader thread for one device at a time."""

    def __init__(self, params: PipelineParams = PipelineParams(), algorithm: str = "kalman9",
                 frame: str = "NED", opener: Callable[[str, str | None], Device] = Device.open,
                 recording_opener: Callable[[Path], BinaryIO] = lambda path: open(path, "xb")) -> None:
        self.params = params
        self.opener = opener
        self.recording_opener = recording_opener
        """Opens a recording file for writing; the default refuses to overwrite an existing file."""
        self.finished = threading.Event()
        """Set when a finite source (a replay) has ended."""
        self._commands: queue.Queue[Command | TypedCommand] = queue.Queue()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._notices = Notices()
        self._listeners = ListenerSet(self._lock, self._listener_failed)
        windows = ChartWindows(int(params.chart_window_s * params.max_rate_hz), params.mag_points,
                               max(1, int(params.evaluation_window_s * params.evaluation_rate_hz)))
        self._kernels_ready = threading.Event()
        """NXP's numba kernels are compiled (`_compile_kernels`): NXP's algorithms join the estimator bank."""
        self._reader = Reader(params, opener, self._lock, self._stop, self.finished, self._notices.notify,
                              self._listeners, algorithm, frame, windows, self._kernels_ready.is_set)
        self._recording = Recording(self._lock, self._listeners, self._notices.notify, params.recordings_dir,
                                    self._reader.recording_header, recording_opener)
        self._replay = ReplayControl(self._reader, params.recordings_dir, lambda: self._recording_path(),
                                     self._notices.notify)
        self._reader.drain_commands = self._drain_commands
        self._reader.opened = self._replay.opened
        self._fused = threading.Condition()
        """Notified after each fused sample: a display can draw it the moment it is there (wait_for_next_sample)."""
        self._reader.fused = self._sample_fused
        self._handlers = self._command_handlers()

    def _command_handlers(self) -> dict[type[TypedCommand], Callable[[Any], None]]:
        """The one handler of each command type."""
        reader, cal, replay, recording = self._reader, self._reader.calibration, self._replay, self._recording
        return {
            ct.SelectAlgorithm: reader.select_algorithm, ct.SelectFrame: reader.select_frame,
            ct.Connect: reader.connect, ct.Disconnect: reader.disconnect, ct.Write: reader.write,
            ct.MagUseAnyway: cal.use_anyway, ct.SetExpectedField: cal.set_expected_field,
            ct.UseOtherBoardCalibration: cal.use_other_board,
            ct.BoardCapture: cal.board_capture, ct.SendCalibration: cal.send,
            ct.PageConnected: replay.page_connected, ct.PauseReplay: replay.pause, ct.PlayReplay: replay.play,
            ct.ReplaySpeed: replay.speed, ct.Seek: replay.seek, ct.OpenReplay: replay.open,
            ct.StartRecording: recording.start, ct.StopRecording: recording.stop, ct.AddMarker: recording.mark,
            ct.CalibrationStep: cal.step,
        }

    # ----------------------------------------------------------------- public API (any thread)

    def start(self, url: str, dialect: str | None = None) -> None:
        """Starts the reader thread on `url`; opening errors are reported in the status, not raised."""
        if self._thread is not None:
            raise RuntimeError("pipeline already started")
        self._reader.url, self._reader.dialect_request = url, dialect
        threading.Thread(target=self._compile_kernels, name="studio-compile", daemon=True).start()
        self._thread = threading.Thread(target=self._run, name="studio-reader", daemon=True)
        self._thread.start()

    def request_stop(self) -> None:
        """Asks the reader thread, the listeners and the recorder to finish; never blocks.

        The reader asks the listeners itself once it has delivered its last item, so every listener
        sees the same stream up to its end; when no reader runs, they are asked here.
        """
        self._stop.set()
        if not self._reader_running():
            self._listeners.request_stop_all()

    def join(self, deadline_monotonic_s: float) -> bool:
        """Waits at most until the monotonic deadline for the reader and every listener; True when all ended.

        A reader still stuck at the deadline (a read or a command that hangs) does not keep the files
        open: the listeners are asked to finish anyway.
        """
        if self._thread is not None:
            self._thread.join(max(0.0, deadline_monotonic_s - time.monotonic()))
        done = not self._reader_running()
        if not done:
            self._listeners.request_stop_all()
        done = self._listeners.join_all(deadline_monotonic_s) and done
        if done:
            with self._lock:
                self._recording.current = None
                self._listeners.clear_retired()
        return done

    def stop(self, timeout_s: float = 3.0) -> bool:
        """`request_stop()` then `join()` within `timeout_s`; True when everything ended in time."""
        self.request_stop()
        return self.join(time.monotonic() + timeout_s)

    def post(self, command: Command | TypedCommand) -> None:
        """Queues a command (a `Command` by name, or a typed one) for the reader thread (thread-safe, never blocks)."""
        self._commands.put(command)

    def page_connected(self) -> None:
        """Tells the pipeline a page connected (web.app calls it per client): a waiting replay starts."""
        self.post(ct.PageConnected())

    def subscribe(self, listener: Listener) -> None:
        self._listeners.subscribe(listener)

    def unsubscribe(self, listener: Listener) -> None:
        self._listeners.unsubscribe(listener)

    def history(self, last: int | None = None):
        """The raw evaluation history (the newest `last` samples, or all) as `SessionArrays` (a copy)."""
        with self._lock:
            return self._reader.windows.history_arrays(last)

    def wait_for_next_sample(self, timeout_s: float) -> bool:
        """Waits at most `timeout_s` for the next sample to be fused; True when one was (at once False while no
        reader runs). A display that draws right after it shows that sample fresh, not up to one sample period old."""
        if not self._reader_running():
            return False
        with self._fused:
            seen = self._reader.samples_total
            return self._fused.wait_for(lambda: self._reader.samples_total != seen, timeout_s)

    def _sample_fused(self) -> None:
        with self._fused:
            self._fused.notify_all()

    def pose_snapshot(self) -> PoseSnapshot:
        """The current orientations only: what a pose refresh needs, at a fraction of `snapshot()`'s cost."""
        with self._lock:
            return pose_snapshot(self._reader)

    def snapshot(self) -> StudioSnapshot:
        with self._lock:
            return studio_snapshot(self._reader, self._recording, self._notices.items(),
                                   reader_alive=self._thread is None or self._thread.is_alive())

    # ----------------------------------------------------------------- the reader thread

    def _reader_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _compile_kernels(self) -> None:
        """Compiles NXP's numba kernels, or loads them from numba's on-disk cache, off the reader thread: on
        a fresh install that takes from 15 s to minutes of a loaded machine, and the first pose must not
        wait for it (in a process that already has them it takes a few ms)."""
        try:
            from studio.fusion.nxp_v7.stream import compile_kernels

            compile_kernels()
        except Exception:  # noqa: BLE001 - the live steps then meet the same failure and report it
            log.exception("compiling NXP's kernels failed")
        finally:
            self._kernels_ready.set()

    def _run(self) -> None:
        try:
            self._reader.read_loop()
        except BaseException as exc:  # noqa: BLE001 - whatever ends the thread, the page must say so
            log.exception("the reader thread failed")
            text = reason(exc, ())
            self._reader.set_status(f"stopped: the reader failed: {text}")
            self._notices.notify("error", f"The studio stopped reading {self._reader.url or 'the board'}: {text}. "
                                          "Restart the studio to read again.")
        finally:
            self._reader.close_device()
            self._listeners.request_stop_all()  # after the last item delivered: every listener ends at the same point

    def _drain_commands(self) -> None:
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                typed = typed_command(command)
                self._handlers[type(typed)](typed)
            except Exception as exc:  # no command may end the reader: say why it failed, stream on
                self._command_failed(command, exc)

    def _command_failed(self, command: Command | TypedCommand, exc: Exception) -> None:
        if isinstance(exc, EXPECTED_ERRORS):
            log.warning("command %s rejected: %s", command.name, exc)
        else:
            log.exception("command %s failed", command.name)
        with self._lock:
            self._reader.last_error = f"{command.name}: {exc}"
        self._notices.notify("error", f"Could not {command_title(command.name)}: "
                                      f"{reason(exc, (ValueError, TransportError))}")

    def _listener_failed(self, listener: Any, exc: Exception) -> None:
        self._recording.forget(listener)
        self._notices.notify("error", failure_text(listener, exc))

    def _recording_path(self) -> Path | None:
        current = self._recording.current
        return current.path if current is not None else None


def stop_all(pipelines: Iterable[Pipeline], timeout_s: float = 3.0) -> bool:
    """Stops every pipeline in parallel: all are asked first, then all are joined against one deadline.

    Returns True when every reader and listener ended within `timeout_s`.
    """
    pipelines = list(pipelines)
    deadline = time.monotonic() + timeout_s
    for pipeline in pipelines:
        pipeline.request_stop()
    results = [pipeline.join(deadline) for pipeline in pipelines]  # a list: every one is joined
    return all(results)
