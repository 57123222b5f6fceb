"""The status line every tab shows: what the studio is doing, in colour, and never "streaming" over a frozen pose.

All text from the board, the page or an exception is HTML-escaped here: the line is HTML, and none of
that text may become markup.
"""

from __future__ import annotations

import html
import time

from studio.pipeline import StudioSnapshot

STALE_AFTER_S = 1.0
"""A streaming board that has sent no sample for this long (host time, s) is shown as silent (default 1)."""
STALE_PERIODS = 5
"""... or for this many of its sample periods, whichever is longer (default 5)."""
ERROR_SHOWN_S = 30.0
"""How long a failed command stays in the status line after it happened, s (default 30)."""
STATUS_LINES = 3
"""Lines the status line keeps free whatever it says (its longest usual states fill three in the panel)."""

COLOURS = {"ok": "#2b8a3e", "warning": "#e67700", "error": "#c92a2a", "idle": "#495057"}
NOTICE_COLOURS = {"error": "red", "warning": "orange", "info": "teal"}


def notice_colour(level: str) -> str:
    """viser's notification colour for a notice level."""
    return NOTICE_COLOURS.get(level, "gray")


def status_level(snap: StudioSnapshot, display_error: str | None = None,
                 now_s: float | None = None) -> tuple[str, str]:
    """(level, text): level is "ok", "warning", "error" or "idle"; text is plain (not yet escaped)."""
    now_s = time.monotonic() if now_s is None else now_s
    if display_error:
        return "error", display_error
    if not snap.reader_alive:
        return "error", snap.status
    status = snap.status
    if status.startswith("streaming"):
        latest = snap.latest_sample
        replay = snap.replay
        if replay is not None and replay.get("paused"):
            return "idle", f"{status} · paused"
        if latest is not None and latest.host_t_s is not None:
            period = 1.0 / snap.rate_hz if snap.rate_hz > 0 else 0.0
            stale_s = max(STALE_AFTER_S, STALE_PERIODS * period)
            working = snap.handled_host_t_s is not None and now_s - snap.handled_host_t_s < stale_s
            if working and snap.behind_s > stale_s:
                # the data is there, but the studio is still working through what it read seconds ago
                return "warning", (f"{snap.behind_s:.0f} s behind {snap.device_url}: this computer cannot keep "
                                   "up with the data, so the page shows the past (fewer boards would help)")
            silent_s = now_s - latest.host_t_s
            if silent_s > stale_s:
                return "error", f"no data from {snap.device_url} for {silent_s:.0f} s (the pose is not moving)"
        return "ok", status
    if status.startswith(("cannot open", "reconnecting", "stopped", "finished")):
        return "warning", status
    return "idle", status


def status_html(snap: StudioSnapshot, display_error: str | None = None, now_s: float | None = None) -> str:
    """The status line as HTML: the state in its colour, then the most recent failed command, if recent."""
    now_s = time.monotonic() if now_s is None else now_s
    level, text = status_level(snap, display_error, now_s)
    parts = [f"<span style='color:{COLOURS[level]};font-weight:600'>{html.escape(text)}</span>"]
    check = snap.mag_check
    if check is not None and check.warn:
        # seen from every tab: a calibration that does not fit makes every heading wrong
        parts.append(f"<span style='color:{COLOURS['error']};font-weight:600'>the magnetic calibration in use "
                     "does not fit this board (see Mag cal)</span>")
    error = next((n for n in reversed(snap.notices) if n.level == "error"), None)
    if error is not None and now_s - error.host_t_s < ERROR_SHOWN_S:
        parts.append(f"<span style='color:{COLOURS['error']}'>{html.escape(error.text)}</span>")
    if snap.last_error:
        parts.append(f"<span style='color:#868e96'>last error: {html.escape(snap.last_error)}</span>")
    # Three lines are kept for it whatever it says: on a loaded machine it flips between "streaming" (one
    # line) and "N s behind ..." or "no data ..." (three lines in the medium panel), and each flip would move
    # the tab strip and every button below it, so a press during the move lands on the wrong tab or nothing.
    return (f"<div style='font-size:13px;line-height:1.35;min-height:{1.35 * STATUS_LINES:.2f}em' "
            f"data-studio-status='{level}'>"
            "<b>Status:</b> " + " · ".join(parts) + "</div>")
