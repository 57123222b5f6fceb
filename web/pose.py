"""The 3D pose view of one browser tab: the board under `/board`, its axes per frame, ghosts, and the world.

The scene is ENU with +z up: north is +y. The board node's `wxyz` is the displayed board-to-ENU
pose (after this tab's heading offset, "align with display"). Ghost boards show other algorithms
when comparing.
"""

from __future__ import annotations

import math

import numpy as np
import viser

from studio.rotations import IDENTITY, quat_conj, quat_from_axis_angle, quat_mul, quat_normalise, quat_to_matrix
from studio.fusion.frames import enu_quat_from_frame
from studio.samples import Orientation, Quat
from web.compare import ghost_colour, ghost_slot, label_position_m, label_reach_m
from web.models import MeshPart, board_parts
from web.near_clip import Ball, Box

DEVICE_AXES: dict[str, dict[str, tuple[float, float, float]]] = {
    "NED": {"x": (0.0, 1.0, 0.0), "y": (1.0, 0.0, 0.0), "z": (0.0, 0.0, -1.0)},
    "Android": {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)},
    "Win8": {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)},
}
"""Each frame's device axes, as directions in board axes (DESIGN.md)."""

COMPASS_LABEL_M = 2.2
"""How far out N, E, S and W stand on the grid, m: far enough that from either tab camera (web.app) no
letter falls on the board (its bounding sphere is 0.47 m), whichever way it turns."""

GRID_HEIGHT_M = -0.5
"""Where the grid and its compass letters lie, m (below the board, which turns about the origin)."""
BOARD_REACH_M = 0.7
"""How far the board itself reaches from its centre, m (a user's model is scaled to 0.8 m), with its axis labels and a
guided capture's target pose."""
LABEL_TEXT_M = 0.1
"""Room for a label's text beside its anchor, m."""
BOARD_ZONE = Ball((0.0, 0.0, 0.0), max(BOARD_REACH_M, label_reach_m()) + LABEL_TEXT_M)
"""Where a tab draws round its board, m: the board and the compared algorithms' ghosts with their labels, whose helix
(web.compare) reaches 1.66 m at the NXP algorithms' slots."""

GHOST_COLOURS = [(230, 120, 40), (150, 80, 220), (40, 170, 200), (200, 60, 110), (120, 160, 40), (90, 90, 90)]
"""The further boards' colours (web.multiboard); algorithm ghosts take web.compare.GHOST_PALETTE's."""


def board_to_enu(orientation: Orientation) -> Quat:
    """The board-to-ENU rotation that the scene shows, from an estimator's output in any frame."""
    return quat_normalise(enu_quat_from_frame(orientation.frame, orientation.quat_wxyz))


def yaw_only(q: Quat) -> Quat:
    """The rotation about +z (up) contained in `q`: its heading."""
    r = quat_to_matrix(q)
    heading = math.atan2(r[1][0], r[0][0])
    return quat_from_axis_angle((0.0, 0.0, 1.0), math.degrees(heading))


def add_parts(scene, prefix: str, parts: list[MeshPart], opacity: float | None = None) -> list:
    return [scene.add_mesh_simple(f"{prefix}/{p.name}", vertices=p.vertices, faces=p.faces, color=p.color,
                                  opacity=opacity, flat_shading=True, side="double") for p in parts]


class PoseView:
    """Owns one tab's `/board`, axis labels, ghosts and world decorations."""

    def __init__(self, scene) -> None:
        self.scene = scene
        r = COMPASS_LABEL_M
        z = GRID_HEIGHT_M
        # no shadow term: the default lights cast none (web.app), and it was a per-pixel cost of the grid's shader
        scene.add_grid("/world/grid", width=2 * r + 0.1, height=2 * r + 0.1, cell_size=0.25, position=(0.0, 0.0, z),
                       shadow_opacity=0.0)
        for text, pos in (("N", (0, r, z)), ("E", (r, 0, z)), ("S", (0, -r, z)), ("W", (-r, 0, z))):
            scene.add_label(f"/world/compass/{text}", text=text, position=pos, anchor="center-center",
                            font_screen_scale=1.6)
        self.board = scene.add_frame("/board", axes_length=0.0001, axes_radius=0.0001, show_axes=False)
        self._model = add_parts(scene, "/board/model", board_parts())
        self._glb = None
        self._axes: list = []
        self.frame_shown: str | None = None
        self.heading_offset: Quat = IDENTITY
        self.shown: Quat = IDENTITY
        self.last_board_to_enu: Quat = IDENTITY
        self.ghosts: dict[str, viser.FrameHandle] = {}
        self._ghost_labels: dict[str, list] = {}
        self.show_axes("NED")

    @staticmethod
    def volumes() -> list[Ball | Box]:
        """Where this view draws (web.near_clip): the grid with its letters, and round the board."""
        reach_m = COMPASS_LABEL_M + 0.1
        grid = Box((-reach_m, -reach_m, GRID_HEIGHT_M - 0.05), (reach_m, reach_m, GRID_HEIGHT_M + 0.05))
        return [grid, BOARD_ZONE]

    def show_axes(self, frame: str) -> None:
        """Arrows and labels for the device axes of `frame` (x red, y green, z blue)."""
        if frame == self.frame_shown:
            return
        for handle in self._axes:
            handle.remove()
        axes = DEVICE_AXES[frame]
        tips = np.array([axes[a] for a in "xyz"]) * 0.55
        points = np.stack([np.zeros((3, 3)), tips], axis=1)
        colours = np.array([[[220, 40, 40]] * 2, [[40, 170, 60]] * 2, [[40, 80, 230]] * 2], dtype=np.uint8)
        self._axes = [self.scene.add_line_segments("/board/axes", points=points, colors=colours,
                                                   thickness=4.0, thickness_units="screen")]
        for name, tip in zip("xyz", tips):
            self._axes.append(self.scene.add_label(f"/board/axis_{name}", text=f"{name} ({frame})",
                                                   position=tuple(tip * 1.1), anchor="center-center"))
        self.frame_shown = frame

    def show(self, board_to_enu_q: Quat) -> None:
        self.last_board_to_enu = board_to_enu_q
        q = quat_normalise(quat_mul(self.heading_offset, board_to_enu_q))
        self.shown = q
        self.board.wxyz = np.array(q)

    def align_with_display(self) -> None:
        """Turns the view so the board's current heading points at the screen's north (away from the viewer)."""
        self.heading_offset = quat_conj(yaw_only(self.last_board_to_enu))

    def clear_alignment(self) -> None:
        self.heading_offset = IDENTITY

    def set_model(self, model: list[MeshPart] | bytes | None) -> None:
        """Replaces the board model: parts (OBJ/STL), GLB bytes, or None for the bundled PCB."""
        for handle in self._model:
            handle.remove()
        if self._glb is not None:
            self._glb.remove()
            self._glb = None
        self._model = []
        if model is None:
            self._model = add_parts(self.scene, "/board/model", board_parts())
        elif isinstance(model, bytes):
            self._glb = self.scene.add_glb("/board/model_glb", glb_data=model)
        else:
            self._model = add_parts(self.scene, "/board/model", model)

    def set_ghosts(self, names: list[str]) -> None:
        """One translucent board per name (the other algorithms being compared), each in its own colour.

        The board carries a dot of its colour at its +y edge; its name stands in a world-fixed place of
        its own (web.compare.label_position_m) beside a dot of the same colour, so no two labels meet."""
        for name in list(self.ghosts):
            if name not in names:
                self.ghosts.pop(name).remove()
                for handle in self._ghost_labels.pop(name):
                    handle.remove()
        for name in names:
            if name in self.ghosts:
                continue
            colour = ghost_colour(name)
            frame = self.scene.add_frame(f"/ghosts/{name}", show_axes=False)
            pcb = [p for p in board_parts() if p.name == "pcb"]
            add_parts(self.scene, f"/ghosts/{name}/model", [MeshPart(p.name, p.vertices, p.faces, colour) for p in pcb],
                      opacity=0.35)
            self.scene.add_icosphere(f"/ghosts/{name}/tip", radius=0.025, color=colour, position=(0.0, 0.4, 0.0))
            x, y, z = label_position_m(ghost_slot(name))
            self._ghost_labels[name] = [
                self.scene.add_icosphere(f"/ghost_labels/{name}/dot", radius=0.025, color=colour,
                                         position=(x, y, z - 0.06)),  # just under its name
                self.scene.add_label(f"/ghost_labels/{name}/text", text=name, position=(x, y, z),
                                     anchor="bottom-center"),
            ]
            self.ghosts[name] = frame

    def show_ghost(self, name: str, board_to_enu_q: Quat) -> None:
        handle = self.ghosts.get(name)
        if handle is not None:
            handle.wxyz = np.array(quat_normalise(quat_mul(self.heading_offset, board_to_enu_q)))
