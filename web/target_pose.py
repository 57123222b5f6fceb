"""The target-pose ghost: a translucent board in the 3D scene showing the pose a guided capture asks for.

The ghost is the board turned as little as possible from where it is now until the pose's expected
reading points up: R_target = R_align ⊗ R_current, R_align the shortest arc taking R_current·expected_up
to +z (the scene is ENU, +z up). So the user sees how to tip the board, not a pose with an arbitrary
heading. It lives under `/capture_target` (label `/capture_target_label`) and exists only while a pose
is being asked for.
"""

from __future__ import annotations

import numpy as np

from studio.calibration.guided import GuidedPose
from studio.calibration.session import CalibrationView
from studio.rotations import quat_angle_between_deg, quat_mul, quat_normalise, quat_rotate, shortest_arc
from studio.samples import Quat, Vec3
from web.models import MeshPart, board_parts
from web.pose import add_parts

TARGET_NODE = "/capture_target"
TARGET_LABEL_NODE = "/capture_target_label"
TARGET_COLOURS: dict[str, tuple[int, int, int]] = {"pcb": (70, 215, 255), "chip": (245, 250, 255),
                                                  "connector": (245, 250, 255)}
"""The ghost's parts and colours: cyan, unlike the green board and the compare ghosts' palette."""
TARGET_OPACITY = 0.35
TARGET_SCALE = 1.03
"""Slightly larger than the board, so that the two do not flicker where they coincide (the pose reached)."""
LABEL_POSITION_M = (0.0, 0.0, 0.72)
"""World-fixed, above the board's reach (its half-length is 0.4), so it never turns with the ghost."""
FOLLOW_STEP_DEG = 1.0
"""The ghost is re-sent only when its target moved by more than this: the pose refresh runs at 60 Hz."""
_Z_UP: Vec3 = (0.0, 0.0, 1.0)


def target_board_to_enu(current: Quat, expected_up: Vec3) -> Quat:
    """The board-to-ENU pose nearest to `current` in which `expected_up` (board axes) points to +z."""
    up_now = quat_rotate(quat_normalise(current), expected_up)
    return quat_normalise(quat_mul(shortest_arc(up_now, _Z_UP), current))


def target_label(pose: GuidedPose, pose_count: int) -> str:
    return f"target: pose {pose.index + 1} of {pose_count}, {pose.name}"


def asked_pose(cal: CalibrationView | None) -> GuidedPose | None:
    """The pose the guided capture asks for now, or None (no capture, or every pose done)."""
    g = cal.guided if cal is not None else None
    return g.pose if g is not None and g.step is not None else None


class TargetPoseView:
    """One tab's target ghost: `ask` at the panel rate (which pose), `follow` at the pose rate (where)."""

    def __init__(self, scene) -> None:
        self.scene = scene
        self.pose: GuidedPose | None = None
        self._frame = None
        self._handles: list = []
        self._sent: Quat | None = None
        self._current: Quat | None = None

    def ask(self, cal: CalibrationView | None) -> None:
        """Shows the ghost for the pose asked for in `cal`, or removes it when none is."""
        pose = asked_pose(cal)
        if pose == self.pose:
            return
        self._remove()
        self.pose = pose
        if pose is None:
            return
        count = len(cal.guided.captured) if cal is not None and cal.guided is not None else 12
        self._frame = self.scene.add_frame(TARGET_NODE, show_axes=False)
        parts = [MeshPart(p.name, (p.vertices * TARGET_SCALE).astype(np.float32), p.faces, TARGET_COLOURS[p.name])
                 for p in board_parts() if p.name in TARGET_COLOURS]
        self._handles = add_parts(self.scene, f"{TARGET_NODE}/model", parts, opacity=TARGET_OPACITY)
        self._handles.append(self._frame)
        self._handles.append(self.scene.add_label(TARGET_LABEL_NODE, text=target_label(pose, count),
                                                  position=LABEL_POSITION_M, anchor="bottom-center"))
        self._sent = None
        if self._current is not None:
            self.follow(self._current)

    def follow(self, displayed_board_to_enu: Quat) -> None:
        """Turns the ghost to the target nearest the board as displayed (re-sent only when it moved)."""
        self._current = displayed_board_to_enu
        if self.pose is None or self._frame is None:
            return
        target = target_board_to_enu(displayed_board_to_enu, self.pose.expected_up)
        if self._sent is not None and quat_angle_between_deg(target, self._sent) <= FOLLOW_STEP_DEG:
            return
        self._frame.wxyz = np.array(target)
        self._sent = target

    def _remove(self) -> None:
        for handle in self._handles:  # the parts first: their frame's removal would orphan their handles
            handle.remove()
        self._handles = []
        self._frame = None
        self._sent = None
