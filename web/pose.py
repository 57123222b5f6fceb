"""The 3D pose view: a PCB-like board model under `/board`, a world grid with compass marks."""

from __future__ import annotations

import numpy as np
import viser

from studio import quaternion as quat
from studio.samples import Orientation, Quat

# NED device axes from board axes (x = board y, y = board x, z = −board z); the same permutation
# takes NED global axes to ENU, and it is its own inverse.
_NED_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def board_to_enu(orientation: Orientation) -> Quat:
    """The board-to-ENU rotation that the scene shows, from an estimator's output in any frame."""
    if orientation.frame == "NED":
        r = _NED_SWAP @ quat.to_matrix(orientation.quat_wxyz) @ _NED_SWAP
        return quat.from_matrix(r)
    return quat.normalise(orientation.quat_wxyz)  # Android and Win8: device axes = board axes, global = ENU


class PoseView:
    """Owns `/board` and the world decorations; `show(q)` sets the displayed board-to-ENU pose."""

    def __init__(self, server: viser.ViserServer, scale: float = 1.0) -> None:
        scene = server.scene
        scene.set_up_direction("+z")
        scene.add_grid("/world/grid", width=3.0, height=3.0, cell_size=0.25, position=(0.0, 0.0, -0.4))
        for text, pos in (("N", (0, 1.4, -0.4)), ("E", (1.4, 0, -0.4)), ("S", (0, -1.4, -0.4)), ("W", (-1.4, 0, -0.4))):
            scene.add_label(f"/world/compass/{text}", text=text, position=pos)
        self.board = scene.add_frame("/board", axes_length=0.45 * scale, axes_radius=0.012 * scale)
        scene.add_box("/board/pcb", color=(24, 110, 48), dimensions=(0.5 * scale, 0.8 * scale, 0.04 * scale))
        scene.add_box("/board/chip", color=(25, 25, 25), dimensions=(0.14 * scale, 0.14 * scale, 0.03 * scale),
                      position=(0.0, 0.12 * scale, 0.035 * scale))
        scene.add_box("/board/connector", color=(180, 180, 185), dimensions=(0.16 * scale, 0.08 * scale, 0.05 * scale),
                      position=(0.0, -0.38 * scale, 0.045 * scale))
        scene.add_label("/board/label_y", text="+y (board)", position=(0.0, 0.5 * scale, 0.05 * scale))
        self.heading_offset: Quat = quat.IDENTITY
        self.shown: Quat = quat.IDENTITY

    def show(self, board_to_enu_q: Quat) -> None:
        q = quat.normalise(quat.multiply(self.heading_offset, board_to_enu_q))
        self.shown = q
        self.board.wxyz = np.array(q)
