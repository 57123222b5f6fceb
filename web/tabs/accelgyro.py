"""The Accel/gyro tab: the guided 12-pose accelerometer capture and the gyro offset measurement.

The poses are shown as pictures (web.capture_view); the 3D view shows the pose asked for (web.target_pose).
"""

from __future__ import annotations

import viser

from studio.calibration.session import CalibrationView
from studio.fusion.frames import device_vec
from studio.pipeline import Command, Pipeline, StudioSnapshot
from web.capture_view import gyro_cell_html, pose_grid_html
from web.compare import BOARD_AXES_TEXT
from web.markup import esc


class AccelGyroTab:
    """Start, skip and accept the accelerometer capture (or let an NXP board capture), measure the gyro offset."""

    def __init__(self, gui, pipeline: Pipeline) -> None:
        post = pipeline.post
        # Labels stay short enough for the medium panel (web/tests: none may be cut); details go in hints.
        accel_start = gui.add_button("Start 12-pose capture", icon=viser.Icon.PLAYER_PLAY,
                                     hint="asks for each pose in turn; the calibration in use stays until you accept")
        self.accel_skip = accel_skip = gui.add_button("Skip this pose", disabled=True, hint="leave this pose empty and go to the next one")
        self.accel_accept = accel_accept = gui.add_button("Accept accel fit", icon=viser.Icon.CHECK, disabled=True,
                                      hint="apply the fit over the captured poses and save it for this board")
        self.board_capture = board_capture = gui.add_button(
            "Capture on the NXP board", disabled=True,
            hint="NXP Sensor Fusion boards, during a 12-pose capture: the board averages this pose for 2 s "
                 "itself (PAnn) and reports its result (type 8)")
        self.accel_cancel = accel_cancel = gui.add_button("Cancel capture", disabled=True, hint="forget the poses captured; nothing is applied")
        self.accel_progress = gui.add_progress_bar(0.0)
        self.accel_text = gui.add_html("")
        self.grid = gui.add_html("")
        gyro_start = gui.add_button("Measure gyro offset", icon=viser.Icon.PLAYER_PLAY,
                                    hint="keep the board still on a table while it averages")
        self.gyro_accept = gyro_accept = gui.add_button("Accept gyro offset", icon=viser.Icon.CHECK, disabled=True,
                                                        hint="apply the measured offset and save it for this board")
        self.gyro_cell = gui.add_html("")
        self.gyro_text = gui.add_html("")
        accel_start.on_click(lambda _e: post(Command("accel_start")))
        accel_skip.on_click(lambda _e: post(Command("accel_skip")))
        accel_accept.on_click(lambda _e: post(Command("accel_accept")))
        board_capture.on_click(lambda _e: post(Command("accel_board_capture")))
        accel_cancel.on_click(lambda _e: post(Command("accel_cancel")))
        gyro_start.on_click(lambda _e: post(Command("gyro_start")))
        gyro_accept.on_click(lambda _e: post(Command("gyro_accept")))

    def update(self, snap: StudioSnapshot) -> None:
        # the studio's Kalman estimate (the reference algorithms have offsets of their own, not shown here)
        kalman = next((o for name, o in snap.orientations.items()
                       if name in ("kalman9", "kalman6") and o.gyro_offset_dps is not None), None)
        # its offset is in the frame's axes: shown in board axes, beside the calibration's
        self._show(snap.calibration,
                   None if kalman is None else device_vec(kalman.frame, kalman.gyro_offset_dps))
        # the board averages a pose only when it is an NXP board and a capture says which pose
        nxp = "nxp" in (snap.dialect, snap.board.dialect if snap.board else None)  # "auto" until detected
        self.board_capture.disabled = not nxp or snap.calibration.guided is None

    def _show(self, cal: CalibrationView, kalman_offset_dps=None) -> None:
        g = cal.guided
        # what acts on a capture is pressable only while there is one
        self.accel_skip.disabled = self.accel_cancel.disabled = g is None
        self.accel_accept.disabled = g is None or g.fit is None
        self.gyro_accept.disabled = cal.gyro_measured is None
        if g is None:
            self.accel_text.content = "in use: " + (f"{cal.accel.model}-element" if cal.accel else "none")
            self.accel_progress.value = 0.0
        else:
            done = sum(g.captured)
            fit = f" · fit {g.fit.model}-element, {g.fit.residual_mg:.2f} mg" if g.fit and g.fit.accepted else ""
            self.accel_text.content = f"<b>{done}/12 poses</b> · {esc(g.phase.words)}: {esc(g.message)}{fit}"
            self.accel_progress.value = 100.0 * g.progress
        board = cal.board_accel_cal
        if board is not None:
            offset = ", ".join(f"{1000 * v:.1f}" for v in board.get("offset_g", ()))
            where = f"pose {board['location']}" if board.get("measured") else "at reset"
            self.accel_text.content += f"<br>NXP board's own result ({esc(where)}): offset {esc(offset)} mg"
        if cal.gyro_measuring:
            measured = cal.gyro_measured
            text = (f"measured {', '.join(f'{v:.3f}' for v in measured.offset_dps)} °/s" if measured
                    else f"{esc(cal.gyro_reason)} ({100 * cal.gyro_progress:.0f} %)")
        else:
            text = "in use: " + (", ".join(f"{v:.3f}" for v in cal.gyro.offset_dps) + " °/s" if cal.gyro else "none")
        if kalman_offset_dps is not None:
            text += " · Kalman run-time estimate " + ", ".join(f"{v:.3f}" for v in kalman_offset_dps) + " °/s"
        self.gyro_text.content = f"Gyro offset, {BOARD_AXES_TEXT}: {text}"
        _set(self.grid, pose_grid_html(cal))
        _set(self.gyro_cell, gyro_cell_html(cal))


def _set(handle, content: str) -> None:
    # The grid's twelve pictures make about 28 kB: resend them only when something in them changed.
    if handle.content != content:
        handle.content = content
