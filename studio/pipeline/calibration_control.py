"""The calibration side of the pipeline: the session in use, its live check and history, and its commands."""

from __future__ import annotations

import threading
from typing import Any, Callable

from studio.calibration.history import BoardHistory
from studio.calibration.live_check import LiveCheck, LiveCheckParams
from studio.calibration.session import CalibrationSession
from studio.pipeline.command_table import (BoardCapture, CalibrationStep, MagUseAnyway, SendCalibration, SetExpectedField,
                                           Step)
from studio.ring import RingBuffer
from studio.wording import reason


class CalibrationControl:
    """The CalibrationSession of the board read now, the LiveCheck of its magnetic calibration and the
    board's saved calibrations. Commands run on the reader thread; `session` is used under the lock.

    device(): the device open now, or None (commands that write to the board need one).
    """

    def __init__(self, lock: threading.Lock, calibration_dir: str | None, live_check: LiveCheckParams,
                 notify: Callable[[str, str], None], device: Callable[[], Any]) -> None:
        self._lock = lock
        self._calibration_dir = calibration_dir
        self._live_check = live_check
        self._notify = notify
        self._device = device
        self.session = CalibrationSession(calibration_dir)
        self.check = LiveCheck(live_check)
        self.mag_history: BoardHistory | None = None

    def renew(self) -> None:
        """A fresh session for a new source (the caller holds the lock)."""
        # the expected earth field belongs to the place, not the board: it stays
        self.session = CalibrationSession(self._calibration_dir, expected_field=self.session.expected_field)
        self.check.reset()
        self.mag_history = None

    def step(self, command: CalibrationStep) -> None:
        with self._lock:
            result = getattr(self.session, command.step.session_method)()
        if command.step.saved_notice is not None and result is not None:
            self._notify("info", command.step.saved_notice.format(path=result))
            self.load_history()
        if command.step is Step.MAG_START:
            self.check.reset()

    def use_anyway(self, command: MagUseAnyway) -> None:
        self.check.use_anyway()
        self._notify("warning", "The calibration stays in use although it does not fit the readings.")

    def set_expected_field(self, command: SetExpectedField) -> None:
        with self._lock:
            self.session.set_expected_field(command.expected)

    def board_capture(self, command: BoardCapture) -> None:
        device = self._device()
        if device is None or device.dialect_name() != "nxp":
            raise ValueError("capturing on the board needs an NXP Sensor Fusion board")
        with self._lock:
            data = self.session.board_capture_command()
        device.write(data)

    def send(self, command: SendCalibration) -> None:
        device = self._device()
        if device is None:
            raise ValueError("no device connected")
        with self._lock:
            data = self.session.send_bytes(device.dialect_name(), device.inner_decoder)
        device.write(data)

    def check_due(self, now_s: float, history: RingBuffer) -> None:
        """Once a second: does the magnetic calibration in use fit the newest raw readings (`history`'s rows)?"""
        if not self.check.due(now_s):
            return
        with self._lock:
            if self.session.running:  # while fitting, the calibrator's own figures speak for the data
                self.check.reset()
                self.check.due(now_s)
                return
            cal = self.session.magnetic
            newest = history.tail(self._live_check.points)
        self.check.run(cal, newest[:, 9:12], newest[:, 3:6], now_s)

    def load_history(self) -> None:
        """Reads this board's saved calibrations (when the board says who it is, and after each save)."""
        from studio.calibration.history import board_history

        key = self.session.board_key
        if key is None:
            return
        try:
            history, error = board_history(key, self.session.store_dir)
        except OSError as exc:  # an unreadable store must not stop streaming: say so
            history, error = None, reason(exc)
        if error:
            self._notify("warning", f"Could not read the calibration history of {key}: {error}")
        with self._lock:
            self.mag_history = history

    def mag_change(self):
        """Called under the lock by the snapshot: V of the calibration in use against the last saved one."""
        from studio.calibration.history import previous_change

        mag, history = self.session.magnetic, self.mag_history
        if mag is None or not mag.is_calibrated or history is None:
            return None
        return previous_change(history.calibrations, new=mag)
