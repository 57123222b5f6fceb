"""The status line every tab shows: what the studio is doing, in colour, and never "streaming" over a frozen pose.

All text from the board, the page or an exception is HTML-escaped here: the line is HTML, and none of
that text may become markup.
"""

from __future__ import annotations

import html
import re
import time

from studio.pipeline import StudioSnapshot

STALE_AFTER_S = 1.0
"""A streaming board that has sent no sample for this long (host time, s) is shown as silent (default 1)."""
STALE_PERIODS = 5
"""... or for this many of its sample periods, whichever is longer (default 5)."""
ERROR_SHOWN_S = 30.0
"""How long a failed command stays in the status line after it happened, s (default 30)."""
STATUS_LINES = 3
"""Lines the status line takes whatever it says (its longest usual states fill three in the panel)."""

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
    source = source_name(snap)
    status = snap.status.replace(snap.device_url, source) if snap.device_url else snap.status
    if not snap.reader_alive:
        return "error", status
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
                return "warning", (f"{snap.behind_s:.0f} s behind {source}: this computer cannot keep "
                                   "up with the data, so the page shows the past (fewer boards would help)")
            silent_s = now_s - latest.host_t_s
            if silent_s > stale_s:
                return "error", f"no data from {source} for {silent_s:.0f} s (the pose is not moving)"
        return "ok", status
    if status.startswith(("cannot open", "reconnecting", "stopped", "finished")):
        return "warning", status
    return "idle", status


def source_name(snap: StudioSnapshot) -> str:
    """What the studio reads, for people: a recording by its file name (its URL's path and query
    (`?speed=1&wait=page&hold=1`) are the studio's own), anything else by its URL."""
    if snap.replay is not None and snap.replay.get("file"):
        return f"the recording {snap.replay['file']}"
    return snap.device_url or ""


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
    # `snap.last_error` is not shown: a failed command is said once, in words, by its notice (above, for
    # ERROR_SHOWN_S, and as a notification); its internal form ("mag_accept: ...") stuck here for good.
    # Three lines are kept for it whatever it says: on a loaded machine it flips between "streaming" (one
    # line) and "N s behind ..." or "no data ..." (three lines in the medium panel), and each flip would move
    # the tab strip and every button below it, so a press during the move lands on the wrong tab or nothing.
    line = " · ".join(parts)
    # A fixed height, not a least one: what is longer still is cut (the whole line is its tooltip).
    return (f"<div style='font-size:13px;line-height:1.35;height:{1.35 * STATUS_LINES:.2f}em;overflow:hidden' "
            f"title='{html.escape(_plain(line), quote=True)}' data-studio-status='{level}'>"
            "<b>Status:</b> " + line + "</div>")


def _plain(markup: str) -> str:
    """The status line's text without its own span tags (everything else in it is escaped already)."""
    return html.unescape(re.sub(r"<[^>]*>", "", markup))
