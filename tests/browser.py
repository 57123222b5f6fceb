"""Helpers for reading what the viser page shows (used by the browser tests)."""

from __future__ import annotations

BOARD_QUAT_JS = """(name) => {
  const m = window.__viserMutable; if (!m) return null;
  const o = m.nodeRefFromName[name]; if (!o) return null;
  const q = o.quaternion; return [q.w, q.x, q.y, q.z];
}"""

UPLOT_LENGTHS_JS = """() => {
  const tp = window.__viserTestpoints; if (!tp || !tp.uplots) return [];
  return Object.values(tp.uplots).map(u => (u.chart && u.chart.data && u.chart.data[0]) ? u.chart.data[0].length : 0);
}"""


def open_studio(page, url: str, timeout_ms: int = 30000) -> None:
    page.goto(url)
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=timeout_ms)
    page.wait_for_function(f"() => ({BOARD_QUAT_JS})('/board') !== null", timeout=timeout_ms)


def dismiss_notifications(page) -> None:
    """Closes viser's notices (e.g. the software-WebGL one) so screenshots show the studio."""
    for button in page.locator(".mantine-Notification-closeButton, .mantine-Notifications-root button").all():
        try:
            button.click(timeout=1000)
        except Exception:
            pass


def board_quat(page) -> list[float] | None:
    return page.evaluate(BOARD_QUAT_JS, "/board")


def uplot_lengths(page) -> list[int]:
    return page.evaluate(UPLOT_LENGTHS_JS)
