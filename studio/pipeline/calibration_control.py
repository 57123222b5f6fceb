"""The calibration side of the pipeline: the session in use, its live check and history, and its commands."""

from __future__ import annotations

import threading
from typing import Any, Callable

import numpy as np

from studio.calibration.history import BoardHistory
from studio.calibration.live_check import LiveCheck, LiveCheckParams
from studio.calibration.other_board import MIN_POINTS, OtherBoardFit, fitting_calibration
from studio.calibration.session import CalibrationSession
from studio.pipeline.command_table import (BoardCapture, CalibrationStep, MagUseAnyway, SendCalibration, SetExpectedField,
                                           Step, UseOtherBoardCalibration)
from studio.ring import RingBuffer
from studio.wording import reason

OTHER_BOARD_POINTS = 400
"""Newest raw readings a stored calibration of another board is judged on (default 400)."""
OTHER_BOARD_RETRY_S = 5.0
"""How often the stored calibrations of other boards are tried while none fits, s of sample time (default 5)."""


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
        self.other_fit: OtherBoardFit | None = None
        """A stored calibration of another board that fits this board, which has none (None: none found)."""
        self._other_tried_s = -float("inf")

    def renew(self) -> None:
        """A fresh session for a new source (the caller holds the lock)."""
        # the expected earth field belongs to the place, not the board: it stays
        self.session = CalibrationSession(self._calibration_dir, expected_field=self.session.expected_field)
        self.check.reset()
        self.mag_history = None
        self.other_fit, self._other_tried_s = None, -float("inf")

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
        """Once a second: does the magnetic calibration in use fit the newest raw readings (`history`'s rows)?
        With none in use, every OTHER_BOARD_RETRY_S: does a stored calibration of another board fit them?"""
        if not self.check.due(now_s):
            return
        with self._lock:
            if self.session.running:  # while fitting, the calibrator's own figures speak for the data
                self.check.reset()
                self.check.due(now_s)
                return
            cal = self.session.magnetic
            newest = history.tail(self._live_check.points)
            key = self.session.board_key
        self.check.run(cal, newest[:, 9:12], newest[:, 3:6], now_s)
        if cal is None and key is not None and now_s - self._other_tried_s >= OTHER_BOARD_RETRY_S:
            with self._lock:
                raw = history.tail(OTHER_BOARD_POINTS)[:, 9:12]
            raw = raw[np.isfinite(raw).all(axis=1)]
            if len(raw) < MIN_POINTS:
                return  # too few readings to judge yet: the next second tries again
            self._other_tried_s = now_s
            try:
                found = fitting_calibration(raw, key, self.session.store_dir)
            except OSError:  # an unreadable store offers nothing; the board's own load says why
                found = None
            with self._lock:
                self.other_fit = found
        elif cal is not None and self.other_fit is not None:
            with self._lock:
                self.other_fit = None  # this board has a calibration in use now: nothing to offer

    def use_other_board(self, command: UseOtherBoardCalibration) -> None:
        """Puts the calibration stored for another board in use for this one (Save stores it under this key)."""
        with self._lock:
            self.session.use_other_board(command.board_key)
            self.other_fit = None
        self._notify("info", f"Using the magnetic calibration stored for {command.board_key}; "
                             "Save for this board keeps it for this one too.")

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
