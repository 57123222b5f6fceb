"""Several boards at once: their poses side by side or overlaid (after mounting alignment), differences, figures.

The first pipeline is the primary board (`/board`); each further one is `/boards/<i>`. The mounting
rotation between board i and the primary is estimated from their gyro and accelerometer streams
(`studio.compare.estimate_mounting`); overlaid, board i is drawn aligned (q_i ⊗ q_R⁻¹), so two
healthy boards coincide.

The difference between board i (aligned) and the primary is their relative rotation q_1⁻¹ ⊗ q_i, drawn
as its total angle and its rotation vector in board axes. Not as Δyaw, Δpitch, Δroll: Euler angles are
singular at pitch ±90° (NED; roll ±90° in Android and Win8, where Win8 also switches between its two
solutions there), so two poses a degree apart can differ by up to 180° in yaw and roll; that, not the
0/360° wrap, was the chart's spike. The rotation vector has neither a wrap nor a singularity.

Side by side, the boards stand in a row along SIDE_BY_SIDE_DIRECTION, spaced by their bounding
spheres (about each frame's origin, the point they turn about), so no orientation makes two meet.
"""

from __future__ import annotations

import json
import math
import struct
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np
import viser.uplot

from studio.compare import MountingEstimate, MountingParams, aligned, estimate_mounting
from studio.pipeline import CHART_INDEX as _COL
from studio.pipeline import Pipeline, PoseSnapshot, StudioSnapshot
from studio.rotations import quat_conj, quat_mul, quat_normalise, quat_to_matrix, rotvec_from_quat
from web.charts import _series
from web.markup import esc
from web.models import BOARD_EXTENT, MeshPart, board_parts
from web.near_clip import Ball
from web.pose import GHOST_COLOURS, add_parts, board_to_enu

SIDE_BY_SIDE_DIRECTION = (0.0, -1.0, 0.0)
"""Where the row of further boards goes from the primary when side by side (unit vector, scene axes)."""

SIDE_BY_SIDE_GAP_M = 0.1
"""Clear space between two neighbouring boards' bounding spheres, scene units."""

PRIMARY_AXES_REACH_M = 0.55 * 1.1
"""How far the primary board's axis arrows and their labels reach from its centre (web.pose.PoseView.show_axes)."""

UNKNOWN_GLB_RADIUS_M = BOARD_EXTENT * math.sqrt(3.0)
"""Radius assumed for a GLB model whose size cannot be read: a cube twice the bundled board's extent."""

GOOD_RESIDUAL_DEG = 2.0
"""An alignment whose rms residual is below this is called good (sensor noise alone leaves about 1°)."""
FAIR_RESIDUAL_DEG = 5.0
"""Below this, fair; above it the boards probably did not move as one (a loose mount, a lagging stream)."""

DIFFERENCE_LABELS = ("angle", "about x", "about y", "about z")
DIFFERENCE_COLOURS = ("#333333", "#e03131", "#2f9e44", "#1971c2")


# -- the mounting estimate -----------------------------------------------------------------------------------------

def estimate_from_snapshots(a: StudioSnapshot, b: StudioSnapshot) -> MountingEstimate:
    """The mounting of board b relative to board a, from their chart windows (calibrated gyro and accel)."""
    def cols(snap: StudioSnapshot, names):
        return snap.chart[:, [_COL[n] for n in names]] if len(snap.chart) else np.zeros((0, len(names)))

    gyro, accel = ("gyro_x_dps", "gyro_y_dps", "gyro_z_dps"), ("accel_x_g", "accel_y_g", "accel_z_g")
    rate = max(a.rate_hz, b.rate_hz, 1.0)
    params = MountingParams(max_pair_gap_s=0.5 / rate)
    return estimate_mounting(cols(a, ["host_t_s"])[:, 0], cols(a, gyro), cols(a, accel),
                             cols(b, ["host_t_s"])[:, 0], cols(b, gyro), cols(b, accel), params)


@dataclass(frozen=True)
class Alignment:
    """The last alignment of one further board: its estimate (ok or not) and when it was made."""

    board: int
    """1 for the second board, as in `/boards/1`."""
    estimate: MountingEstimate
    wall_time_s: float
    """time.time() when it was estimated."""


def quality(residual_deg: float) -> str:
    """A word for an alignment's rms residual."""
    if not math.isfinite(residual_deg):
        return "unknown"
    if residual_deg < GOOD_RESIDUAL_DEG:
        return "good"
    return "fair" if residual_deg < FAIR_RESIDUAL_DEG else "poor"


def alignment_line(a: Alignment) -> str:
    """One line of plain text for the user about an alignment."""
    est = a.estimate
    if est.ok:
        return (f"board {a.board + 1}: mounted {est.angle_deg:.1f}° from board 1 "
                f"(residual {est.residual_deg:.2f}°, {quality(est.residual_deg)}, {est.pairs_used} pairs)")
    return f"board {a.board + 1}: " + "; ".join(est.reasons)


def alignment_html(alignments: dict[int, Alignment], mounts: dict[int, MountingEstimate]) -> str:
    """The Boards folder's standing record of the last alignment: one line per board, kept until the next."""
    if not alignments:
        return ("<div style='font-size:11px;color:#868e96'>Not aligned yet: move the boards together, "
                "then press Align mounting.</div>")
    lines = []
    for i in sorted(alignments):
        a = alignments[i]
        when = time.strftime("%H:%M:%S", time.localtime(a.wall_time_s))
        text = esc(alignment_line(a))
        if not a.estimate.ok:
            kept = mounts.get(i)
            text += (f" <i>(still using {kept.angle_deg:.1f}° from before)</i>" if kept is not None
                     else " <i>(not aligned)</i>")
        colour = "#2b8a3e" if a.estimate.ok and quality(a.estimate.residual_deg) == "good" else (
            "#e8590c" if a.estimate.ok else "#c92a2a")
        lines.append(f"<div style='color:{colour}'>{text} <span style='color:#868e96'>at {when}</span></div>")
    return f"<div class='sfs-alignment' style='font-size:11px;line-height:1.35'>{''.join(lines)}</div>"


# -- the differences -------------------------------------------------------------------------------------------------

def relative_rotvec_deg(q_a, q_b) -> tuple[float, float, float]:
    """The rotation vector of q_a⁻¹ ⊗ q_b in board axes, degrees: how far, and about which axis, b is turned from a."""
    v = rotvec_from_quat(quat_normalise(quat_mul(quat_conj(q_a), q_b)))
    return tuple(math.degrees(c) for c in v)  # type: ignore[return-value]


class Differences:
    """How far board i (aligned) is turned from the primary, sampled at each refresh: angle and rotation vector."""

    def __init__(self, history: int = 600) -> None:
        self.t: deque = deque(maxlen=history)
        self.d: deque = deque(maxlen=history)

    def add(self, host_t_s: float, q_a_enu, q_b_enu) -> None:
        """Both poses board-to-ENU; the components are in board a's axes."""
        v = relative_rotvec_deg(q_a_enu, q_b_enu)
        self.t.append(host_t_s)
        self.d.append((math.sqrt(sum(c * c for c in v)),) + v)

    def arrays(self):
        """(t since the first kept sample [s], angle, about x, about y, about z [deg]), or None before two samples."""
        if len(self.t) < 2:
            return None
        d = np.array(self.d)
        return (np.array(self.t) - self.t[0],) + tuple(d[:, k] for k in range(4))


# -- the shared state -------------------------------------------------------------------------------------------------

class BoardsModel:
    """Shared state of the extra boards: their pipelines, mounting estimates and difference trackers."""

    def __init__(self, primary: Pipeline) -> None:
        self.primary = primary
        self.extra: list[Pipeline] = []
        self.mounts: dict[int, MountingEstimate] = {}
        self.alignments: dict[int, Alignment] = {}
        """The last alignment of each board, shown until the next one (replaced whole: tabs read it unlocked)."""
        self.diffs: dict[int, Differences] = {}
        self.overlaid = False

    def add(self, pipeline: Pipeline) -> int:
        self.extra.append(pipeline)
        index = len(self.extra)
        self.diffs[index] = Differences()
        return index

    def align(self) -> list[str]:
        """Estimates every extra board's mounting now; returns one line per board for the user."""
        primary = self.primary.snapshot()
        now = time.time()
        done = {}
        for i, pipe in enumerate(self.extra, 1):
            est = estimate_from_snapshots(primary, pipe.snapshot())
            if est.ok:
                self.mounts[i] = est
            done[i] = Alignment(i, est, now)
        self.alignments = done
        return [alignment_line(done[i]) for i in sorted(done)]

    def update(self, primary: StudioSnapshot | PoseSnapshot, snaps: list[StudioSnapshot] | list[PoseSnapshot]) -> None:
        oa = primary.orientations.get(primary.algorithm)
        for i, snap in enumerate(snaps, 1):
            ob = snap.orientations.get(snap.algorithm)
            if oa is None or ob is None:
                continue
            q_b = board_to_enu(ob)
            if i in self.mounts:
                q_b = aligned(q_b, self.mounts[i])
            self.diffs[i].add(primary.host_t_s, board_to_enu(oa), q_b)


# -- the figures table -----------------------------------------------------------------------------------------------

TABLE_STYLE = ("font-size:12px;width:100%;table-layout:fixed;border-collapse:collapse;"
               "font-variant-numeric:tabular-nums")
"""Fixed layout: the columns share the panel's width and the device name wraps, so nothing is cut off; the
panel is wide enough (web.app) for the panel's own size of text, not a 10 px one."""
BOARD_ROW_STYLE = "border-top:1px solid #dee2e6"
"""Each board's two lines (figures, then its device) begin with a rule: which device is whose reads at a glance."""

_COLUMNS = (("#", "5%"), ("alg", "19%"), ("Hz", "8%"), ("model", "13%"), ("fit %", "11%"),
            ("gap %", "12%"), ("B µT", "14%"), ("mount °", "18%"))
"""(header, width) of the figures row; the device goes on a line of its own under it (URLs are long)."""


def figures_table(snaps: list[StudioSnapshot], model: BoardsModel) -> str:
    """One row per board: rate, algorithm, calibration figures and mounting; its device on a line under it."""
    cell = "padding:0 2px;overflow-wrap:anywhere"  # a narrow panel wraps a cell rather than hiding its end
    rows = []
    for i, s in enumerate(snaps):
        p, cal = s.calibration.progress, s.calibration.magnetic
        fit = f"{p.fit_error_pct:.1f}" if p.fit_error_pct is not None else "–"
        field = f"{cal.field_ut:.1f}" if cal is not None else "–"
        mount = model.mounts.get(i)
        mnt = f"{mount.angle_deg:.1f}" if mount is not None else ("ref" if i == 0 else "–")
        values = (str(i + 1), s.algorithm, f"{s.rate_hz:.0f}", p.model or "–", fit, f"{p.gaps_pct:.0f}", field, mnt)
        rows.append(f"<tr style='{BOARD_ROW_STYLE}'>" + "".join(f"<td style='{cell};padding-top:3px'>{esc(v)}</td>"
                                                              for v in values) + "</tr>")
        rows.append(f"<tr><td></td><td colspan='{len(_COLUMNS) - 1}' style='padding:0 2px 3px;color:#868e96;"
                    f"overflow-wrap:anywhere;word-break:break-all'>{esc(s.device_url or '–')}</td></tr>")
    cols = "".join(f"<col style='width:{w}'>" for _, w in _COLUMNS)
    head = "".join(f"<th style='{cell};text-align:left'>{esc(h)}</th>" for h, _ in _COLUMNS)
    return (f"<table class='sfs-figures' style='{TABLE_STYLE}'><colgroup>{cols}</colgroup>"
            f"<tr>{head}</tr>{''.join(rows)}</table>")


# -- spacing side by side --------------------------------------------------------------------------------------------

def parts_radius_m(parts: list[MeshPart]) -> float:
    """The radius of the sphere about the model's origin that holds every vertex, in any orientation."""
    return float(max(np.linalg.norm(np.asarray(p.vertices, dtype=float), axis=1).max() for p in parts))


def _node_matrix(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=float).reshape(4, 4).T  # glTF stores it column-major
    m = np.eye(4)
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    m[:3, :3] = np.asarray(quat_to_matrix(quat_normalise((w, x, y, z)))) * np.asarray(node.get("scale", (1, 1, 1)))
    m[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return m


def glb_radius_m(data: bytes) -> float | None:
    """The bounding radius of a GLB's meshes, from its POSITION accessors' bounds through the node transforms.

    None when the file does not say (no JSON chunk, an accessor without min/max): the caller assumes a size.
    """
    try:
        length, kind = struct.unpack_from("<II", data, 12)
        if kind != 0x4E4F534A:  # "JSON"
            return None
        doc = json.loads(data[20:20 + length])
        nodes, meshes, accessors = doc.get("nodes", []), doc.get("meshes", []), doc.get("accessors", [])
        scenes = doc.get("scenes", [])
        roots = scenes[doc.get("scene", 0)]["nodes"] if scenes else range(len(nodes))
        radius, stack = 0.0, [(int(n), np.eye(4)) for n in roots]
        while stack:
            index, parent = stack.pop()
            node = nodes[index]
            world = parent @ _node_matrix(node)
            if "mesh" in node:
                for prim in meshes[node["mesh"]]["primitives"]:
                    acc = accessors[prim["attributes"]["POSITION"]]
                    lo, hi = np.asarray(acc["min"], dtype=float), np.asarray(acc["max"], dtype=float)
                    corners = np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] + [1.0] for k in range(8)])
                    radius = max(radius, float(np.linalg.norm((corners @ world.T)[:, :3], axis=1).max()))
            stack.extend((int(c), world) for c in node.get("children", []))
        return radius if radius > 0 and math.isfinite(radius) else None
    except (struct.error, ValueError, KeyError, IndexError, TypeError):
        return None


def model_radius_m(model: list[MeshPart] | bytes | None) -> float:
    """The bounding radius of what a tab shows as its primary board: the bundled PCB, a user's parts or GLB."""
    if model is None:
        return BOARD_RADIUS_M
    if isinstance(model, bytes):
        radius = glb_radius_m(model)
        return UNKNOWN_GLB_RADIUS_M if radius is None else radius
    return parts_radius_m(model)


BOARD_RADIUS_M = parts_radius_m(board_parts())
"""The bundled PCB's bounding radius (the further boards are always drawn as it)."""


def side_by_side_positions(count: int, primary_radius_m: float, board_radius_m: float = BOARD_RADIUS_M,
                           gap_m: float = SIDE_BY_SIDE_GAP_M) -> list[tuple[float, float, float]]:
    """Where the further boards 1…count stand: the first clear of the primary, each next clear of the one before.

    Centres are at least r + r' + gap apart for every pair, so the bounding spheres never meet.
    """
    first = primary_radius_m + board_radius_m + gap_m
    step = 2.0 * board_radius_m + gap_m
    return [tuple(float(c) * (first + k * step) for c in SIDE_BY_SIDE_DIRECTION) for k in range(count)]


# -- one tab's view --------------------------------------------------------------------------------------------------

class BoardsTab:
    """One browser tab's view of the extra boards: layout, alignment and its result, the figures and the difference."""

    def __init__(self, client, model: BoardsModel, notify, order: float | None = None,
                 user_model: Callable[[], list[MeshPart] | bytes | None] = lambda: None,
                 read_only: bool = False) -> None:
        """`order` places the folder in the panel (viser's order: just under the readout, above the tabs);
        `user_model` tells what the tab shows as its primary board, so the row stands clear of it;
        `read_only` (the LAN viewer link) shows everything but offers neither the layout nor the alignment,
        which every tab shares."""
        self.client = client
        self.model = model
        self.user_model = user_model
        self.frames: dict[int, object] = {}
        self._radius_for: tuple[int, float] = (id(None), BOARD_RADIUS_M)
        gui = client.gui
        self.folder = gui.add_folder("Boards", order=order, expand_by_default=True)
        with self.folder:
            if not read_only:
                self.mode = gui.add_dropdown("Layout", options=("Side by side", "Overlaid"),
                                             initial_value="Side by side")
                align = gui.add_button("Align mounting")
            self.result = gui.add_html(alignment_html(model.alignments, model.mounts))
            self.table = gui.add_html("")
            self.chart = gui.add_uplot(
                data=(np.zeros(2),) * 5, series=_series(DIFFERENCE_LABELS, DIFFERENCE_COLOURS),
                scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
                legend=viser.uplot.Legend(show=True), aspect=2.0,
                title="Board 2 turned from board 1 (board axes) [deg]")

        if read_only:
            return

        @align.on_click
        def _(_e) -> None:
            for line in model.align():
                notify("Mounting alignment", line)
            self.result.content = alignment_html(model.alignments, model.mounts)

        self.mode.on_update(lambda _e: setattr(model, "overlaid", self.mode.value == "Overlaid"))

    def _frame(self, index: int):
        if index not in self.frames:
            colour = GHOST_COLOURS[(index - 1) % len(GHOST_COLOURS)]
            frame = self.client.scene.add_frame(f"/boards/{index}", show_axes=False)
            add_parts(self.client.scene, f"/boards/{index}/model",
                      [MeshPart(p.name, p.vertices, p.faces, colour if p.name == "pcb" else p.color)
                       for p in board_parts()])
            self.client.scene.add_label(f"/boards/{index}/label", text=f"board {index + 1}", position=(0, 0.45, 0.05))
            self.frames[index] = frame
        return self.frames[index]

    def volumes(self) -> list[Ball]:
        """Where the further boards are drawn (web.near_clip), each with its label (inside its bounding sphere)."""
        return [Ball(tuple(float(c) for c in frame.position), BOARD_RADIUS_M) for frame in list(self.frames.values())]

    def primary_radius_m(self) -> float:
        """How far the primary board reaches: its model (measured once per model) or its axis arrows."""
        shown = self.user_model()
        if self._radius_for[0] != id(shown):
            self._radius_for = (id(shown), model_radius_m(shown))
        return max(self._radius_for[1], PRIMARY_AXES_REACH_M)

    def refresh_pose(self, snaps: list[StudioSnapshot] | list[PoseSnapshot], heading_offset) -> None:
        places = side_by_side_positions(len(snaps), self.primary_radius_m())
        for i, snap in enumerate(snaps, 1):
            o = snap.orientations.get(snap.algorithm)
            frame = self._frame(i)
            frame.position = (0.0, 0.0, 0.0) if self.model.overlaid else places[i - 1]
            if o is not None:
                q = board_to_enu(o)
                if self.model.overlaid and i in self.model.mounts:
                    q = aligned(q, self.model.mounts[i])
                frame.wxyz = np.array(quat_normalise(quat_mul(heading_offset, q)))

    def refresh_panel(self, primary: StudioSnapshot, snaps: list[StudioSnapshot]) -> None:
        self.table.content = figures_table([primary, *snaps], self.model)
        # another tab may have aligned: every tab shows the shared result
        self.result.content = alignment_html(self.model.alignments, self.model.mounts)
        arrays = self.model.diffs.get(1).arrays() if 1 in self.model.diffs else None
        if arrays is not None and all(np.isfinite(a).all() for a in arrays):
            self.chart.data = arrays
