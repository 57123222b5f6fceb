"""The demo's heading dial: a compass card with north up and a needle at the compass heading, as inline SVG."""

from __future__ import annotations

import math

from web.markup import esc

DIAL_PX = 240
"""Width and height of the dial, CSS px (default 240: legible across a room beside the readout)."""
CARDINALS = {0: "N", 90: "E", 180: "S", 270: "W"}


def needle_tip(compass_deg: float, centre_px: float, length_px: float) -> tuple[float, float]:
    """Where the needle points on screen: compass degrees run clockwise from north (up), and screen y grows down."""
    a = math.radians(compass_deg)
    return centre_px + length_px * math.sin(a), centre_px - length_px * math.cos(a)


def heading_dial_svg(compass_deg: float | None, size_px: int = DIAL_PX) -> str:
    """The dial for `compass_deg` (None or NaN: no heading yet, the card without a needle)."""
    c = size_px / 2.0
    rim = c - 4.0
    parts = [f"<circle cx='{c:.1f}' cy='{c:.1f}' r='{rim:.1f}' fill='#1a1b1e' stroke='#868e96' stroke-width='2'/>"]
    for deg in range(0, 360, 10):
        inner = rim - (14.0 if deg % 30 == 0 else 7.0)
        x0, y0 = needle_tip(deg, c, inner)
        x1, y1 = needle_tip(deg, c, rim)
        parts.append(f"<line x1='{x0:.1f}' y1='{y0:.1f}' x2='{x1:.1f}' y2='{y1:.1f}' stroke='#ced4da' "
                     f"stroke-width='{2 if deg % 30 == 0 else 1}'/>")
    for deg, letter in CARDINALS.items():
        x, y = needle_tip(deg, c, rim - 30.0)
        colour = "#fa5252" if letter == "N" else "#f1f3f5"
        parts.append(f"<text x='{x:.1f}' y='{y:.1f}' fill='{colour}' font-size='{size_px / 10:.0f}' "
                     "font-weight='700' text-anchor='middle' dominant-baseline='central'>"
                     f"{letter}</text>")
    if compass_deg is not None and math.isfinite(compass_deg):
        heading = compass_deg % 360.0
        tip_x, tip_y = needle_tip(heading, c, rim - 18.0)
        tail_x, tail_y = needle_tip(heading + 180.0, c, rim * 0.25)
        parts.append(f"<line x1='{c:.1f}' y1='{c:.1f}' x2='{tail_x:.1f}' y2='{tail_y:.1f}' stroke='#868e96' "
                     "stroke-width='5' stroke-linecap='round'/>")
        parts.append(f"<line data-needle='{heading:.1f}' x1='{c:.1f}' y1='{c:.1f}' x2='{tip_x:.1f}' "
                     f"y2='{tip_y:.1f}' stroke='#fa5252' stroke-width='5' stroke-linecap='round'/>")
        parts.append(f"<circle cx='{c:.1f}' cy='{c:.1f}' r='6' fill='#f1f3f5'/>")
        caption = f"{heading:.0f}°"
    else:
        caption = "no heading"
    return (f"<div data-dial style='text-align:center'><svg width='{size_px}' height='{size_px}' "
            f"viewBox='0 0 {size_px} {size_px}' role='img' aria-label='compass heading'>{''.join(parts)}</svg>"
            "<div style='font-size:28px;font-weight:700;font-variant-numeric:tabular-nums'>"
            f"{esc(caption)}</div></div>")
