"""What the Fusion tab shows to compare algorithms: ghost colours and label places, the table, frame notes.

Pure functions (no viser): the pose view and the panel call them, the tests call them without a browser.
"""

from __future__ import annotations

import html
import math
import zlib
from dataclasses import dataclass

from studio.rotations import quat_angle_between_deg
from studio.fusion.frames import FRAMES, enu_quat_from_frame
from studio.pipeline import BOARD_FUSION
from studio.samples import Orientation

RGB = tuple[int, int, int]

GHOST_PALETTE: dict[str, RGB] = {
    "tilt": (31, 119, 180),
    "compass2d": (255, 127, 14),
    "gyro": (44, 160, 44),
    "ecompass": (214, 39, 40),
    "kalman6": (148, 103, 189),
    "kalman9": (140, 86, 75),
    "vqf": (227, 119, 194),
    "vqf6d": (127, 127, 127),
    "fusion": (188, 189, 34),
    "fusion6d": (23, 190, 207),
    BOARD_FUSION: (20, 20, 20),
    # NXP V7 as on the board: Tableau 20's light tones, Q9 a deep orange to stand out beside the board's black
    "Q3": (174, 199, 232),
    "Q3M": (255, 187, 120),
    "Q3G": (152, 223, 138),
    "Q6MA": (255, 152, 150),
    "Q6AG": (197, 176, 213),
    "Q9": (217, 95, 2),
}
"""A fixed colour per comparable algorithm (Tableau 10 plus black, then NXP's), so a ghost looks the same in
every tab and session. Its order is also each ghost's label slot."""

UNKNOWN_COLOUR: RGB = (90, 90, 90)

LABEL_RING_M = 0.75
"""Radius of the helix of ghost labels around the board (the PCB reaches 0.4 from its centre)."""
LABEL_BASE_M, LABEL_RISE_M = 0.2, 0.08
"""The first label's height and how much higher each next slot's is."""
_SLOTS = 12  # directions round the ring; a slot past them repeats a direction 0.96 m higher
_STRIDE = 5  # consecutive slots 150° apart (5 and 12 coprime: every direction once)


def ghost_colour(name: str) -> RGB:
    return GHOST_PALETTE.get(name, UNKNOWN_COLOUR)


def ghost_slot(name: str) -> int:
    """The label slot of `name`: its place in GHOST_PALETTE (a name outside it gets a stable hashed slot)."""
    names = list(GHOST_PALETTE)
    # zlib.crc32, not hash(): hash() of a str changes from one process to the next.
    return names.index(name) if name in names else zlib.crc32(name.encode()) % _SLOTS


def label_reach_m() -> float:
    """How far from the board's centre any ghost's label stands, m: every palette slot and every hashed one."""
    slots = set(range(_SLOTS)) | {ghost_slot(name) for name in GHOST_PALETTE}
    return max(math.dist(label_position_m(slot), (0.0, 0.0, 0.0)) for slot in slots)


def label_position_m(slot: int) -> tuple[float, float, float]:
    """Where a ghost's label sits in the scene (ENU, metres): on a helix round the board, one direction and one
    height per slot.

    The labels stay put in the world rather than turning with their ghosts, because ghosts that point
    different ways could otherwise carry two labels onto the same spot. Each slot is higher than the last
    and 150° round from it, so labels stand apart on screen from the studio's camera, not only in 3D."""
    azimuth = 2.0 * math.pi * (slot * _STRIDE % _SLOTS) / _SLOTS
    return (LABEL_RING_M * math.cos(azimuth), LABEL_RING_M * math.sin(azimuth), LABEL_BASE_M + LABEL_RISE_M * slot)


@dataclass(frozen=True)
class CompareRow:
    """One algorithm's line in the comparison table."""

    name: str
    yaw_deg: float
    pitch_deg: float
    roll_deg: float
    difference_deg: float
    """Rotation angle of q_selected⁻¹ ⊗ q_this (0 for the selected algorithm itself)."""


def compare_rows(orientations: dict[str, Orientation], selected: str, shown: list[str]) -> list[CompareRow]:
    """The selected algorithm first, then each shown one that has an orientation, in `shown`'s order."""
    base = orientations.get(selected)
    if base is None:
        return []
    base_q = enu_quat_from_frame(base.frame, base.quat_wxyz)
    rows = []
    for name in [selected] + [n for n in shown if n != selected]:
        o = orientations.get(name)
        if o is None:
            continue
        # via board→ENU, so that two estimators reporting in different frames still compare
        diff = 0.0 if name == selected else quat_angle_between_deg(base_q, enu_quat_from_frame(o.frame, o.quat_wxyz))
        rows.append(CompareRow(name, o.yaw_deg, o.pitch_deg, o.roll_deg, diff))
    return rows


def _swatch(colour: RGB | None) -> str:
    """A small colour square; an outlined white one stands for the solid (selected) board."""
    fill = "#fff" if colour is None else "#%02x%02x%02x" % colour
    return (f"<span style='display:inline-block;width:10px;height:10px;background:{fill};"
            "border:1px solid #555;margin-right:3px;vertical-align:middle'></span>")


def legend_html(selected: str, ghosts: list[str]) -> str:
    """Which colour is which ghost; the selected algorithm is the solid board."""
    if not ghosts:
        return ""
    items = [f"{_swatch(None)}{html.escape(selected)} (solid board)"]
    items += [f"{_swatch(ghost_colour(n))}{html.escape(n)}" for n in ghosts if n != selected]
    return "<div style='font-size:12px'>" + " &nbsp;".join(items) + "</div>"


def compare_table_html(rows: list[CompareRow]) -> str:
    """The comparison table: yaw, pitch, roll and the difference from the selected (first) row."""
    if len(rows) < 2:
        return ""
    cells = "".join(
        f"<tr><td style='text-align:left'>{_swatch(None if i == 0 else ghost_colour(r.name))}"
        f"{html.escape(r.name)}</td>"
        f"<td>{r.yaw_deg:.1f}</td><td>{r.pitch_deg:.1f}</td><td>{r.roll_deg:.1f}</td>"
        f"<td>{'selected' if i == 0 else f'{r.difference_deg:.1f}'}</td></tr>"
        for i, r in enumerate(rows))
    return ("<style>.compare-table td, .compare-table th {padding: 0 0 0 6px}</style>"
            "<table style='font-size:12px;border-collapse:collapse;text-align:right' class='compare-table'>"
            "<tr><th style='text-align:left'>algorithm</th><th>yaw °</th><th>pitch °</th><th>roll °</th>"
            "<th title='rotation angle from the selected algorithm'>Δ °</th></tr>"
            + cells + "</table>")


@dataclass(frozen=True)
class FrameNote:
    """How a frame's yaw relates to the compass heading (NXP reference §3.8, studio/fusion/frames.py)."""

    frame: str
    yaw_turns: str
    """The way yaw grows as the board turns, seen from above: "clockwise" or "anticlockwise"."""
    text: str


FRAME_NOTES: dict[str, FrameNote] = {
    "NED": FrameNote("NED", "clockwise",
                     "NED: yaw ψ is the heading of device x (= board y), clockwise from north; compass = yaw."),
    "Android": FrameNote("Android", "clockwise",
                         "Android: yaw ψ is the heading of board y, clockwise from north; compass = yaw."),
    "Win8": FrameNote("Win8", "anticlockwise",
                      "Win8: yaw ψ is the heading of board y anticlockwise from north, the other way round "
                      "from a compass: compass = 360° − yaw (so yaw 298.6° is compass 61.4°)."),
}


def frame_notes_html(frame: str) -> str:
    """One line per frame on yaw versus compass; the frame in use is bold."""
    lines = [(f"<b>{html.escape(n.text)}</b>" if n.frame == frame else html.escape(n.text))
             for n in (FRAME_NOTES[f] for f in FRAMES)]
    return "<div style='font-size:11px;color:#495057'>" + "<br>".join(lines) + "</div>"


def frame_axes_text(frame: str) -> str:
    """Which axes a vector in `frame`'s device axes is given in (the estimators' gyro offsets are)."""
    if frame == "NED":
        return "frame axes (NED x, y, z = board y, x, −z)"
    return f"frame axes ({html.escape(frame)} x, y, z = board x, y, z)"


BOARD_AXES_TEXT = "board axes (x, y, z)"
"""Vectors in the board's own axes: the calibrations."""


def comparison_html(orientations: dict[str, Orientation], selected: str, shown: list[str]) -> str:
    """The Fusion tab's comparison block: the colour legend of the ghosts, then the table."""
    return legend_html(selected, shown) + compare_table_html(compare_rows(orientations, selected, shown))
