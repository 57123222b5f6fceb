"""The calibration state of one connected board: what is applied to its samples, what is being fitted, what is stored.

`CalibrationSession.apply(sample)` returns the sample with the board's calibrations applied
(magnetometer `invW·(raw − V)`, accelerometer `R0ᵀ·invW·(raw − V)`, gyro `raw − offset`). The live
magnetic calibrator is fed every raw sample while a calibration runs, and `step()` is called at a
bounded rate (every `step_every` magnetometer samples) so a fit never stalls the reader thread.
Calibrations are loaded from the per-board store when the board says who it is, and saved on accept.

Board identity. The store key comes from `BoardInfo.identity(link)` (studio/samples.py): the simulator's
profile and seed for sim://, the board's own id when it reports one, else the link's USB serial number,
else its USB VID/PID and port, else the board's name only. `board_key_source` says which, in words.
Calibrations stored by earlier versions under a key several boards shared (every sim:// profile and seed,
every MotionCal or HID board by name) are not loaded for a board that now has a key of its own: that
sharing is what let one simulated phone's calibration be applied to every later simulated board. A note
says such an old file exists. Keys that already told boards apart (a native board's id) are unchanged.

Expected field. `set_expected_field` gives the live calibrator the earth's field where the board is (a
number of µT or an `ExpectedField` from the World Magnetic Model); "ready" then needs the calibration's
B within the tolerance of it. It is kept across Reset and across boards (it belongs to the place).
Sending a calibration to the board is dialect-specific: native CalWrite, the MotionCal 68-byte
packet, or NXP's save command; the board's echo confirms it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from studio.calibration import store
from studio.calibration.accel import AccelCalibration, load_accel, save_accel
from studio.calibration.earthfield import ExpectedField, as_expected_field
from studio.calibration.guided import GuidedCapture, GuidedState, Phase
from studio.calibration.gyro import GyroOffset, GyroOffsetEstimator, load_gyro, save_gyro
from studio.calibration.magcal import MagCalibrator, MagCalParams, MagCalProgress, MagCalState
from studio.calibration.magnetic import MagCalibration
from studio.samples import BoardInfo, Event, Sample

SEND_TIMEOUT_S = 5.0
"""How long to wait for the board's echo of a sent calibration before saying it did not answer."""


@dataclass(frozen=True, slots=True)
class SendStatus:
    """Where a send-to-board stands: idle, sent, confirmed, failed or unsupported."""

    state: str
    message: str
    t_host_s: float = 0.0


@dataclass(frozen=True, slots=True)
class CalibrationView:
    """The calibration part of a snapshot."""

    running: bool
    """True while the live magnetic calibration is collecting and fitting."""
    locked: bool
    """True after Accept: the accepted calibration stays in use and is not refitted."""
    progress: MagCalProgress
    magnetic: MagCalibration | None
    accel: AccelCalibration | None
    gyro: GyroOffset | None
    board_key: str | None
    send: SendStatus
    saved_to: str | None
    notes: tuple[str, ...]
    guided: GuidedState | None
    """The 12-position accelerometer capture, while one runs."""
    board_accel_cal: dict[str, Any] | None
    """An NXP board's own precision-accelerometer calibration (its last type-8 packet), when it sent one."""
    gyro_measuring: bool
    gyro_progress: float
    """Fraction of the still averaging done (0-1) while measuring the gyro offset."""
    gyro_measured: GyroOffset | None
    """The latest measurement, not yet accepted."""
    gyro_reason: str
    board_key_source: str | None = None
    """How `board_key` was chosen, in words: "board id", "USB serial number", "USB VID/PID and port",
    "simulator profile and seed" or "board name only" (None before the board said who it is). The page can
    say "Calibrations for this board are stored as KEY (from its USB serial number)"."""
    expected_field: ExpectedField | None = None
    """The expected earth field "ready" is judged by (None: not given)."""
    magnetic_origin: str | None = None
    """Where the magnetic calibration in use came from, in words: "stored", "the simulator's own iron",
    "stored for <another board>", "live fit"; None while there is none."""


class CalibrationSession:
    """Owned by the reader thread; the pipeline calls it for every sample and every command."""

    def __init__(self, store_dir: str | Path | None = None, params: MagCalParams = MagCalParams(),
                 step_every: int = 25, expected_field: ExpectedField | float | None = None) -> None:
        self.store_dir = store_dir
        if expected_field is not None:
            params = dataclasses.replace(params, expected_field=as_expected_field(expected_field))
        self.params = params
        self.step_every = step_every
        self.calibrator = MagCalibrator(params)
        self.running = False
        self.locked = False
        self.accel: AccelCalibration | None = None
        self.gyro: GyroOffset | None = None
        self.board_key: str | None = None
        self.board_key_source: str | None = None
        self.magnetic_origin: str | None = None
        self.send = SendStatus("idle", "")
        self.saved_to: str | None = None
        self.notes: list[str] = []
        self._progress = self.calibrator.progress
        self._since_step = 0
        self._expect_echo: dict[str, Any] | None = None
        self.guided: GuidedCapture | None = None
        self._guided_state: GuidedState | None = None
        self.gyro_estimator: GyroOffsetEstimator | None = None
        self.gyro_measured: GyroOffset | None = None
        self.board_frame: str | None = None
        self.board_accel_cal: dict[str, Any] | None = None
        """The NXP board's own precision-accelerometer result (its last type-8 packet)."""

    # ------------------------------------------------------------------ samples

    @property
    def magnetic(self) -> MagCalibration | None:
        return self.calibrator.calibration

    def apply(self, sample: Sample) -> Sample:
        """Feeds the live calibrator with the raw sample and returns the calibrated one."""
        if sample.mag_ut is not None and self.running and not self.locked:
            self.calibrator.add(sample.mag_ut, sample.accel_g, sample.t_s)
            self._since_step += 1
            if self._since_step >= self.step_every:
                self._since_step = 0
                self._progress = self.calibrator.step()
        if self.guided is not None and self._guided_state is not None and self._guided_state.phase is not Phase.DONE:
            self._guided_state = self.guided.add(sample)  # raw: the fit must see the uncalibrated part
        if self.gyro_estimator is not None:
            measured = self.gyro_estimator.add(sample)
            if measured is not None:
                self.gyro_measured = measured
        changes: dict[str, Any] = {}
        mag = self.magnetic
        if sample.mag_ut is not None and mag is not None and mag.is_calibrated:
            changes["mag_ut"] = mag.apply(sample.mag_ut)
        if sample.accel_g is not None and self.accel is not None:
            changes["accel_g"] = self.accel.apply(sample.accel_g)
        if sample.gyro_dps is not None and self.gyro is not None:
            changes["gyro_dps"] = self.gyro.apply(sample.gyro_dps)
        return dataclasses.replace(sample, **changes) if changes else sample

    def view(self) -> CalibrationView:
        self._check_send_timeout()
        est = self.gyro_estimator
        return CalibrationView(self.running, self.locked, self._progress, self.magnetic, self.accel, self.gyro,
                               self.board_key, self.send, self.saved_to, tuple(self.notes[-5:]),
                               self._guided_state, self.board_accel_cal, est is not None, est.progress if est else 0.0,
                               self.gyro_measured, est.reason if est else "", self.board_key_source,
                               self.params.expected_field,
                               self.magnetic_origin if self.magnetic is not None else None)

    # ------------------------------------------------------------------ board identity and store

    @property
    def expected_field(self) -> ExpectedField | None:
        return self.params.expected_field

    def set_expected_field(self, value: ExpectedField | float | None) -> None:
        """Sets the expected earth field (µT, or an ExpectedField), or clears it with None.

        ValueError for a number that is not finite or outside 15–80 µT. The live fit goes on unchanged;
        only "ready" and the figures' ✓ depend on it.
        """
        expected = as_expected_field(value)
        self.params = dataclasses.replace(self.params, expected_field=expected)
        self.calibrator.set_expected_field(expected)
        self._progress = self.calibrator.progress

    def on_board(self, board: BoardInfo, link: Any = None, known: MagCalibration | None = None) -> None:
        """Loads the board's stored calibrations the first time it says who it is.

        link: the transport's `TransportInfo` (its kind, USB serial number, VID/PID, port), which names
        the board when the board itself reports no id; None when unknown. known: the magnetic calibration
        the board is known to need (a simulated board's own iron), in use when none is stored for it.
        """
        self.board_frame = board.frame
        identity = board.identity(link)
        if identity.key == self.board_key:
            return
        key = self.board_key = identity.key
        self.board_key_source = identity.source
        mag, err = store.load_magnetic(key, self.store_dir)
        if err:
            self.notes.append(f"The stored magnetic calibration could not be read: {err}")
        if mag is not None:
            self.calibrator = MagCalibrator(self.params, initial=mag)
            self._progress = self.calibrator.progress
            self.magnetic_origin = "stored"
            self.notes.append(f"Loaded the stored magnetic calibration of {key} ({mag.created_utc}).")
        elif known is not None:
            self.calibrator = MagCalibrator(self.params, initial=known)
            self._progress = self.calibrator.progress
            self.magnetic_origin = "the simulator's own iron"
            self.notes.append("The simulated board's own hard and soft iron are in use as its magnetic calibration.")
        elif board.key != key:
            old, _ = store.load_magnetic(board.key, self.store_dir)
            if old is not None:
                self.notes.append(f"A calibration saved by an earlier version under {board.key}, a name several "
                                  "boards shared, was not loaded: it may belong to another board. Calibrate this "
                                  f"board and save it to store it as {key}.")
        self.accel, err = load_accel(key, self.store_dir)
        if err:
            self.notes.append(f"The stored accelerometer calibration could not be read: {err}")
        self.gyro, err = load_gyro(key, self.store_dir)
        if err:
            self.notes.append(f"The stored gyro offset could not be read: {err}")

    # ------------------------------------------------------------------ commands

    def start(self) -> None:
        """Starts (or restarts) the live magnetic calibration from an empty buffer."""
        self.calibrator.reset()
        self.running, self.locked = True, False
        self.magnetic_origin = "live fit"
        self._since_step = 0
        self._progress = self.calibrator.step(force=True)

    def stop(self) -> None:
        self.running = False

    def reset(self) -> None:
        """Forgets the live fit and any loaded calibration: raw magnetometer data again."""
        self.calibrator = MagCalibrator(self.params)
        self._progress = self.calibrator.progress
        self.running = self.locked = False
        self.magnetic_origin = None
        self.send = SendStatus("idle", "")

    def use_other_board(self, board_key: str) -> None:
        """Puts the magnetic calibration stored for `board_key` (another board) in use, as a stored one is."""
        mag, err = store.load_magnetic(board_key, self.store_dir)
        if mag is None or not mag.is_calibrated:
            raise ValueError(err or f"no magnetic calibration is stored for {board_key}")
        self.calibrator = MagCalibrator(self.params, initial=mag)
        self._progress = self.calibrator.progress
        self.running = self.locked = False
        self.magnetic_origin = f"stored for {board_key}"
        self.notes.append(f"Using the magnetic calibration stored for {board_key} ({mag.created_utc}).")

    def accept(self) -> None:
        """Keeps the current calibration in use: no more refits until the next start."""
        mag = self.magnetic
        if mag is None or not mag.is_calibrated:
            raise ValueError("there is no valid magnetic calibration to accept yet")
        self.locked, self.running = True, False

    def save(self) -> Path:
        """Stores the calibration in use for this board (loaded again when it next connects)."""
        mag = self.magnetic
        if mag is None or not mag.is_calibrated:
            raise ValueError("there is no valid magnetic calibration to save")
        path = store.save_magnetic(self.board_key or "unknown-board", mag, self.store_dir)
        self.saved_to = str(path)
        self.notes.append(f"saved to {path}")
        return path

    def accel_start(self) -> None:
        """Starts the guided 12-position capture (the accelerometer calibration in use stays until accepted)."""
        self.guided = GuidedCapture()
        self._guided_state = self.guided.state

    def accel_skip(self) -> None:
        if self.guided is not None:
            self._guided_state = self.guided.skip()

    def accel_cancel(self) -> None:
        self.guided, self._guided_state = None, None

    def accel_accept(self) -> Path:
        """Applies and saves the fit over the captured poses; ValueError when it was rejected."""
        if self.guided is None:
            raise ValueError("no accelerometer capture is running")
        fit = self.guided.result()
        if not fit.accepted or fit.calibration is None:
            raise ValueError("the accelerometer fit was rejected: " + "; ".join(fit.reasons))
        self.accel = fit.calibration
        path = save_accel(self.board_key or "unknown-board", fit.calibration, fit, self.store_dir)
        self.notes.append(f"accelerometer calibration ({fit.model}-element, {fit.residual_mg:.2f} mg) saved to {path}")
        self.guided, self._guided_state = None, None
        return path

    def gyro_start(self) -> None:
        """Measures the gyro offset while the board lies still (the offset in use stays until accepted)."""
        self.gyro_estimator = GyroOffsetEstimator()
        self.gyro_measured = None

    def gyro_accept(self) -> Path:
        if self.gyro_measured is None:
            raise ValueError("no gyro offset measured yet: keep the board still")
        self.gyro = self.gyro_measured
        path = save_gyro(self.board_key or "unknown-board", self.gyro, self.store_dir)
        self.notes.append(f"gyro offset saved to {path}")
        self.gyro_estimator, self.gyro_measured = None, None
        return path

    def send_bytes(self, dialect: str, decoder: Any) -> bytes:
        """The bytes that send the current magnetic calibration to a board of `dialect`; arms the echo check."""
        mag = self.magnetic
        if mag is None or not mag.is_calibrated:
            raise ValueError("there is no valid magnetic calibration to send")
        now = time.monotonic()
        if dialect == "native":
            from studio.dialects.native import encode_cal_write

            self._expect_echo = {"dialect": "native", "cal": mag}
            self.send = SendStatus("sent", "sent to the board, waiting for its echo…", now)
            return encode_cal_write("mag", mag.hard_iron_ut, mag.soft_iron_inv, mag.field_ut)
        if dialect == "motioncal":
            from firmware_protocol import motioncal as mc

            accel_offset = self.accel.offset_g if self.accel is not None else (0.0, 0.0, 0.0)
            gyro_offset = self.gyro.offset_dps if self.gyro is not None else (0.0, 0.0, 0.0)
            packet = mc.round_like_echo(mc.make_calibration_packet(
                mag.hard_iron_ut, mag.soft_iron_inv, mag.field_ut, accel_offset, gyro_offset))
            if hasattr(decoder, "expect"):
                decoder.expect(packet)
            self._expect_echo = {"dialect": "motioncal"}
            self.send = SendStatus("sent", "sent the 68-byte packet, waiting for Cal1/Cal2…", now)
            return mc.encode_calibration_packet(packet)
        if dialect == "nxp":
            from firmware_protocol import nxp

            # NXP boards calibrate themselves; the studio can only ask them to store what they have.
            self.send = SendStatus("confirmed", "asked the NXP board to save its own magnetic calibration (SVMC)", now)
            return nxp.command_bytes("SVMC")
        self.send = SendStatus("unsupported", f"a {dialect} board cannot receive a calibration", now)
        raise ValueError(self.send.message)

    def board_capture_command(self) -> bytes:
        """NXP's PAnn: the board averages its accelerometer for the current guided pose and reports a type 8."""
        from firmware_protocol import nxp

        step = self._guided_state.step if self._guided_state is not None else None
        if step is None:
            raise ValueError("start the 12-position capture first: it says which pose to store")
        return nxp.command_bytes(f"PA{step:02d}")

    def on_event(self, event: Event) -> None:
        """Watches the board's echoes of a sent calibration and an NXP board's accelerometer results."""
        if event.kind == "accel_cal":
            self._on_board_accel_cal(event)
            return
        if self._expect_echo is None:
            return
        if self._expect_echo["dialect"] == "native" and event.kind == "cal_echo":
            from studio.dialects.native import cal_echo_matches

            mag: MagCalibration = self._expect_echo["cal"]
            if cal_echo_matches(event, mag.hard_iron_ut, mag.soft_iron_inv, mag.field_ut):
                self.send = SendStatus("confirmed", "the board echoed the calibration: stored ✓", time.monotonic())
            else:
                self.send = SendStatus("failed", "the board's echo differs from what was sent", time.monotonic())
            self._expect_echo = None
        elif self._expect_echo["dialect"] == "motioncal" and event.kind == "cal_confirmed":
            self.send = SendStatus("confirmed", "Cal1/Cal2 echo matches: stored on the board ✓", time.monotonic())
            self._expect_echo = None

    def _on_board_accel_cal(self, event: Event) -> None:
        self.board_accel_cal = dict(event.fields)
        stored = event.fields.get("stored_g")
        if self.guided is None or not event.fields.get("measured") or stored is None:
            return
        from firmware_protocol import nxp

        # The board reports in its frame's device axes; the capture works in board axes.
        accel, _, _ = nxp.board_from_device(self.board_frame or "NED", stored, (0, 0, 0), (0, 0, 0))
        self._guided_state = self.guided.record_external(int(event.fields["location"]), accel)

    def _check_send_timeout(self) -> None:
        if self.send.state == "sent" and time.monotonic() - self.send.t_host_s > SEND_TIMEOUT_S:
            self.send = SendStatus("failed", f"no echo from the board within {SEND_TIMEOUT_S:.0f} s", time.monotonic())
            self._expect_echo = None


def state_label(view: CalibrationView) -> str:
    """One line for the panel: what the magnetic calibration is doing."""
    p = view.progress
    if view.locked:
        return f"accepted ({p.model}-element), in use"
    if not view.running:
        if view.magnetic is None or not view.magnetic.is_calibrated:
            return "not calibrated"
        return f"in use ({view.magnetic_origin or 'stored'})"
    if p.ready:
        return "ready: accept it"
    if p.state is MagCalState.VALID:
        return f"calibrating: {p.model}-element fit in use, not ready yet"
    return f"calibrating: collecting ({p.points} points)"
