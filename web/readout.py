"""The pose readout as HTML: yaw, pitch, roll and compass in fixed cells, |B|, |g| and the magnetic line.

One function draws it at any size: the panel's (above the tabs, so every tab shows it) and the demo's
large one. Everything here is pure (snapshot in, HTML out), so it is tested without a browser.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass

import numpy as np

from studio.fusion import NXP_ALGORITHMS
from studio.magnetic_state import MagneticState, magnetic_state
from studio.pipeline import CHART_INDEX, StudioSnapshot
from web.status import status_level


@dataclass(frozen=True, slots=True)
class ReadoutSize:
    """How large the readout is drawn."""

    value_px: int
    """Font size of the four angles, CSS px."""
    label_px: int
    """Font size of the labels above them and of the |B|, |g| and magnetic lines, CSS px."""
    gap_px: int
    """Space between cells, CSS px (the cells wrap onto a second row rather than clip)."""


PANEL = ReadoutSize(value_px=16, label_px=11, gap_px=4)
"""Above the panel's tabs: the four cells fit one row of viser's "medium" control width."""
DEMO = ReadoutSize(value_px=56, label_px=18, gap_px=16)
"""The demo's numerals, legible across a room (four cells in a row along the foot of the page, web.app)."""

CELL_WIDTH_CH = 8.0
"""Width of one angle cell in `ch` of its own font: the widest value, '-179.9°', is seven glyphs, none
wider than a tabular digit, and the spare ch absorbs the bold weight, so it never reaches the next cell."""


@dataclass(frozen=True, slots=True)
class ReadoutValues:
    """What the readout shows. Angles are None before the selected algorithm has a pose."""

    yaw_deg: float | None
    pitch_deg: float | None
    roll_deg: float | None
    compass_deg: float | None
    field_ut: float
    """|B| of the newest calibrated magnetometer reading, µT (NaN: none yet)."""
    accel_g: float
    """|g| of the newest calibrated accelerometer reading, g (NaN: none yet)."""
    magnetic: MagneticState
    waiting: str = ""
    """Why there is no pose yet (the studio's status, plain text); empty once there is one."""


def _latest_finite(snap: StudioSnapshot, column: str) -> float:
    """The newest finite value of a chart column: the magnetometer often runs slower than the other
    sensors, so the newest row alone would blank |B| every other refresh."""
    values = snap.chart[:, CHART_INDEX[column]] if len(snap.chart) else np.zeros(0)
    finite = values[np.isfinite(values)]
    return float(finite[-1]) if len(finite) else math.nan


def magnetic_status(snap: StudioSnapshot) -> MagneticState:
    """The magnetic state of `snap`: the pipeline's, held against flicker; worded here, unheld, only
    before a pose (nothing to hold yet) or for a snapshot made without a reader."""
    if snap.magnetic is not None:
        return snap.magnetic
    return magnetic_state(snap.algorithm, snap.orientations.get(snap.algorithm), snap.calibration, snap.mag_check)


def readout_values(snap: StudioSnapshot, display_error: str | None = None) -> ReadoutValues:
    """The readout's values from a snapshot (`display_error`: the page's own failure, if any)."""
    o = snap.orientations.get(snap.algorithm)
    field_ut, accel_g = _latest_finite(snap, "mag_norm_ut"), _latest_finite(snap, "accel_norm_g")
    if o is None:
        _, why = status_level(snap, display_error)
        if snap.nxp_compiling and snap.algorithm in NXP_ALGORITHMS and not display_error:
            why = (f"NXP's V7 code for {snap.algorithm} is being compiled (once per computer, up to a minute "
                   "or two); the studio's own algorithms already run")
        return ReadoutValues(None, None, None, None, field_ut, accel_g, magnetic_status(snap), why)
    return ReadoutValues(o.yaw_deg, o.pitch_deg, o.roll_deg, o.compass_deg, field_ut, accel_g, magnetic_status(snap))


MAG_COLOURS = {"calibrated": "#2b8a3e", "calibrating": "#1971c2", "uncalibrated": "#868e96", "disturbed": "#c92a2a", "not used": "#868e96"}
"""Uncalibrated is grey, not a warning: a board fresh out of the box is not at fault."""


def _cell(label: str, value: str, size: ReadoutSize) -> str:
    return (f"<div data-readout-cell='{label}' style='width:{CELL_WIDTH_CH}ch;font-size:{size.value_px}px;"
            "text-align:center;flex:none'>"
            f"<div style='font-size:{size.label_px}px;color:#868e96;line-height:1.2'>{html.escape(label)}</div>"
            f"<div style='font-weight:700;font-variant-numeric:tabular-nums;line-height:1.15;white-space:nowrap'>"
            f"{html.escape(value)}</div></div>")


def _angle(value: float | None) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.1f}°"


def _norm(value: float, unit: str, digits: int) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{digits}f} {unit}"


def values_html(v: ReadoutValues, size: ReadoutSize) -> str:
    """The readout of `v` at `size`: each angle in its own fixed-width cell, then |B|, |g| and the magnetic line."""
    small = f"font-size:{size.label_px}px;line-height:1.35"
    if v.yaw_deg is None:
        top = (f"<div data-readout-waiting style='font-size:{size.label_px + 2}px'>No pose yet: "
               f"{html.escape(v.waiting or 'waiting for the first sample')}</div>")
    else:
        cells = "".join(_cell(label, _angle(value), size) for label, value in (
            ("yaw", v.yaw_deg), ("pitch", v.pitch_deg), ("roll", v.roll_deg), ("compass", v.compass_deg)))
        top = (f"<div style='display:flex;flex-wrap:wrap;justify-content:space-around;"
               f"gap:{size.gap_px}px'>{cells}</div>")
    norms = (f"<div style='{small};text-align:center;font-variant-numeric:tabular-nums'>"
             f"|B| {_norm(v.field_ut, 'µT', 1)} · |g| {_norm(v.accel_g, 'g', 3)}</div>")
    mag = magnetic_line_html(v.magnetic, f"{small};text-align:center")
    return f"<div data-readout style='padding:4px 0'>{top}{norms}{mag}</div>"


def magnetic_line_html(m: MagneticState, style: str, where: str = "readout") -> str:
    """The magnetic line, on one line whatever it says ("…" when it is too long; all of it, the whole
    reason included, in its tooltip): the state in its colour, the dip (positive down) and a few words.
    The readout and the Mag cal banner both draw it (`where`: its data attribute's name), so they say the same."""
    tooltip = f"magnetic: {m.state}" + (f" ({m.reason})" if m.reason else "")
    dip = f" · dip {m.dip_deg:.1f}°" if math.isfinite(m.dip_deg) else ""
    return (f"<div data-{where}-magnetic='{html.escape(m.state)}' title='{html.escape(tooltip)}' "
            f"style='{style};white-space:nowrap;overflow:hidden;text-overflow:ellipsis'>"
            f"magnetic: <b style='color:{MAG_COLOURS.get(m.state, '#868e96')}'>{html.escape(m.state)}</b>"
            f"<span data-magnetic-dip>{html.escape(dip)}</span>"
            + (f" ({html.escape(m.short)})" if m.short else "") + "</div>")


def readout_html(snap: StudioSnapshot, size: ReadoutSize, display_error: str | None = None) -> str:
    """The readout of `snap` at `size` (PANEL or DEMO)."""
    return values_html(readout_values(snap, display_error), size)
