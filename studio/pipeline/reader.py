"""The reader's work, run on the pipeline's reader thread: the link to the device, the backlog of what it
read, and each decoded item calibrated, fused and handed to the windows and the listeners.

What a read brings waits in the backlog and is worked through `command_interval_s` at a time; in
between, commands run and the link is read again (without waiting while work is pending). So the
recording gets every byte when it arrives, and Stop and Record are heard, even on a machine too slow to
fuse every board: there the oldest samples are shed and counted.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from typing import Any, Callable

from firmware_protocol.errors import DecodeError
from studio import fusion
from studio.device import DECODER_FAULT, RECORDING_DAMAGE, Device
from studio.pipeline.calibration_control import CalibrationControl
from studio.pipeline.command_table import Connect, Disconnect, SelectAlgorithm, SelectFrame, Write
from studio.pipeline.estimators import BOARD_FUSION, EstimatorBank
from studio.pipeline.listeners import ListenerSet
from studio.magnetic_state import MagneticHold
from studio.pipeline.params import PipelineParams
from studio.pipeline.recorder import calibration_json
from studio.pipeline.windows import ChartWindows, ThroughputMeter
from studio.samples import BoardInfo, Event, Orientation, Sample
from studio.transports.base import EndOfStream, TransportClosed, TransportError

log = logging.getLogger(__name__)

EVENTS_KEPT = 100
"""Board events the reader keeps (a snapshot carries the newest 20)."""


class Backlog:
    """What the link brought and is not handled yet, oldest first; it belongs to the device that read it."""

    def __init__(self) -> None:
        self.pending: collections.deque = collections.deque()
        self.source: Device | None = None

    def keep_for(self, device: Device | None) -> None:
        """Drops what is left when the link changed (connected elsewhere or disconnected)."""
        if device is not self.source:
            self.pending.clear()

    def work_through(self, handle: Callable[[Any], None], stop: threading.Event, until_s: float = math.inf) -> None:
        """Handles pending items, oldest first, until `until_s` (host monotonic) or a stop request."""
        while self.pending and not stop.is_set():  # a backlog must not hold up a bounded stop
            handle(self.pending.popleft())
            if time.monotonic() >= until_s:
                return

    def shed(self, oldest_s: float) -> int:
        """Drops samples read before `oldest_s` (host monotonic), unfused; returns how many. Events and
        board information are always handled; the recording has everything."""
        pending, shed = self.pending, 0
        while pending and isinstance(pending[0], Sample) and pending[0].host_t_s is not None \
                and pending[0].host_t_s < oldest_s:
            pending.popleft()
            shed += 1
        return shed


class Reader:
    """The source being read and what was fused from it. Runs on the reader thread; its figures are read
    under the pipeline's lock (`lock`) by the snapshots.

    drain_commands(): runs the commands posted since the last call (between slices of work).
    opened(device): a device was opened (the replay control starts a replay waiting for the page).
    """

    def __init__(self, params: PipelineParams, opener: Callable[[str, str | None], Device], lock: threading.Lock,
                 stop: threading.Event, finished: threading.Event, notify: Callable[[str, str], None],
                 listeners: ListenerSet, algorithm: str, frame: str, windows: ChartWindows,
                 nxp_ready: Callable[[], bool] = lambda: True) -> None:
        self.params = params
        self.opener = opener
        self._lock = lock
        self._stop = stop
        self._finished = finished
        self._notify = notify
        self._listeners = listeners
        self.windows = windows
        self.drain_commands: Callable[[], None] = lambda: None
        self.opened: Callable[[Device], None] = lambda device: None
        self.fused: Callable[[], None] = lambda: None
        """Called on the reader thread after each sample is in the snapshot state (`Pipeline.wait_for_next_sample`)."""
        self.calibration = CalibrationControl(lock, params.calibration_dir, params.live_check, notify,
                                              lambda: self.device)
        self.algorithm = fusion.canonical_algorithm(algorithm)
        self.frame = frame
        self.magnetic_hold = MagneticHold()
        """The magnetic state the snapshots show, held against flicker (updated under the lock)."""
        self.bank = EstimatorBank(frame, nxp_ready)
        self.throughput = ThroughputMeter()
        self.device: Device | None = None
        self.url: str | None = None
        self.dialect_request: str | None = None
        self.status = "idle"
        self._awaiting_data = False
        """The link was opened and no sample came through it yet: the first one says "streaming"."""
        self._identity: tuple[int, int | None, str | None] | None = None
        """USB VID/PID/serial of the board once opened, to find it again after a replug."""
        self.reconnects = 0
        self.board: BoardInfo | None = None
        self.latest: Sample | None = None
        self.handled_host_t_s: float | None = None
        self.shed_total = 0  # samples dropped unfused because this machine could not keep up
        self.fused_to_end = False
        """The replay was read to its end and everything it gave was fused (set on the reader thread between
        slices of work): a replay is only "at the end" once its last sample is in the snapshot."""
        self._restarted = False
        """The source moved (a seek): what the backlog holds from the old position is dropped, unfused."""
        self.orientations: dict[str, Orientation] = {}
        self.events: list[Event] = []
        self.samples_total = 0
        self.errors_total = 0
        self.last_error: str | None = None
        self._decoder_fault_noticed = False

    # ----------------------------------------------------------------- the loop

    def read_loop(self) -> None:
        """Reads, decodes and fuses until stopped: commands are taken between short slices of work."""
        backoff = self.params.reconnect_initial_s
        backlog = Backlog()
        while not self._stop.is_set():
            self.drain_commands()
            backlog.keep_for(self.device)
            if self._restarted:
                self._restarted = False
                backlog.pending.clear()
            if self.url is None:
                self._stop.wait(self.params.poll_timeout_s)
                continue
            if self.device is None:
                if not self._open():
                    self._stop.wait(backoff)
                    backoff = min(backoff * 2, self.params.reconnect_max_s)
                    continue
                backoff = self.params.reconnect_initial_s
            backlog.source = self.device
            try:
                backlog.pending.extend(self.device.poll(0.0 if backlog.pending else self.params.poll_timeout_s,
                                                        self.params.read_max_bytes))
            except EndOfStream as exc:
                backlog.work_through(self.handle, self._stop)  # the end of a recording comes after its last samples
                self.close_device()
                with self._lock:
                    self.url = None
                self.set_status(f"finished: {exc}")
                self._finished.set()
                continue
            except TransportClosed as exc:
                backlog.work_through(self.handle, self._stop)
                self.close_device()
                self._link_lost(str(exc))
                continue
            except Exception as exc:  # a failing transport must not kill the studio
                log.exception("read failed")
                backlog.work_through(self.handle, self._stop)
                self.close_device()
                self._link_lost(f"read failed: {exc}")
                continue
            self._shed(backlog)
            backlog.work_through(self.handle, self._stop, time.monotonic() + self.params.command_interval_s)
            if self.device is not None:
                stats = self.device.stats()
                at_end = getattr(self.device.transport, "at_end", False)  # read here, where nothing else moves it
                with self._lock:
                    self.throughput.tick(time.monotonic(), stats.get("bytes", 0), stats.get("messages", 0))
                    self.fused_to_end = bool(at_end) and not backlog.pending

    def _shed(self, backlog: Backlog) -> None:
        """Drops samples read more than `max_behind_s` ago: the page must not drift ever further into the past."""
        shed = backlog.shed(time.monotonic() - self.params.max_behind_s)
        if not shed:
            return
        with self._lock:
            first = self.shed_total == 0
            self.shed_total += shed
        if first:
            self._notify("warning", f"This computer cannot keep up with {self.url}: samples more than "
                                    f"{self.params.max_behind_s:.0f} s old are dropped unfused and undrawn "
                                    "(counted under the link's \"not fused\"; a recording keeps them all). "
                                    "Fewer boards, or a lower rate, would help.")

    def recording_header(self, note: str) -> dict[str, Any]:
        """The header of a recording started now: the source, the board and the calibrations in use."""
        import studio

        cal = self.calibration
        session = cal.session
        return {"device": self.url, "dialect": self.device.dialect_name() if self.device else None,
                "studio_version": studio.__version__, "notes": note,
                "board": self.board.to_json() if self.board else None,
                # the key the board's calibrations are stored under: its replay loads the same ones
                "board_key": session.board_key, "board_key_source": session.board_key_source,
                "calibration": calibration_json(cal.session.view()),
                "magnetic_check": cal.check.view.to_json() if cal.check.view is not None else None}

    # ----------------------------------------------------------------- the link

    def set_status(self, text: str) -> None:
        with self._lock:
            self.status = text
        log.info("%s", text)

    def _open(self) -> bool:
        assert self.url is not None
        try:
            device = self._open_same_board()
        except Exception as exc:  # a bad URL or dialect, or an opener bug, is not fatal: say why and retry
            if not isinstance(exc, (TransportError, ValueError, ImportError, OSError)):
                log.exception("opening %s failed", self.url)
            self.set_status(f"cannot open {self.url}: {exc}")
            with self._lock:
                self.last_error = str(exc)
            return False
        device.taps.append(self._tap)
        self.opened(device)
        info = device.transport.info
        if info.vid is not None:
            self._identity = (info.vid, info.pid, info.serial_number)
        with self._lock:
            self.device = device
            self._awaiting_data = True  # every connection, not the first only: a replugged board says so too
            self._meters_restart()
            self.status = f"waiting for data on {self.url}"
        log.info("%s", self.status)
        self._decoder_fault_noticed = False
        state = "reconnected" if self.reconnects else "open"
        self.handle(Event("link", fields={"state": state, "url": self.url, "dialect": device.dialect}))
        return True

    def _open_same_board(self) -> Device:
        """Opens the URL; when it is gone, the same USB board (VID/PID/serial) wherever it reappeared."""
        try:
            return self.opener(self.url, self.dialect_request)
        except TransportError:
            if self._identity is None:
                raise
            from studio.transports.serial import same_board_url

            moved = same_board_url(self.url, *self._identity)
            if moved is None or moved == self.url:
                raise
            log.info("board %04x:%04x reappeared at %s", self._identity[0], self._identity[1], moved)
            return self.opener(moved, self.dialect_request)

    def close_device(self) -> None:
        with self._lock:
            device, self.device = self.device, None
        if device is not None:
            try:
                device.close()
            except Exception:  # closing a dead link may fail; it is gone either way
                pass

    def _meters_restart(self) -> None:
        """The link is new or gone (the caller holds the lock): the rate and the throughput start again
        from nothing rather than show what stopped arriving, or compare a new link's counters with the old's."""
        self.windows.rate.clear()
        self.throughput.clear()

    def _link_lost(self, why: str) -> None:
        with self._lock:
            self.reconnects += 1
            self._meters_restart()
        self.set_status(f"reconnecting to {self.url}… ({why})")
        self.handle(Event("link", fields={"state": "lost", "reason": why, "url": self.url}))

    def _tap(self, host_t_s: float, chunk: bytes) -> None:
        self._listeners.deliver("on_raw", host_t_s, chunk)

    # ----------------------------------------------------------------- each item

    def handle(self, item) -> None:
        if isinstance(item, Sample):
            self._handle_sample(item)
            return
        cal = self.calibration
        if isinstance(item, DecodeError):
            with self._lock:
                self.errors_total += 1
                self.last_error = item.detail
            if item.code == RECORDING_DAMAGE and (notice := self.device.take_damage_notice()):
                self._notify("warning", notice)  # a replay's container damage: said once, counted in the errors
            elif item.code == DECODER_FAULT and not self._decoder_fault_noticed:
                # once per connection: a bug that fails on every chunk would push every other notice out
                self._decoder_fault_noticed = True
                self._notify("warning", f"Decoding hit a bug: {item.detail}. Decoding goes on from the next "
                                        "bytes; further failures are counted in the errors.")
        elif isinstance(item, BoardInfo):
            # the link names boards that do not name themselves (USB serial, VID/PID and port, sim profile)
            transport = getattr(self.device, "transport", None)
            link = getattr(transport, "info", None)
            own = getattr(transport, "magnetic_calibration", None) if self.params.simulator_knows_its_iron else None
            with self._lock:
                self.board = item
                cal.session.on_board(item, link, own() if own is not None else None)
            cal.load_history()
        elif isinstance(item, Event):
            with self._lock:
                self.events.append(item)
                del self.events[:-EVENTS_KEPT]
                cal.session.on_event(item)
        self._listeners.deliver("on_event", item)

    def _handle_sample(self, raw: Sample) -> None:
        cal = self.calibration
        with self._lock:
            sample = cal.session.apply(raw)
            magnetic = cal.session.magnetic
            relock = self.bank.magnetic_calibration_moved(magnetic)
        orientations = self.bank.update(sample, raw, self.board, relock, magnetic)
        rows = self.windows.rows(sample, raw, orientations, self.algorithm, self.device)
        with self._lock:
            if self._awaiting_data:
                self._awaiting_data = False
                self.status = f"streaming from {self.url}"
            self.samples_total += 1
            self.latest = sample
            self.handled_host_t_s = time.monotonic()
            self.orientations.update(orientations)
            transport = getattr(self.device, "transport", None)
            self.windows.append(rows, sample, raw, time.monotonic(), not getattr(transport, "in_lead_in", False))
        self.fused()
        cal.check_due(sample.host_t_s if sample.host_t_s is not None else time.monotonic(), self.windows.history)
        self._listeners.deliver("on_sample", sample, orientations)

    # ----------------------------------------------------------------- commands

    def connect(self, command: Connect) -> None:
        self.close_device()
        with self._lock:
            self.url = command.url
            self.dialect_request = command.dialect
            self.board = None
            self.samples_total = 0
            self.handled_host_t_s = None
            self.shed_total = 0
            self.fused_to_end = False
            self.windows.clear()
            self.calibration.renew()
            self.bank.reset()
            self.magnetic_hold.reset()

    def disconnect(self, command: Disconnect) -> None:
        self.close_device()
        with self._lock:
            self.url = None
            self._meters_restart()
        self.set_status("disconnected")

    def write(self, command: Write) -> None:
        if self.device is None:
            raise ValueError("no device connected")
        self.device.write(command.data)

    def select_algorithm(self, command: SelectAlgorithm) -> None:
        requested = command.algorithm
        name = BOARD_FUSION if requested == BOARD_FUSION else fusion.canonical_algorithm(requested)
        with self._lock:
            self.algorithm = name
            self.windows.clear_chart()

    def select_frame(self, command: SelectFrame) -> None:
        frame = command.frame
        if frame not in fusion.FRAMES:
            raise ValueError(f"unknown frame {frame!r}")
        with self._lock:
            self.frame = frame
            self.bank.build(frame)
            self.orientations.clear()
            self.windows.clear_chart()

    def restart_fusion(self) -> None:
        """The source moved (a replay seek): fusion and the chart begin again from the new position."""
        with self._lock:
            self.bank.reset()
            self.windows.clear_chart()
            self.windows.rate.clear()  # the new position's periods say nothing against the old one's
            self.orientations.clear()
            self.fused_to_end = False
            self._restarted = True
