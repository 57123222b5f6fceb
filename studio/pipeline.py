"""The pipeline: the one place with threads. A reader thread per device decodes, calibrates and fuses.

    Device.poll() → Sample → calibration.apply → every estimator.update → listeners + snapshot state

The web layer never touches the device: it reads immutable `StudioSnapshot`s (`snapshot()`)
and posts commands (`post(Command)`), which the reader thread executes between reads.

Nothing a command, a listener or a decoder does can end the reader thread: a failure becomes a
`Notice` in the snapshot (and `last_error`) and streaming goes on. Should the thread end anyway, the
snapshot says so (`reader_alive`, and the status). Stopping is two steps, so that many pipelines stop
in parallel against one deadline: `request_stop()` never blocks, `join(deadline)` waits at most until
then (`stop_all` does both for a set of pipelines).
"""

from __future__ import annotations

import collections
import errno
import logging
import math
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable, Mapping

import numpy as np

from firmware_protocol.errors import DecodeError
from studio import fusion
from studio.calibration.session import CalibrationSession, CalibrationView
from studio.calibration.history import BoardHistory, HardIronChange
from studio.calibration.live_check import LiveCheck, LiveCheckParams, MagCheckView
from studio.device import DECODER_FAULT, RECORDING_DAMAGE, Device
from studio.markers import Marker
from studio.ring import RingBuffer
from studio.session_list import check_name, recording_in
from studio.samples import BoardInfo, Event, Orientation, Sample
from studio.transports.base import EndOfStream, TransportClosed, TransportError
from studio.wording import reason, size_text

log = logging.getLogger(__name__)

CHART_COLUMNS = (
    "t_s", "roll_deg", "pitch_deg", "yaw_deg",
    "accel_x_g", "accel_y_g", "accel_z_g", "gyro_x_dps", "gyro_y_dps", "gyro_z_dps",
    "mag_x_ut", "mag_y_ut", "mag_z_ut", "accel_norm_g", "mag_norm_ut",
    "raw_accel_x_g", "raw_accel_y_g", "raw_accel_z_g", "raw_gyro_x_dps", "raw_gyro_y_dps", "raw_gyro_z_dps",
    "raw_mag_x_ut", "raw_mag_y_ut", "raw_mag_z_ut", "raw_accel_norm_g", "raw_mag_norm_ut", "compass_deg",
    "host_t_s",
)
"""Columns of `StudioSnapshot.chart`, one row per sample: calibrated values, the selected estimator's
angles, then the raw values."""
CHART_INDEX: dict[str, int] = {name: i for i, name in enumerate(CHART_COLUMNS)}
"""Column number of each CHART_COLUMNS name."""


NOTE_MAX_CHARS = 2000
"""Longest note a recording started from the page may carry, characters (a longer one is refused)."""
MARKER_MAX_CHARS = 200
"""Longest marker text, characters (a longer one is refused, not cut)."""
NOTICES_KEPT = 20
"""Notices a snapshot carries (the newest)."""
RECORD_STOP_WAIT_S = 2.0
"""How long `record_stop` waits on the reader thread for the file to be closed, s; a slower disk finishes
in the background (and the pipeline's join waits for it)."""

EXPECTED_ERRORS = (ValueError, TransportError, OSError)
"""Command failures that are the user's situation, not a bug: logged as a warning, without a traceback."""


@dataclass(frozen=True, slots=True)
class Notice:
    """Something the page should tell the user once: a command that failed, a file written, a fault."""

    id: int
    """Strictly increasing per pipeline, from 1: a page shows each notice newer than the last it showed."""
    level: str
    """"error", "warning" or "info"."""
    text: str
    """A plain sentence for people."""
    host_t_s: float
    """When it happened, host monotonic s."""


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


@dataclass(frozen=True, slots=True)
class PipelineParams:
    """Sizes and rates of the live pipeline."""

    chart_window_s: float = 10.0
    """Length of the rolling chart window, s (default 10)."""
    max_rate_hz: float = 1000.0
    """Highest sample rate the chart buffer is sized for, Hz (default 1000)."""
    mag_points: int = 2000
    """Raw magnetometer points kept for the sphere view (default 2000)."""
    poll_timeout_s: float = 0.05
    """How long one read waits for bytes, s; bounds command latency (default 0.05)."""
    reconnect_initial_s: float = 0.25
    """First reconnect delay after a link is lost, s; doubles up to `reconnect_max_s`."""
    reconnect_max_s: float = 4.0
    calibration_dir: str | None = None
    """Where per-board calibrations are stored (None: $STUDIO_CAL_DIR or the user's config folder)."""
    evaluation_window_s: float = 300.0
    """Raw history kept for noise and timing analysis, s (default 300: enough for Allan deviation to ~30 s)."""
    evaluation_rate_hz: float = 200.0
    """Highest sample rate the evaluation history is sized for, Hz; a faster board keeps a shorter window."""
    recordings_dir: str = "recordings"
    """Where recordings started from the page go; the page names the file, never the folder."""
    live_check: LiveCheckParams = LiveCheckParams()
    """How often, and on how many readings, the magnetic calibration in use is checked against the data."""
    read_max_bytes: int = 16384
    """Most bytes taken from the link per read (default 16384: ~2.5 s of a 100 Hz board in the native
    dialect). Reads come every `command_interval_s` even while earlier ones are still being fused, so this
    bounds one read's cost, not how late a recording starts; larger costs fewer calls."""
    command_interval_s: float = 0.05
    """While a long read is worked through, commands are taken and the link is read again this often, s
    (default 0.05): a machine that cannot keep up must not also ignore Stop or Record, or record late."""
    max_behind_s: float = 5.0
    """Samples still unfused this long after they were read are dropped and counted, s (default 5): the
    page shows at most this much of the past, and the backlog of a too-slow machine stays bounded."""


@dataclass(frozen=True, slots=True)
class Command:
    """A request from the page or the CLI, executed on the reader thread."""

    name: str
    args: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class PoseSnapshot:
    """The little a pose refresh draws (60 times a second, for every board), without copying chart windows.

    Its fields are named as in StudioSnapshot, so whatever draws a pose takes either.
    """

    host_t_s: float
    algorithm: str
    frame: str
    orientations: Mapping[str, Orientation]
    samples_total: int = 0
    """Samples fused so far: a pose refresh tells from it how many samples arrived since the last one."""
    sample_host_t_s: float | None = None
    """When the newest fused sample reached this computer (time.monotonic(), s); None before one, or when
    its source gave no arrival time."""


@dataclass(frozen=True, slots=True)
class StudioSnapshot:
    """What the web layer draws, copied out of the reader thread's state."""

    host_t_s: float
    status: str
    device_url: str | None
    dialect: str | None
    board: BoardInfo | None
    algorithm: str
    frame: str
    algorithms: tuple[str, ...]
    samples_total: int
    rate_hz: float
    latest_sample: Sample | None
    orientations: Mapping[str, Orientation]
    chart: np.ndarray
    """Rows of CHART_COLUMNS (read-only), oldest first, covering `chart_window_s`."""
    mag_raw_ut: np.ndarray
    """Recent raw magnetometer readings, N×3 (read-only)."""
    link: Mapping[str, Any]
    events: tuple[Event, ...]
    """The most recent events (newest last)."""
    errors_total: int
    last_error: str | None
    calibration: CalibrationView
    replay: Mapping[str, Any] | None
    """position_s, duration_s, fraction, speed (None: max), paused, waiting_for_page, at_end, file (its
    name), note and markers (a tuple of Marker) — when the source is a recording."""
    recording: str | None
    """The file being recorded to, or None (`recording_view` has its figures)."""
    mag_points_ut: np.ndarray
    """The live calibrator's active raw points, N×3 (what the fit uses)."""
    notices: tuple[Notice, ...] = ()
    """The most recent notices (at most NOTICES_KEPT), oldest first."""
    recording_view: RecordingView | None = None
    """Elapsed time, size and markers of the recording in progress (None: not recording)."""
    reader_alive: bool = True
    handled_host_t_s: float | None = None
    """When the newest sample was decoded and fused (host monotonic s); see `behind_s`."""
    angle_history: np.ndarray = field(default_factory=lambda: _no_angle_history())  # defined further down
    """Every algorithm's angles over the chart window (read-only): rows of ANGLE_HISTORY_COLUMNS — the chart
    time t_s (s, as `chart`'s) then roll, pitch, yaw in degrees per ANGLE_HISTORY_ALGORITHMS name (NaN where
    it gave none), oldest first, row for row with `chart`."""

    @property
    def behind_s(self) -> float:
        """How long after it was read the newest sample was handled, s: above a second or so, this machine
        cannot keep up with the boards and the page shows the past."""
        latest = self.latest_sample
        if self.handled_host_t_s is None or latest is None or latest.host_t_s is None:
            return 0.0
        return self.handled_host_t_s - latest.host_t_s

    @property
    def sample_host_t_s(self) -> float | None:
        """When the newest fused sample reached this computer (as `PoseSnapshot.sample_host_t_s`)."""
        return None if self.latest_sample is None else self.latest_sample.host_t_s
    mag_check: MagCheckView | None = None
    """The live validity check of the magnetic calibration in use (None: none in use, or calibrating)."""
    mag_history: BoardHistory | None = None
    """This board's saved magnetic calibrations and their drift (None before the board is known)."""
    mag_change: HardIronChange | None = None
    """How far V of the calibration in use moved from the last saved one (None: nothing to compare)."""
    """False once the reader thread has ended (stopped, or failed: the status then says why)."""


RELOCK_HARD_IRON_UT = 0.8
"""A hard-iron change (µT) beyond which the fusion re-locks to the field (MotionCal resets its filter there)."""

CALIBRATION_COMMANDS = {
    "mag_start": "start", "mag_stop": "stop", "mag_reset": "reset", "mag_accept": "accept", "mag_save": "save",
    "accel_start": "accel_start", "accel_skip": "accel_skip", "accel_cancel": "accel_cancel",
    "accel_accept": "accel_accept", "gyro_start": "gyro_start", "gyro_accept": "gyro_accept",
}
"""Pipeline commands that go straight to the CalibrationSession method named."""

SAVED_NOTICES = {
    "mag_save": "Calibration saved to {path}",
    "accel_accept": "Accelerometer calibration saved to {path}",
    "gyro_accept": "Gyro offset saved to {path}",
}
"""Calibration commands that write a file, and the notice saying where."""

COMMAND_TITLES = {
    "select_algorithm": "switch the fusion algorithm", "select_frame": "switch the frame",
    "connect": "connect", "disconnect": "disconnect",
    "mag_start": "start the magnetic calibration", "mag_stop": "stop the magnetic calibration",
    "mag_reset": "reset the magnetic calibration", "mag_accept": "accept the magnetic calibration",
    "mag_save": "save the calibration", "mag_send": "send the calibration to the board",
    "mag_expected": "set the expected magnetic field",
    "mag_use_anyway": "use the calibration anyway",
    "accel_start": "start the accelerometer capture", "accel_skip": "skip the pose",
    "accel_cancel": "cancel the accelerometer capture", "accel_accept": "save the accelerometer calibration",
    "accel_board_capture": "capture the pose on the board",
    "gyro_start": "start the gyro offset measurement", "gyro_accept": "save the gyro offset",
    "replay_pause": "pause the replay", "replay_play": "play the replay", "replay_speed": "change the replay speed",
    "replay_seek": "move in the replay", "replay_open": "open the recording",
    "replay_page_connected": "start the replay",
    "record_start": "start the recording", "record_stop": "stop the recording", "record_mark": "add the marker",
    "write": "write to the board",
}
"""What each command does, in words that fit "Could not …"."""


def command_title(name: str) -> str:
    """The command in human terms, as in "Could not <title>"."""
    return COMMAND_TITLES.get(name, f"run the command {name!r}")


class Listener:
    """Receives everything the reader thread sees. Methods run on the reader thread: keep them quick.

    A listener that raises is unsubscribed (and asked to stop); the page is told. Stopping is
    `request_stop()` (never blocks; called once the reader has delivered its last item) then
    `join(deadline)`; a listener that only has `stop()` is stopped in `join`.
    """

    label = ""
    """What it is, for people ("The recording"); empty: its class name is used."""

    def on_raw(self, host_t_s: float, chunk: bytes) -> None: ...

    def on_sample(self, sample: Sample, orientations: Mapping[str, Orientation]) -> None: ...

    def on_event(self, item: BoardInfo | Event | DecodeError) -> None: ...

    def request_stop(self) -> None:
        """Begins finishing (flushing, closing) without blocking."""

    def join(self, deadline_monotonic_s: float) -> bool:
        """Finishes by the deadline if it can; True when done. The default calls `stop()`."""
        self.stop()
        return True

    def stop(self) -> None: ...


def listener_label(listener: Any) -> str:
    return getattr(listener, "label", "") or f"The listener {type(listener).__name__}"


class Pipeline:
    """Owns the reader thread for one device at a time."""

    def __init__(self, params: PipelineParams = PipelineParams(), algorithm: str = "kalman9",
                 frame: str = "NED", opener: Callable[[str, str | None], Device] = Device.open,
                 recording_opener: Callable[[Path], BinaryIO] = lambda path: open(path, "xb")) -> None:
        self.params = params
        self.opener = opener
        self.recording_opener = recording_opener
        """Opens a recording file for writing; the default refuses to overwrite an existing file."""
        self._commands: queue.Queue[Command] = queue.Queue()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listeners: tuple[Listener, ...] = ()
        """Replaced, never changed in place: the reader iterates it while other threads (un)subscribe."""
        self._retired: list[Listener] = []
        """Listeners taken off (failed, or a recording still closing) that `join` must still finish."""
        self._notices: list[Notice] = []
        self._notice_id = 0
        self._decoder_fault_noticed = False
        self._device: Device | None = None
        self._url: str | None = None
        self._dialect_request: str | None = None
        self._status = "idle"
        self._algorithm = fusion.canonical_algorithm(algorithm)
        self._frame = frame
        self._estimators: dict[str, Any] = {}
        self._build_estimators()
        rows = int(params.chart_window_s * params.max_rate_hz)
        self._chart = RingBuffer(rows, len(CHART_COLUMNS))
        self._angles = RingBuffer(rows, len(ANGLE_HISTORY_COLUMNS))
        """Every algorithm's angles, appended and cleared with `_chart`: its rows are the chart's, one for one."""
        self._chart_decoder: object | None = None
        """The decoder whose clock `_chart_offset_s` was anchored for (a seek brings a new one, its clock at 0)."""
        self._chart_offset_s = 0.0
        """Added to a sample's clock for the chart's time column: the replay position its decoder started at."""
        self._chart_anchor_clock_s = math.inf
        """The clock of the sample the offset was anchored at (a lower one is a restarted clock)."""
        self._mag_raw = RingBuffer(params.mag_points, 3)
        self._history = RingBuffer(max(1, int(params.evaluation_window_s * params.evaluation_rate_hz)), 14)
        self._board: BoardInfo | None = None
        self._latest: Sample | None = None
        self._handled_host_t_s: float | None = None
        self._shed_total = 0  # samples dropped unfused because this machine could not keep up
        self._orientations: dict[str, Orientation] = {}
        self._events: list[Event] = []
        self._samples_total = 0
        self._errors_total = 0
        self._last_error: str | None = None
        self._rate = _RateMeter()
        self._throughput = _ThroughputMeter()
        self._cal = CalibrationSession(params.calibration_dir)
        self._check = LiveCheck(params.live_check)
        self._mag_history: BoardHistory | None = None
        self._recorder: RecordingListener | None = None
        self._page_seen = False
        """A page has connected: a replay that waits for one (`wait=page`) plays as soon as it opens."""
        self._reconnects = 0
        self._identity: tuple[int, int | None, str | None] | None = None
        """USB VID/PID/serial of the board once opened, to find it again after a replug."""
        self.finished = threading.Event()
        """Set when a finite source (a replay) has ended."""

    # ----------------------------------------------------------------- public API (any thread)

    def start(self, url: str, dialect: str | None = None) -> None:
        """Starts the reader thread on `url`; opening errors are reported in the status, not raised."""
        if self._thread is not None:
            raise RuntimeError("pipeline already started")
        self._url, self._dialect_request = url, dialect
        self._thread = threading.Thread(target=self._run, name="studio-reader", daemon=True)
        self._thread.start()

    def request_stop(self) -> None:
        """Asks the reader thread, the listeners and the recorder to finish; never blocks.

        The reader asks the listeners itself once it has delivered its last item, so every listener
        sees the same stream up to its end; when no reader runs, they are asked here.
        """
        self._stop.set()
        if not self._reader_running():
            self._request_listeners_stop()

    def join(self, deadline_monotonic_s: float) -> bool:
        """Waits at most until the monotonic deadline for the reader and every listener; True when all ended.

        A reader still stuck at the deadline (a read or a command that hangs) does not keep the files
        open: the listeners are asked to finish anyway.
        """
        if self._thread is not None:
            self._thread.join(max(0.0, deadline_monotonic_s - time.monotonic()))
        done = not self._reader_running()
        if not done:
            self._request_listeners_stop()
        with self._lock:
            listeners = list(self._listeners) + self._retired
        for listener in listeners:
            done = self._join_listener(listener, deadline_monotonic_s) and done
        if done:
            with self._lock:
                self._recorder = None
                self._retired.clear()
        return done

    def stop(self, timeout_s: float = 3.0) -> bool:
        """`request_stop()` then `join()` within `timeout_s`; True when everything ended in time."""
        self.request_stop()
        return self.join(time.monotonic() + timeout_s)

    def post(self, command: Command) -> None:
        """Queues a command for the reader thread (thread-safe, never blocks)."""
        self._commands.put(command)

    def page_connected(self) -> None:
        """Tells the pipeline a page connected (web.app calls it per client): a waiting replay starts."""
        self.post(Command("replay_page_connected"))

    def subscribe(self, listener: Listener) -> None:
        with self._lock:
            self._listeners = (*self._listeners, listener)

    def unsubscribe(self, listener: Listener) -> None:
        with self._lock:
            self._listeners = tuple(item for item in self._listeners if item is not listener)

    def history(self, last: int | None = None):
        """The raw evaluation history (the newest `last` samples, or all) as `SessionArrays` (a copy)."""
        from studio.analysis.session import SessionArrays

        with self._lock:
            h = self._history.view() if last is None else self._history.tail(last)
        return SessionArrays(h[:, 0], h[:, 1], h[:, 2], h[:, 3:6], h[:, 6:9], h[:, 9:12], h[:, 12], h[:, 13])

    def pose_snapshot(self) -> PoseSnapshot:
        """The current orientations only: what a pose refresh needs, at a fraction of `snapshot()`'s cost."""
        with self._lock:
            return PoseSnapshot(time.monotonic(), self._algorithm, self._frame, dict(self._orientations),
                                self._samples_total, None if self._latest is None else self._latest.host_t_s)

    def snapshot(self) -> StudioSnapshot:
        with self._lock:
            device = self._device
            return StudioSnapshot(
                host_t_s=time.monotonic(),
                status=self._status,
                device_url=self._url,
                dialect=device.dialect if device else None,
                board=self._board,
                algorithm=self._algorithm,
                frame=self._frame,
                algorithms=tuple(self._estimators),
                samples_total=self._samples_total,
                rate_hz=self._rate.rate_hz(),
                latest_sample=self._latest,
                orientations=dict(self._orientations),
                chart=self._chart.view(),
                angle_history=self._angles.view(),
                mag_raw_ut=self._mag_raw.view(),
                link={**(device.stats() if device else {}), "reconnects": self._reconnects,
                      "not_fused": self._shed_total, **self._throughput.rates(), **self._rate.jitter()},
                events=tuple(self._events[-20:]),
                errors_total=self._errors_total,
                last_error=self._last_error,
                calibration=self._cal.view(),
                recording=str(self._recorder.path) if self._recorder else None,
                recording_view=self._recorder.view() if self._recorder else None,
                replay=_replay_state(device.transport) if device is not None else None,
                mag_points_ut=self._cal.calibrator.points(),
                mag_check=self._check.view,
                mag_history=self._mag_history,
                mag_change=self._mag_change(),
                notices=tuple(self._notices),
                reader_alive=self._thread is None or self._thread.is_alive(),
                handled_host_t_s=self._handled_host_t_s,
            )

    # ----------------------------------------------------------------- notices and stopping (any thread)

    def _notify(self, level: str, text: str) -> None:
        with self._lock:
            self._notice_id += 1
            self._notices.append(Notice(self._notice_id, level, text, time.monotonic()))
            del self._notices[:-NOTICES_KEPT]

    def _reader_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _request_listeners_stop(self) -> None:
        with self._lock:
            listeners = list(self._listeners) + self._retired
        for listener in listeners:
            request = getattr(listener, "request_stop", None)
            if request is None:
                continue
            try:
                request()
            except Exception:  # one listener failing to stop must not keep the others open
                log.exception("%s could not be asked to stop", listener_label(listener))

    @staticmethod
    def _join_listener(listener: Any, deadline_monotonic_s: float) -> bool:
        try:
            join = getattr(listener, "join", None)
            if join is not None:
                return bool(join(deadline_monotonic_s))
            listener.stop()  # a listener without the two-step protocol
            return True
        except Exception:
            log.exception("%s failed while stopping", listener_label(listener))
            return True

    # ----------------------------------------------------------------- reader thread

    def _set_status(self, text: str) -> None:
        with self._lock:
            self._status = text
        log.info("%s", text)

    def _build_estimators(self) -> None:
        self._estimators = {name: fusion.make_estimator(name, self._frame) for name in fusion.ALGORITHMS}
        self._fusion_hard_iron_ut: tuple[float, float, float] | None = None
        """Hard iron of the magnetic calibration the estimators last locked to (None: raw readings)."""

    def _reset_estimators(self) -> None:
        for estimator in self._estimators.values():
            estimator.reset()
        self._fusion_hard_iron_ut = None

    def _magnetic_calibration_moved(self) -> bool:
        """True when the magnetic calibration in use appears, goes, or moves its hard iron by more than
        MotionCal's 0.8 µT: the moments the fusion must re-lock to the field it now sees."""
        mag = self._cal.magnetic
        v = mag.hard_iron_ut if mag is not None and mag.is_calibrated else None
        last = self._fusion_hard_iron_ut
        if v is None and last is None:
            return False
        if v is not None and last is not None and math.dist(v, last) <= RELOCK_HARD_IRON_UT:
            return False
        self._fusion_hard_iron_ut = v
        return True

    def _open(self) -> bool:
        assert self._url is not None
        try:
            device = self._open_same_board()
        except Exception as exc:  # a bad URL or dialect, or an opener bug, is not fatal: say why and retry
            if not isinstance(exc, (TransportError, ValueError, ImportError, OSError)):
                log.exception("opening %s failed", self._url)
            self._set_status(f"cannot open {self._url}: {exc}")
            with self._lock:
                self._last_error = str(exc)
            return False
        device.taps.append(self._tap)
        if self._page_seen and hasattr(device.transport, "page_connected"):
            device.transport.page_connected()  # the page came before the replay was open
        info = device.transport.info
        if info.vid is not None:
            self._identity = (info.vid, info.pid, info.serial_number)
        with self._lock:
            self._device = device
        self._decoder_fault_noticed = False
        self._set_status(f"waiting for data on {self._url}")
        state = "reconnected" if self._reconnects else "open"
        self._handle(Event("link", fields={"state": state, "url": self._url, "dialect": device.dialect}))
        return True

    def _open_same_board(self) -> Device:
        """Opens the URL; when it is gone, the same USB board (VID/PID/serial) wherever it reappeared."""
        try:
            return self.opener(self._url, self._dialect_request)
        except TransportError:
            if self._identity is None:
                raise
            from studio.transports.serial import same_board_url

            moved = same_board_url(self._url, *self._identity)
            if moved is None or moved == self._url:
                raise
            log.info("board %04x:%04x reappeared at %s", self._identity[0], self._identity[1], moved)
            return self.opener(moved, self._dialect_request)

    def _close_device(self) -> None:
        with self._lock:
            device, self._device = self._device, None
        if device is not None:
            try:
                device.close()
            except Exception:  # closing a dead link may fail; it is gone either way
                pass

    def _run(self) -> None:
        try:
            self._read_loop()
        except BaseException as exc:  # noqa: BLE001 - whatever ends the thread, the page must say so
            log.exception("the reader thread failed")
            text = reason(exc, ())
            self._set_status(f"stopped: the reader failed: {text}")
            self._notify("error", f"The studio stopped reading {self._url or 'the board'}: {text}. "
                                  "Restart the studio to read again.")
        finally:
            self._close_device()
            self._request_listeners_stop()  # after the last item delivered: every listener ends at the same point

    def _read_loop(self) -> None:
        """Reads, decodes and fuses until stopped: commands are taken between short slices of work.

        What a read brings waits in `pending` and is worked through `command_interval_s` at a time; in
        between, commands run and the link is read again (without waiting while work is pending). So
        the recording gets every byte when it arrives, and Stop and Record are heard, even on a machine
        too slow to fuse every board: there the oldest samples are shed (`_shed`) and counted.
        """
        backoff = self.params.reconnect_initial_s
        pending: collections.deque = collections.deque()
        pending_from: Device | None = None
        while not self._stop.is_set():
            self._drain_commands()
            if self._device is not pending_from:
                pending.clear()  # connected elsewhere or disconnected: what is left belongs to the old link
            if self._url is None:
                self._stop.wait(self.params.poll_timeout_s)
                continue
            if self._device is None:
                if not self._open():
                    self._stop.wait(backoff)
                    backoff = min(backoff * 2, self.params.reconnect_max_s)
                    continue
                backoff = self.params.reconnect_initial_s
            pending_from = self._device
            try:
                pending.extend(self._device.poll(0.0 if pending else self.params.poll_timeout_s,
                                                 self.params.read_max_bytes))
            except EndOfStream as exc:
                self._work_through(pending)  # the end of a recording comes after its last samples
                self._close_device()
                with self._lock:
                    self._url = None
                self._set_status(f"finished: {exc}")
                self.finished.set()
                continue
            except TransportClosed as exc:
                self._work_through(pending)
                self._close_device()
                self._link_lost(str(exc))
                continue
            except Exception as exc:  # a failing transport must not kill the studio
                log.exception("read failed")
                self._work_through(pending)
                self._close_device()
                self._link_lost(f"read failed: {exc}")
                continue
            self._shed(pending)
            self._work_through(pending, time.monotonic() + self.params.command_interval_s)
            if self._device is not None:
                stats = self._device.stats()
                with self._lock:
                    self._throughput.tick(time.monotonic(), stats.get("bytes", 0), stats.get("messages", 0))

    def _work_through(self, pending: collections.deque, until_s: float = math.inf) -> None:
        """Handles pending items, oldest first, until `until_s` (host monotonic) or a stop request."""
        while pending and not self._stop.is_set():  # a backlog must not hold up a bounded stop
            self._handle(pending.popleft())
            if time.monotonic() >= until_s:
                return

    def _shed(self, pending: collections.deque) -> None:
        """Drops samples read more than `max_behind_s` ago, unfused: the page must not drift ever further
        into the past. Events and board information are always handled; the recording has everything."""
        oldest_s = time.monotonic() - self.params.max_behind_s
        shed = 0
        while pending and isinstance(pending[0], Sample) and pending[0].host_t_s is not None \
                and pending[0].host_t_s < oldest_s:
            pending.popleft()
            shed += 1
        if not shed:
            return
        with self._lock:
            first = self._shed_total == 0
            self._shed_total += shed
        if first:
            self._notify("warning", f"This computer cannot keep up with {self._url}: samples more than "
                                    f"{self.params.max_behind_s:.0f} s old are dropped unfused and undrawn "
                                    "(counted under the link's \"not fused\"; a recording keeps them all). "
                                    "Fewer boards, or a lower rate, would help.")

    def _replay_command(self, command: Command) -> None:
        transport = self._device.transport if self._device is not None else None
        if command.name == "replay_page_connected":
            self._page_seen = True
            if transport is not None and hasattr(transport, "page_connected"):
                transport.page_connected()
            return  # a live board has nothing to start: not an error
        if transport is None or not hasattr(transport, "seek"):
            raise ValueError("the source is not a recording")
        if command.name == "replay_pause":
            transport.pause(True)
        elif command.name == "replay_play":
            if transport.at_end:  # Play at the end plays it again, rather than nothing
                self._replay_moved(lambda: transport.seek(0.0))
            transport.pause(False)
        elif command.name == "replay_speed":
            speed = command.args.get("speed")
            transport.set_speed(None if speed in (None, "max") else float(speed))
        elif "at_s" in command.args:
            at_s = float(command.args["at_s"])
            if not 0.0 <= at_s <= transport.duration_s:
                raise ValueError(f"seek time must be between 0 and {transport.duration_s:.1f} s")
            self._replay_moved(lambda: transport.seek_s(at_s))
        else:
            fraction = float(command.args["fraction"])
            if not 0.0 <= fraction <= 1.0:
                raise ValueError("seek position must be between 0 and 1")
            self._replay_moved(lambda: transport.seek(fraction))

    def _replay_moved(self, move: Callable[[], None]) -> None:
        """Moves the replay; decoding, calibration and fusion run again from the raw bytes at the new position."""
        from studio.device import decoder_for

        transport = self._device.transport
        move()
        self._device.decoder = decoder_for(self._dialect_request, transport)
        with self._lock:
            self._reset_estimators()
            self._clear_chart_windows()
            self._orientations.clear()

    def _open_replay(self, name: str) -> None:
        """Replays `name` from the recordings folder in place of the current source (checked: see session_list)."""
        path = recording_in(self.params.recordings_dir, name)
        if self._recorder is not None:
            raise ValueError(f"recording to {self._recorder.path}; stop the recording first")
        self._execute(Command("connect", {"url": f"replay://{path.resolve()}?speed=1&hold=1"}))
        self._notify("info", f"Replaying {path.name}")

    def _start_recording(self, name: str, note: str) -> None:
        if self._recorder is not None:
            raise ValueError(f"already recording to {self._recorder.path}")
        if len(note) > NOTE_MAX_CHARS:
            raise ValueError(f"the note has {len(note)} characters; the limit is {NOTE_MAX_CHARS}")
        path = recording_path(self.params.recordings_dir, name)
        if path.exists():
            raise ValueError(f"{path} exists; choose another name")
        folder = path.parent
        if folder.exists() and not folder.is_dir():
            # mkdir would say "File exists", which reads as if the folder were there
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(folder))
        folder.mkdir(parents=True, exist_ok=True)
        import studio

        header = {"device": self._url, "dialect": self._device.dialect_name() if self._device else None,
                  "studio_version": studio.__version__, "notes": note,
                  "board": self._board.to_json() if self._board else None,
                  "calibration": _calibration_json(self._cal.view()),
                  "magnetic_check": self._check.view.to_json() if self._check.view is not None else None}
        recorder = RecordingListener(path, header, opener=self.recording_opener, on_failure=self._recording_failed)
        with self._lock:
            self._recorder = recorder
            self._listeners = (*self._listeners, recorder)
        self._notify("info", f"Recording started to {path}")

    def _stop_recording(self) -> None:
        with self._lock:
            recorder = self._recorder
            self._listeners = tuple(item for item in self._listeners if item is not recorder)
        if recorder is None:
            return
        recorder.request_stop()
        closed = recorder.join(time.monotonic() + RECORD_STOP_WAIT_S)
        with self._lock:
            self._recorder = None
            if not closed:
                self._retired.append(recorder)
        if recorder.error is not None:
            return  # the failure has its own notice
        if closed:
            self._notify("info", f"Recording stopped: {recorder.path}, {recorder.file_bytes()} bytes")
        else:
            self._notify("warning", f"Recording stopped: {recorder.path} is still being written to the disk")

    def _recording_failed(self, recorder: "RecordingListener", exc: BaseException) -> None:
        """Called on the recorder's thread once a write failed and the file is closed."""
        with self._lock:
            self._listeners = tuple(item for item in self._listeners if item is not recorder)
            was_current = self._recorder is recorder
            if was_current:
                self._recorder = None
        size = recorder.file_bytes()
        kept = f"{size_text(size)} recorded so far are kept in {recorder.path}" if size else \
            f"nothing could be kept in {recorder.path}"
        # a disk's own error ("the disk is full") says it all; anything else is a bug: name it
        self._notify("error", f"Recording stopped: {reason(exc, (), name_class=not isinstance(exc, OSError))}; {kept}")

    def _link_lost(self, reason: str) -> None:
        with self._lock:
            self._reconnects += 1
        self._set_status(f"reconnecting to {self._url}… ({reason})")
        self._handle(Event("link", fields={"state": "lost", "reason": reason, "url": self._url}))

    def _tap(self, host_t_s: float, chunk: bytes) -> None:
        self._deliver("on_raw", host_t_s, chunk)

    def _deliver(self, method: str, *args: Any) -> None:
        for listener in self._listeners:
            try:
                getattr(listener, method)(*args)
            except Exception as exc:  # one broken listener must not take the reader (or the others) down
                self._listener_failed(listener, exc)

    def _listener_failed(self, listener: Any, exc: Exception) -> None:
        log.exception("%s failed and was unsubscribed", listener_label(listener))
        with self._lock:
            self._listeners = tuple(item for item in self._listeners if item is not listener)
            self._retired.append(listener)
            if self._recorder is listener:
                self._recorder = None
        request = getattr(listener, "request_stop", None)
        if request is not None:
            try:
                request()
            except Exception:
                log.exception("%s could not be asked to stop", listener_label(listener))
        self._notify("error", f"{listener_label(listener)} failed and was stopped: {reason(exc, ())}. "
                              "Streaming goes on without it.")

    def _handle(self, item) -> None:
        if isinstance(item, Sample):
            self._handle_sample(item)
            return
        if isinstance(item, DecodeError):
            with self._lock:
                self._errors_total += 1
                self._last_error = item.detail
            if item.code == RECORDING_DAMAGE and (notice := self._device.take_damage_notice()):
                self._notify("warning", notice)  # a replay's container damage: said once, counted in the errors
            elif item.code == DECODER_FAULT and not self._decoder_fault_noticed:
                # once per connection: a bug that fails on every chunk would push every other notice out
                self._decoder_fault_noticed = True
                self._notify("warning", f"Decoding hit a bug: {item.detail}. Decoding goes on from the next "
                                        "bytes; further failures are counted in the errors.")
        elif isinstance(item, BoardInfo):
            # the link names boards that do not name themselves (USB serial, VID/PID and port, sim profile)
            link = getattr(getattr(self._device, "transport", None), "info", None)
            with self._lock:
                self._board = item
                self._cal.on_board(item, link)
            self._load_mag_history()
        elif isinstance(item, Event):
            with self._lock:
                self._events.append(item)
                del self._events[:-100]
                self._cal.on_event(item)
        self._deliver("on_event", item)

    def _handle_sample(self, raw: Sample) -> None:
        with self._lock:
            sample = self._cal.apply(raw)
            relock = self._magnetic_calibration_moved()
        orientations: dict[str, Orientation] = {}
        for name, estimator in self._estimators.items():
            if relock:
                estimator.magnetic_calibration_changed()
            result = estimator.update(sample)
            if result is not None:
                orientations[name] = result
        if raw.quat_wxyz is not None:
            orientations[BOARD_FUSION] = _board_orientation(raw, self._board)
        selected = orientations.get(self._algorithm)
        row = _chart_row(sample, raw, selected, self._chart_time_offset_s(sample))
        angles = _angle_row(row[0], orientations)
        with self._lock:
            if self._samples_total == 0:
                self._status = f"streaming from {self._url}"
            self._samples_total += 1
            self._latest = sample
            self._handled_host_t_s = time.monotonic()
            self._orientations.update(orientations)
            self._chart.append(row)
            self._angles.append(angles)
            self._history.append(_history_row(raw))
            if raw.mag_ut is not None:
                self._mag_raw.append(raw.mag_ut)
            self._rate.tick(sample.host_t_s if sample.host_t_s is not None else time.monotonic(), sample.t_s)
        self._check_calibration(sample.host_t_s if sample.host_t_s is not None else time.monotonic())
        self._deliver("on_sample", sample, orientations)

    def _clear_chart_windows(self) -> None:
        """Empties the chart window and the angle history together (under the lock): they stay row for row."""
        self._chart.clear()
        self._angles.clear()

    def _chart_time_offset_s(self, sample: Sample) -> float:
        """The chart time offset for `sample`, anchored again whenever the device's decoder changes (a seek, a connect)."""
        decoder = getattr(self._device, "decoder", None)  # a scripted test device has none
        clock_s = _sample_clock_s(sample)
        # Samples decoded before a seek may still be waiting: the first one from the new decoder shows
        # itself by a clock below the anchor's (it starts again at 0), and moves the anchor to itself.
        if decoder is not self._chart_decoder or clock_s < self._chart_anchor_clock_s:
            self._chart_decoder = decoder
            self._chart_anchor_clock_s = clock_s
            transport = getattr(self._device, "transport", None)
            position = getattr(transport, "position_s", None) if hasattr(transport, "seek") else None
            self._chart_offset_s = chart_offset_s(position, clock_s)
        return self._chart_offset_s

    def _check_calibration(self, now_s: float) -> None:
        """Once a second: does the magnetic calibration in use fit the newest raw readings?"""
        if not self._check.due(now_s):
            return
        with self._lock:
            if self._cal.running:  # while fitting, the calibrator's own figures speak for the data
                self._check.reset()
                self._check.due(now_s)
                return
            cal = self._cal.magnetic
            newest = self._history.tail(self.params.live_check.points)
        self._check.run(cal, newest[:, 9:12], newest[:, 3:6], now_s)

    def _load_mag_history(self) -> None:
        """Reads this board's saved calibrations (when the board says who it is, and after each save)."""
        from studio.calibration.history import board_history

        key = self._cal.board_key
        if key is None:
            return
        try:
            history, error = board_history(key, self._cal.store_dir)
        except OSError as exc:  # an unreadable store must not stop streaming: say so
            history, error = None, reason(exc)
        if error:
            self._notify("warning", f"Could not read the calibration history of {key}: {error}")
        with self._lock:
            self._mag_history = history

    def _mag_change(self):
        """Called under the lock by snapshot(): V of the calibration in use against the last saved one."""
        from studio.calibration.history import previous_change

        mag, history = self._cal.magnetic, self._mag_history
        if mag is None or not mag.is_calibrated or history is None:
            return None
        return previous_change(history.calibrations, new=mag)

    def _drain_commands(self) -> None:
        while True:
            try:
                command = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                self._execute(command)
            except Exception as exc:  # no command may end the reader: say why it failed, stream on
                self._command_failed(command, exc)

    def _command_failed(self, command: Command, exc: Exception) -> None:
        if isinstance(exc, EXPECTED_ERRORS):
            log.warning("command %s rejected: %s", command.name, exc)
        else:
            log.exception("command %s failed", command.name)
        with self._lock:
            self._last_error = f"{command.name}: {exc}"
        self._notify("error", f"Could not {command_title(command.name)}: {reason(exc, (ValueError, TransportError))}")

    def _execute(self, command: Command) -> None:
        if command.name == "select_algorithm":
            requested = str(command.args["name"])
            name = BOARD_FUSION if requested == BOARD_FUSION else fusion.canonical_algorithm(requested)
            with self._lock:
                self._algorithm = name
                self._clear_chart_windows()
        elif command.name == "select_frame":
            frame = str(command.args["frame"])
            if frame not in fusion.FRAMES:
                raise ValueError(f"unknown frame {frame!r}")
            with self._lock:
                self._frame = frame
                self._build_estimators()
                self._orientations.clear()
                self._clear_chart_windows()
        elif command.name == "connect":
            self._close_device()
            with self._lock:
                self._url = str(command.args["url"])
                self._dialect_request = command.args.get("dialect")
                self._board = None
                self._samples_total = 0
                self._handled_host_t_s = None
                self._shed_total = 0
                self._clear_chart_windows()
                self._mag_raw.clear()
                self._history.clear()
                # the expected earth field belongs to the place, not the board: it stays
                self._cal = CalibrationSession(self.params.calibration_dir, expected_field=self._cal.expected_field)
                self._check.reset()
                self._mag_history = None
                self._reset_estimators()
        elif command.name == "disconnect":
            self._close_device()
            with self._lock:
                self._url = None
            self._set_status("disconnected")
        elif command.name in CALIBRATION_COMMANDS:
            with self._lock:
                result = getattr(self._cal, CALIBRATION_COMMANDS[command.name])()
            if command.name in SAVED_NOTICES and result is not None:
                self._notify("info", SAVED_NOTICES[command.name].format(path=result))
                self._load_mag_history()
            if command.name == "mag_start":
                self._check.reset()
        elif command.name == "mag_use_anyway":
            self._check.use_anyway()
            self._notify("warning", "The calibration stays in use although it does not fit the readings.")
        elif command.name == "mag_expected":
            from studio.calibration.earthfield import expected_field_from_args

            expected = expected_field_from_args(command.args)  # ValueError in plain words
            with self._lock:
                self._cal.set_expected_field(expected)
        elif command.name == "accel_board_capture":
            if self._device is None or self._device.dialect_name() != "nxp":
                raise ValueError("capturing on the board needs an NXP Sensor Fusion board")
            with self._lock:
                data = self._cal.board_capture_command()
            self._device.write(data)
        elif command.name == "mag_send":
            if self._device is None:
                raise ValueError("no device connected")
            with self._lock:
                data = self._cal.send_bytes(self._device.dialect_name(), self._device.inner_decoder)
            self._device.write(data)
        elif command.name in ("replay_pause", "replay_play", "replay_speed", "replay_seek", "replay_page_connected"):
            self._replay_command(command)
        elif command.name == "replay_open":
            self._open_replay(str(command.args.get("name", "")))
        elif command.name == "record_start":
            self._start_recording(str(command.args.get("name", "")), str(command.args.get("note", "")))
        elif command.name == "record_stop":
            self._stop_recording()
        elif command.name == "record_mark":
            if self._recorder is None:
                raise ValueError("not recording")
            text = str(command.args.get("text", ""))
            if len(text) > MARKER_MAX_CHARS:
                raise ValueError(f"the marker has {len(text)} characters; the limit is {MARKER_MAX_CHARS}")
            marker = self._recorder.mark({"marker": text})
            self._notify("info", f"Marker {marker.number} added at {marker.at_s:.1f} s" + (f": {text}" if text else ""))
        elif command.name == "write":
            if self._device is None:
                raise ValueError("no device connected")
            self._device.write(bytes(command.args["data"]))
        else:
            raise ValueError(f"unknown command {command.name!r}")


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


def recording_path(folder: str, name: str) -> Path:
    """`folder/name.sfr` for a plain file name from the page; ValueError for anything path-like."""
    name = check_name(name.strip() or time.strftime("session-%Y%m%d-%H%M%S"))
    if not name.endswith(".sfr"):
        name += ".sfr"
    return Path(folder) / name


def _history_row(raw: Sample) -> list[float]:
    nan3 = (math.nan, math.nan, math.nan)
    return [math.nan if raw.t_s is None else raw.t_s, math.nan if raw.seq is None else float(raw.seq),
            math.nan if raw.host_t_s is None else raw.host_t_s, *(raw.accel_g or nan3), *(raw.gyro_dps or nan3),
            *(raw.mag_ut or nan3), math.nan if raw.pressure_pa is None else raw.pressure_pa,
            math.nan if raw.temperature_c is None else raw.temperature_c]


def _vectors(sample: Sample) -> list[float]:
    nan3 = (math.nan, math.nan, math.nan)
    a, g, m = sample.accel_g or nan3, sample.gyro_dps or nan3, sample.mag_ut or nan3
    return [*a, *g, *m, math.sqrt(sum(c * c for c in a)), math.sqrt(sum(c * c for c in m))]


def _chart_row(sample: Sample, raw: Sample, orientation: Orientation | None, t_offset_s: float = 0.0) -> list[float]:
    if orientation is not None:
        rpy = (orientation.roll_deg, orientation.pitch_deg, orientation.yaw_deg)
        compass = orientation.compass_deg
    else:
        rpy, compass = (math.nan, math.nan, math.nan), math.nan
    t = _sample_clock_s(sample) + t_offset_s
    host = sample.host_t_s if sample.host_t_s is not None else math.nan
    return [t, *rpy, *_vectors(sample), *_vectors(raw), compass, host]


def _sample_clock_s(sample: Sample) -> float:
    """The clock the chart's time column follows: the board's (s since its decoder's first message), else the host's."""
    return sample.t_s if sample.t_s is not None else (sample.host_t_s or math.nan)


def chart_offset_s(replay_position_s: float | None, sample_clock_s: float) -> float:
    """What to add to a fresh decoder's clock so its first sample sits at `replay_position_s` on the chart.

    A live source (no position) keeps its clock as it is. A replay's decoder restarts its board clock at
    0 after a seek; anchoring it at the recording time it started from keeps the time axis going on.
    """
    if replay_position_s is None or not math.isfinite(sample_clock_s):
        return 0.0
    return replay_position_s - sample_clock_s


BOARD_FUSION = "board"
"""The name under which a board's own on-board fusion (Sample.quat_wxyz) appears among the orientations."""

ANGLE_HISTORY_ALGORITHMS: tuple[str, ...] = (*fusion.ALGORITHMS, BOARD_FUSION)
"""Whose angles `StudioSnapshot.angle_history` keeps, in its column order: every estimator, then the board's own."""
ANGLE_HISTORY_COLUMNS: tuple[str, ...] = ("t_s", *(f"{angle}_deg:{name}" for name in ANGLE_HISTORY_ALGORITHMS
                                                   for angle in ("roll", "pitch", "yaw")))
"""Columns of `StudioSnapshot.angle_history`: the chart time, then roll/pitch/yaw (degrees) per algorithm."""
_NAN_ANGLES = (math.nan, math.nan, math.nan)


_ANGLE_HISTORY_SLOT = {name: i for i, name in enumerate(ANGLE_HISTORY_ALGORITHMS)}


def angle_history_index(algorithm: str) -> int:
    """Column of `algorithm`'s roll in `StudioSnapshot.angle_history` (pitch and yaw follow); KeyError if unknown."""
    return 1 + 3 * _ANGLE_HISTORY_SLOT[algorithm]


def _no_angle_history() -> np.ndarray:
    out = np.empty((0, len(ANGLE_HISTORY_COLUMNS)))
    out.setflags(write=False)
    return out


def _angle_row(t_s: float, orientations: Mapping[str, Orientation]) -> list[float]:
    row = [t_s]
    for name in ANGLE_HISTORY_ALGORITHMS:
        o = orientations.get(name)
        row += _NAN_ANGLES if o is None else (o.roll_deg, o.pitch_deg, o.yaw_deg)
    return row


def _board_orientation(sample: Sample, board: BoardInfo | None) -> Orientation:
    """The board's own quaternion as an Orientation in the frame the board states (NED when it says none)."""
    from studio.fusion.frames import angles_from_quat, check_frame

    try:
        frame = check_frame(board.frame) if board is not None and board.frame else "NED"
    except ValueError:
        frame = "NED"
    roll, pitch, yaw, compass = angles_from_quat(frame, sample.quat_wxyz)
    return Orientation(sample.t_s, BOARD_FUSION, frame, sample.quat_wxyz, roll, pitch, yaw, compass)


def _replay_state(transport) -> dict[str, Any] | None:
    if not hasattr(transport, "seek"):
        return None
    return {"position_s": transport.position_s, "duration_s": transport.duration_s, "fraction": transport.position,
            "speed": transport.speed, "paused": transport.paused, "at_end": transport.at_end,
            "waiting_for_page": transport.waiting_for_page, "file": transport.path.name, "note": transport.note,
            "markers": transport.markers}


def _calibration_json(view: CalibrationView) -> dict[str, Any]:
    """The calibrations in use, for a recording's header (each states its convention)."""
    return {
        "magnetic": view.magnetic.to_json() if view.magnetic is not None else None,
        "accel": view.accel.to_json() if view.accel is not None else None,
        "gyro": view.gyro.to_json() if view.gyro is not None else None,
    }


class _RateMeter:
    """Sample rate over the last ~2 s of board time (host time when the board has none)."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = window_s
        self._times: list[float] = []

    def tick(self, host_t_s: float, board_t_s: float | None) -> None:
        t = board_t_s if board_t_s is not None else host_t_s
        self._times.append(t)
        cutoff = t - self.window_s
        if self._times[0] < cutoff:
            keep = next(i for i, v in enumerate(self._times) if v >= cutoff)
            del self._times[:keep]

    def rate_hz(self) -> float:
        if len(self._times) < 2:
            return 0.0
        span = self._times[-1] - self._times[0]
        return (len(self._times) - 1) / span if span > 0 else 0.0

    def jitter(self) -> dict[str, float]:
        """Std and max of the sample period over the window, in ms (board time when the board has it)."""
        if len(self._times) < 3:
            return {"period_std_ms": 0.0, "period_max_ms": 0.0}
        periods = np.diff(np.asarray(self._times))
        return {"period_std_ms": float(periods.std() * 1e3), "period_max_ms": float(periods.max() * 1e3)}


class _ThroughputMeter:
    """Bytes and messages per second over the last ~2 s, from the decoder's running counters."""

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = window_s
        self._points: list[tuple[float, float, float]] = []

    def tick(self, host_t_s: float, total_bytes: float, total_messages: float) -> None:
        if self._points and host_t_s - self._points[-1][0] < 0.25:
            return
        self._points.append((host_t_s, total_bytes, total_messages))
        while len(self._points) > 2 and host_t_s - self._points[0][0] > self.window_s:
            self._points.pop(0)

    def rates(self) -> dict[str, float]:
        if len(self._points) < 2:
            return {"bytes_per_s": 0.0, "messages_per_s": 0.0}
        (t0, b0, m0), (t1, b1, m1) = self._points[0], self._points[-1]
        span = max(t1 - t0, 1e-9)
        return {"bytes_per_s": (b1 - b0) / span, "messages_per_s": (m1 - m0) / span}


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
