"""The guided capture as pictures: HTML for the 12-pose grid (done, current, left) and the gyro offset cell.

Pure functions of a `CalibrationView`. Each cell draws the board in its pose as a small inline SVG,
derived from the pose's `expected_up` (the board turned the shortest way from flat until that reading
points up, web.target_pose, then about the vertical to face the viewer), seen from the 3D view's side. The state is said in words, never as a token;
every string that did not come from this file is escaped.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from studio.calibration.guided import GUIDED_POSES, GuidedPose, GuidedState
from studio.calibration.session import CalibrationView
from studio.rotations import (IDENTITY, cross3, dot3, mat_vec, quat_from_axis_angle, quat_mul, quat_rotate,
                              quat_to_matrix)
from studio.samples import Quat, Vec3
from web.markup import esc
from web.target_pose import target_board_to_enu

DONE, CURRENT, LEFT = "done", "current", "left"
"""A cell's state, as its `data-state` attribute (the words shown are STATE_WORDS')."""
STATE_WORDS = {DONE: "captured", LEFT: "to do"}

BOARD_HALF_M = (0.25, 0.4, 0.02)
"""Half the bundled board's width (x), length (y) and a drawn thickness (z): web/assets/board.obj's outline."""
TABLE_HALF_M = 0.42
UP_ARROW_M = 0.26
AXIS_ORIGIN_M = (-0.14, -0.2)
"""Where the X and Y marks start on the board face (board axes), as board.obj's silk marks do."""
_CAMERA_DIR = (-1.2, -2.0, 1.8)
"""Towards the viewer, ENU: from the south-west and above, roughly as the studio's camera, but turned so
that no pose is seen edge-on."""
VIEW_BOX = (-0.64, -0.74, 1.28, 1.46)
"""The pictures' SVG viewBox (x, y, width, height) in projected metres: every pose fits it (tested)."""

_STYLE = {
    DONE: "border:1px solid #2f9e44;background:#ebfbee",
    CURRENT: "border:2px solid #1c7ed6;background:#e7f5ff;box-shadow:0 0 0 2px #a5d8ff",
    LEFT: "border:1px solid #ced4da;background:#f1f3f5;color:#868e96",
}
_CELL = ("border-radius:6px;padding:2px 3px;min-width:0;box-sizing:border-box;text-align:center;font-size:10px;"
         "line-height:1.25")
_WRAP = "overflow-wrap:anywhere;word-break:normal;white-space:normal"


@dataclass(frozen=True)
class View2D:
    """An orthographic view: screen right and up as ENU directions (unit, perpendicular)."""

    right: Vec3
    up: Vec3

    def project(self, p: Vec3) -> tuple[float, float]:
        """SVG coordinates (y downwards) of the ENU point p."""
        return (dot3(p, self.right), -dot3(p, self.up))


def _unit(v) -> Vec3:
    n = dot3(v, v) ** 0.5
    return (v[0] / n, v[1] / n, v[2] / n)


def picture_view() -> View2D:
    towards = _unit(_CAMERA_DIR)
    forward = (-towards[0], -towards[1], -towards[2])
    right = _unit(cross3(forward, (0.0, 0.0, 1.0)))
    return View2D(right, cross3(right, forward))


def pose_quat(pose: GuidedPose) -> Quat:
    """Board → ENU for the picture: flat turned the shortest way until `expected_up` is up, then about the
    vertical (which the pose leaves free) until the face that looks up, or sideways, faces the viewer."""
    q = target_board_to_enu(IDENTITY, pose.expected_up)
    n = quat_rotate(q, (0.0, 0.0, 1.0))
    face = n if n[2] > -1e-9 else (-n[0], -n[1], -n[2])  # component side down: show the bottom
    if math.hypot(face[0], face[1]) < 1e-6:
        return q  # flat either way up: any heading shows it alike
    turn_deg = math.degrees(math.atan2(_CAMERA_DIR[1], _CAMERA_DIR[0]) - math.atan2(face[1], face[0]))
    return quat_mul(quat_from_axis_angle((0.0, 0.0, 1.0), turn_deg), q)


def pose_matrix(pose: GuidedPose):
    return quat_to_matrix(pose_quat(pose))


def picture_points(pose: GuidedPose) -> dict[str, list[tuple[float, float]]]:
    """The picture's shapes as projected polygons/polylines, keyed by what they are (for drawing and tests)."""
    m = pose_matrix(pose)
    view = picture_view()
    towards = _unit(_CAMERA_DIR)
    hx, hy, hz = BOARD_HALF_M

    def world(p) -> Vec3:
        return mat_vec(m, p)

    def flat(pts) -> list[tuple[float, float]]:
        return [view.project(world(p)) for p in pts]

    corners = [(sx * hx, sy * hy, sz * hz) for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)]
    low_m = min(world(c)[2] for c in corners)
    t = TABLE_HALF_M
    shapes: dict[str, list[tuple[float, float]]] = {
        "table": [view.project((x, y, low_m)) for x, y in ((-t, -t), (t, -t), (t, t), (-t, t))],
    }
    # A box is convex: its faces turned towards the viewer never overlap, so no depth sort is needed.
    faces = {
        "top": ((0, 0, 1), [(-hx, -hy, hz), (hx, -hy, hz), (hx, hy, hz), (-hx, hy, hz)]),
        "bottom": ((0, 0, -1), [(-hx, -hy, -hz), (-hx, hy, -hz), (hx, hy, -hz), (hx, -hy, -hz)]),
        "edge+x": ((1, 0, 0), [(hx, -hy, -hz), (hx, hy, -hz), (hx, hy, hz), (hx, -hy, hz)]),
        "edge-x": ((-1, 0, 0), [(-hx, -hy, -hz), (-hx, -hy, hz), (-hx, hy, hz), (-hx, hy, -hz)]),
        "edge+y": ((0, 1, 0), [(-hx, hy, -hz), (-hx, hy, hz), (hx, hy, hz), (hx, hy, -hz)]),
        "edge-y": ((0, -1, 0), [(-hx, -hy, -hz), (hx, -hy, -hz), (hx, -hy, hz), (-hx, -hy, hz)]),
    }
    for name, (normal, pts) in faces.items():
        if dot3(world(normal), towards) > 1e-6:
            shapes[name] = flat(pts)
    if "top" in shapes:  # the chip and connector are on the component side (as in board.obj)
        shapes["chip"] = flat([(-0.06, 0.06, hz), (0.06, 0.06, hz), (0.06, 0.18, hz), (-0.06, 0.18, hz)])
        shapes["connector"] = flat([(-0.07, -hy, hz), (0.07, -hy, hz), (0.07, -hy + 0.07, hz), (-0.07, -hy + 0.07, hz)])
    face_z = hz if "top" in shapes else -hz  # the axis marks on the face in view
    ox, oy = AXIS_ORIGIN_M  # off the centre, where "up" starts on a flat board, and clear of the chip
    shapes["axis_x"] = flat([(ox, oy, face_z), (ox + 0.24, oy, face_z)])
    shapes["axis_y"] = flat([(ox, oy, face_z), (ox, oy + 0.28, face_z)])
    # "up" rises from the board's highest point: the edge or corner to lift
    ends = [world(c) for c in corners]
    high_m = max(p[2] for p in ends)
    highest = [p for p in ends if p[2] > high_m - 1e-6]
    top = tuple(sum(p[k] for p in highest) / len(highest) for k in range(3))
    shapes["up"] = [view.project(top), view.project((top[0], top[1], top[2] + UP_ARROW_M))]
    return shapes


def _poly(pts, style: str) -> str:
    return f"<polygon points='{' '.join(f'{x:.3f},{y:.3f}' for x, y in pts)}' style='{style}'/>"


def _arrow(pts, colour: str, letter: str | None = None) -> str:
    (x0, y0), (x1, y1) = pts
    out = (f"<line x1='{x0:.3f}' y1='{y0:.3f}' x2='{x1:.3f}' y2='{y1:.3f}' stroke='{colour}' stroke-width='0.035' "
           f"stroke-linecap='round'/>")
    dx, dy = x1 - x0, y1 - y0
    n = max((dx * dx + dy * dy) ** 0.5, 1e-9)
    ux, uy = dx / n, dy / n
    head = [(x1, y1), (x1 - 0.09 * ux - 0.05 * uy, y1 - 0.09 * uy + 0.05 * ux),
            (x1 - 0.09 * ux + 0.05 * uy, y1 - 0.09 * uy - 0.05 * ux)]
    out += _poly(head, f"fill:{colour}")
    if letter is not None:
        out += (f"<text x='{x1 + 0.09 * ux:.3f}' y='{y1 + 0.09 * uy + 0.065:.3f}' font-size='0.19' "
                f"font-family='sans-serif' font-weight='bold' fill='{colour}' stroke='#1b4d2a' stroke-width='0.035' "
                f"paint-order='stroke' text-anchor='middle'>{letter}</text>")
    return out


FACE_STYLES = {
    "top": "fill:#2b8a3e;stroke:#1b4d2a;stroke-width:0.015",
    "bottom": "fill:#74a97f;stroke:#1b4d2a;stroke-width:0.015",
    "edge": "fill:#1b4d2a;stroke:#1b4d2a;stroke-width:0.015",
}


@functools.lru_cache(maxsize=64)
def pose_picture_svg(pose: GuidedPose, size_px: int = 64) -> str:
    """A small picture of the board in `pose`: table, board (component side green with its chip), X and Y, up."""
    # cached: the twelve pictures never change, and drawing them took ~0.7 ms of every control tab's panel refresh
    shapes = picture_points(pose)
    body = [_poly(shapes["table"], "fill:#dee2e6;stroke:#adb5bd;stroke-width:0.01")]
    for name in ("bottom", "edge+x", "edge-x", "edge+y", "edge-y", "top"):
        if name in shapes:
            body.append(_poly(shapes[name], FACE_STYLES.get(name, FACE_STYLES["edge"])))
    if "chip" in shapes:
        body.append(_poly(shapes["chip"], "fill:#212529"))
        body.append(_poly(shapes["connector"], "fill:#ced4da"))
    body.append(_arrow(shapes["axis_x"], "#f8f9fa", "X"))
    body.append(_arrow(shapes["axis_y"], "#f8f9fa", "Y"))
    body.append(_arrow(shapes["up"], "#1c7ed6"))
    x, y, w, h = VIEW_BOX
    return (f"<svg xmlns='http://www.w3.org/2000/svg' viewBox='{x} {y} {w} {h}' width='{size_px}' "
            f"height='{size_px * h / w:.0f}' "
            f"role='img' aria-label='{esc(pose.name)}' style='display:block;margin:0 auto;max-width:100%'>"
            + "".join(body) + "</svg>")


def cell_state(guided: GuidedState | None, index: int) -> str:
    """DONE, CURRENT or LEFT for pose `index` (all LEFT before a capture starts)."""
    if guided is None:
        return LEFT
    if index < len(guided.captured) and guided.captured[index]:
        return DONE
    return CURRENT if guided.step == index else LEFT


def _current_words(g: GuidedState) -> str:
    words = g.phase.words
    if g.progress > 0:
        words += f" · {100 * g.progress:.0f} %"
    return words


def pose_cell_html(pose: GuidedPose, state: str, guided: GuidedState | None) -> str:
    mark = "✓" if state == DONE else ("▶" if state == CURRENT else "")
    words = _current_words(guided) if state == CURRENT and guided is not None else STATE_WORDS[state]
    tip = f" title='{esc(guided.message)}'" if state == CURRENT and guided is not None else ""
    colour = "#2b8a3e" if state == DONE else ("#1864ab" if state == CURRENT else "#868e96")
    opacity = "" if state != LEFT else "opacity:0.6"
    return (f"<div data-capture-cell='{pose.index}' data-state='{state}'{tip} style='{_CELL};{_STYLE[state]}'>"
            f"<div style='display:flex;justify-content:space-between;font-weight:bold'>"
            f"<span>{pose.index + 1}</span><span style='color:{colour}'>{mark}</span></div>"
            f"<div style='{opacity}'>{pose_picture_svg(pose)}</div>"
            f"<div data-capture-name style='{_WRAP};font-weight:600'>{esc(pose.name)}</div>"
            f"<div data-capture-words style='{_WRAP};color:{colour}'>{esc(words)}</div></div>")


def summary_words(guided: GuidedState | None) -> str:
    if guided is None:
        return "Accelerometer poses: not started. Start the capture to be asked for each pose."
    done = sum(guided.captured)
    left = len(guided.captured) - done - (1 if guided.step is not None else 0)
    now = "1 asked now" if guided.step is not None else "none asked"
    return f"Accelerometer poses: {done} captured · {now} · {left} to do"


def pose_grid_html(cal: CalibrationView, poses: tuple[GuidedPose, ...] = GUIDED_POSES) -> str:
    """The 12 poses, four to a row: a picture, the name and the state of each (the current one highlighted)."""
    g = cal.guided
    cells = "".join(pose_cell_html(p, cell_state(g, p.index), g) for p in poses)
    return (f"<div style='{PANEL_INSET}'>"
            f"<div data-capture-summary style='font-size:12px;margin:0 0 4px;{_WRAP}'>{esc(summary_words(g))}</div>"
            f"<div data-capture-grid style='display:grid;grid-template-columns:repeat(4,minmax(0,1fr));gap:4px;"
            f"max-width:100%;box-sizing:border-box'>{cells}</div></div>")


def _vec_words(v) -> str:
    return ", ".join(f"{c:.3f}" for c in v) + " °/s"


def gyro_state(cal: CalibrationView) -> tuple[str, str]:
    """The gyro offset's (cell state, words): measuring N % / measured (values) / in use (values) / not measured."""
    if cal.gyro_measuring:
        if cal.gyro_measured is not None:
            return DONE, f"Measured {_vec_words(cal.gyro_measured.offset_dps)}: accept it to use it"
        why = f" ({cal.gyro_reason})" if cal.gyro_reason else ""
        return CURRENT, f"Measuring {100 * cal.gyro_progress:.0f} %, keep the board still{why}"
    if cal.gyro is not None:
        return DONE, f"In use: {_vec_words(cal.gyro.offset_dps)}"
    return LEFT, "Not measured"


def gyro_cell_html(cal: CalibrationView) -> str:
    """One more cell, as wide as the grid: the gyro offset's state in words."""
    state, words = gyro_state(cal)
    mark = "✓" if state == DONE else ("▶" if state == CURRENT else "")
    return (f"<div style='{PANEL_INSET}'>"
            f"<div data-capture-gyro data-state='{state}' style='{_CELL};{_STYLE[state]};display:flex;gap:6px;"
            f"align-items:center;text-align:left;margin:4px 0'>"
            f"<div style='flex:0 0 auto'>{pose_picture_svg(GUIDED_POSES[0], 40)}</div>"
            f"<div style='min-width:0;flex:1 1 auto;{_WRAP}'><b>Gyro offset</b> {mark}<br>{esc(words)}</div></div></div>")


PANEL_INSET = "padding:0 10px;box-sizing:border-box"
"""The panel's buttons keep 10 px (Mantine's xs) from its sides, clear of its overlaid scrollbar; so do the cells."""


def capture_html(cal: CalibrationView) -> str:
    """The grid, then the gyro offset cell below it."""
    return pose_grid_html(cal) + gyro_cell_html(cal)
