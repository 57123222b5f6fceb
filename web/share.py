"""The read-only viewer link as a QR code, for a phone in the audience (the demo's Q panel)."""

from __future__ import annotations

import segno

from web.markup import esc

QR_MODULE_PX = 5
"""Size of one QR module on screen, CSS px (default 5: a 37-module code with its quiet zone is 225 px,
which a phone camera reads from a few metres off a projector)."""
QR_QUIET_ZONE_MODULES = 4
"""White border around the code, modules (ISO/IEC 18004 asks for 4)."""


def qr_svg(url: str, module_px: int = QR_MODULE_PX) -> str:
    """`url` as an inline SVG QR code, black on white (also on the demo's dark page), error correction M."""
    code = segno.make(url, error="m", micro=False)
    return code.svg_inline(scale=module_px, border=QR_QUIET_ZONE_MODULES, dark="#000", light="#fff")


def share_html(viewer_url: str | None, host: str) -> str:
    """The Q panel: the viewer link's QR code and the link as text, or why there is none."""
    if viewer_url is None:
        return ("<div data-share='none' style='font-size:14px;line-height:1.4'>No viewer link: this studio serves "
                f"on {esc(host)} only, which a phone cannot reach. Start it with <code>--host 0.0.0.0</code> to "
                "get a read-only viewer link and its QR code here.</div>")
    return ("<div data-share='qr' style='text-align:center'>"
            f"<div data-qr style='display:inline-block;line-height:0'>{qr_svg(viewer_url)}</div>"
            "<div style='font-size:13px;margin-top:6px'>Scan to watch on your phone (read-only)</div>"
            f"<div style='font-size:11px;color:#868e96;word-break:break-all'>{esc(viewer_url)}</div></div>")
