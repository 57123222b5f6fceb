"""Helpers for reading what the viser page shows (used by the browser tests)."""

from __future__ import annotations

import struct
import time
from typing import Callable

from tests.waiting import wait_until

BOARD_QUAT_JS = """(name) => {
  const m = window.__viserMutable; if (!m) return null;
  const o = m.nodeRefFromName[name]; if (!o) return null;
  const q = o.quaternion; return [q.w, q.x, q.y, q.z];
}"""

UPLOT_LENGTHS_JS = """() => {
  const tp = window.__viserTestpoints; if (!tp || !tp.uplots) return [];
  return Object.values(tp.uplots).map(u => (u.chart && u.chart.data && u.chart.data[0]) ? u.chart.data[0].length : 0);
}"""


PANEL_BUILT_JS = ("() => document.body.textContent.includes('Status:') || "
                  "document.querySelector('[data-readout], [data-demo-keys]') !== null")
"""True once the tab's own panel is on the page (web.panel's status line, or the demo's readout), shown or not."""


def open_studio(page, url: str, timeout_ms: int = 120000) -> None:
    """Opens the studio's page at `url` and waits for the shared board and the tab's own panel (a page
    drawn in software WebGL on a loaded machine took 23-51 s for that)."""
    page.goto(url)
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=timeout_ms)
    page.wait_for_function(f"() => ({BOARD_QUAT_JS})('/board') !== null", timeout=timeout_ms)
    # the shared scene's board comes first: the tab's own panel (its status line, or the demo's readout) after it
    page.wait_for_function(PANEL_BUILT_JS, timeout=timeout_ms)


NOTICE_CLOSE = ".mantine-Notification-closeButton"
NOTICE_GONE_MS = 5000
"""How long a closed notice may take to slide out, ms."""


CLOSE_NOTICES_JS = f"""() => {{ const b = [...document.querySelectorAll('{NOTICE_CLOSE}')];
  b.forEach(e => e.click()); window.__studioDismissed = b; return b.length; }}"""
"""Presses the close button of every notice on the page (DOM clicks); how many."""


def dismiss_notifications(page, wait_ms: int = 5000) -> int:
    """Closes viser's notices (the software-WebGL one appears a moment after connecting); returns how many.

    DOM clicks on their close buttons: playwright's click first waits for a still layout, which a page drawn
    in software WebGL on a loaded machine gives only seconds later (a call took 5-20 s, and its 1 s click
    timed out and left the notice up). viser shows its notice as the page starts, so it is usually there by
    now and closed at once; only a page without one waits (up to `wait_ms`) for one to come. A later call,
    once viser's notice came and went, passes wait_ms=0: it closes what is up and waits for none."""
    closed = page.evaluate(CLOSE_NOTICES_JS)
    if not closed:
        if wait_ms <= 0:  # (a playwright timeout of 0 would wait without end)
            return 0
        try:
            page.wait_for_function(f"() => document.querySelector('{NOTICE_CLOSE}') !== null", polling=100,
                                   timeout=wait_ms)
        except Exception:
            return 0
        closed = page.evaluate(CLOSE_NOTICES_JS)
    try:  # gone, not just pressed: a notice sliding out still covers what is under it (a newer one may stay)
        page.wait_for_function("() => window.__studioDismissed.every(e => !e.isConnected)", polling=100,
                               timeout=NOTICE_GONE_MS)
    except Exception:
        pass
    return closed


PRESS_POINT_JS = """(el) => {
  // Where a press would land on `el`, or null while it is hidden or something else covers its centre.
  if (!el.isConnected || el.offsetParent === null) return null;
  el.scrollIntoView({block: 'center'});
  const r = el.getBoundingClientRect(), x = r.left + r.width / 2, y = r.top + r.height / 2;
  // still where the previous poll saw it: the panel's layout jumps while viser fills it (its own block of
  // scene controls stands above the status line for a moment), and a press at a stale point misses
  const key = [r.left, r.top, r.width, r.height].join(','), settled = el.__studioPressRect === key;
  el.__studioPressRect = key;
  const hit = document.elementFromPoint(x, y);
  if (!(settled && r.width > 0 && r.height > 0 && hit !== null && el.contains(hit))) return null;
  // about to be pressed: note where the press's events go (capturing, so that no handler can hide them)
  // (added again each time, a no-op for the same listener: a document rewritten in place drops them)
  const w = window;
  w.__studioNote = w.__studioNote || (e => { w.__studioPressed[e.type] = e.target; });
  w.__studioPressed = {pointerdown: null, click: null};
  for (const type of ['pointerdown', 'click']) w.addEventListener(type, w.__studioNote, true);
  return [x, y];
}"""
PRESS_POLL_MS = 250
"""Between the polls of PRESS_POINT_JS, ms: an element pressed has stood still for at least this long."""

PRESS_LANDED_JS = """(el) => {
  // Whether the press went to `el`: null until its pointerdown is in, then 'on', 'unknown' or what it hit.
  const seen = window.__studioPressed;
  if (!seen || !seen.pointerdown) return null;
  if (!el.isConnected) return 'unknown';  // re-drawn: the press may have gone to its successor
  // inside it, around it (a handler there may act for it) or a label of it: the press may have been taken
  const near = t => t !== null && (el.contains(t) || t.contains(el)
    || (t.closest('label') !== null && t.closest('label').control != null && el.contains(t.closest('label').control)));
  if (near(seen.pointerdown) || near(seen.click)) return 'on';
  const t = seen.pointerdown;
  return t.tagName.toLowerCase() + (t.id ? '#' + t.id : '') + ' "' + (t.textContent || '').trim().slice(0, 30) + '"';
}"""
"""Where the last press went, seen by the page: a press whose events all went to an unrelated element was
not taken by the target (safe to press again at once); any other is, or may be."""

PRESS_SEEN_MS = 10000
"""How long the page may take to report the events of a press it was sent (a press is acknowledged when the
page has handled it, so this is only a bound), ms."""

PRESS_GRACE_S = 2.0
"""How long `done` may take before `press` asks the page where the press went, s (most presses are taken
within it, and asking costs a round trip to a page that may be slow to answer)."""

MISSES = 10
"""How many presses that went elsewhere `press` repeats at once (each after the target stood still again)."""

TAB_SELECTED_JS = """(name) => [...document.querySelectorAll('[role=tab]')].some(t => t.title === name
  && t.getAttribute('aria-selected') === 'true')"""


def press(page, target, done: Callable[[], object], timeout_ms: int = 60000, tries: int = 3) -> None:
    """A real mouse press on `target` (a locator), repeated (at most `tries` times) until `done()` holds.

    Not locator.click(): its wait for a still element counts animation frames, which software WebGL on a
    loaded machine delivers one or two a second, and its wait for the page to take the press outlasts a
    30 s timeout when the press opens a tab viser builds on its first visit. viser's tabs answer pointer
    events only (no click handler), so the press is a real one, at the element's centre once nothing
    covers it; on such a machine a press can also come to nothing, hence `done` and the retry.

    The page reports where each press went: one not taken within PRESS_GRACE_S whose events all went to
    an unrelated element (the layout moved between the last look and the press) is repeated at once; one
    that went to the target (or may have) is given up to 30 s for `done` before it is repeated, so that a
    slow answer is not toggled back."""
    deadline = time.monotonic() + timeout_ms / 1000
    landed: list[str] = []

    def left_ms() -> float:
        return max(1000.0, (deadline - time.monotonic()) * 1000)

    taken = misses = 0
    while taken < tries:
        element = target.element_handle(timeout=left_ms())
        x, y = page.wait_for_function(f"(el) => ({PRESS_POINT_JS})(el)", arg=element, polling=PRESS_POLL_MS,
                                      timeout=left_ms()).json_value()
        page.mouse.click(x, y)
        if wait_until(done, PRESS_GRACE_S, poll_s=0.05):  # most presses: no need to ask where it went
            return
        try:
            went = page.wait_for_function(f"(el) => ({PRESS_LANDED_JS})(el)", arg=element, polling=50,
                                          timeout=min(PRESS_SEEN_MS, left_ms())).json_value()
        except Exception:  # the page did not say (busy, or navigating): as if taken
            went = "unknown"
        landed.append(went)
        if went not in ("on", "unknown"):
            misses += 1
            if misses > MISSES or time.monotonic() > deadline:
                break
            continue  # nothing of the target's got the press: press again
        taken += 1
        # a tab viser builds on its first visit can take tens of seconds to show on a loaded machine
        if wait_until(done, min(30.0, left_ms() / 1000), poll_s=0.05):
            return
    raise AssertionError(f"pressing {target} did nothing; the presses went to: {landed}")


def open_tab(page, name: str, timeout_ms: int = 120000) -> None:
    """Opens the control panel's tab `name` as a user does (a press on it) and waits until it is the open one."""
    press(page, page.locator(f"[role=tab][title='{name}']"),
          lambda: page.evaluate(TAB_SELECTED_JS, name), timeout_ms)


def board_quat(page) -> list[float] | None:
    return page.evaluate(BOARD_QUAT_JS, "/board")


def uplot_lengths(page) -> list[int]:
    return page.evaluate(UPLOT_LENGTHS_JS)

LABEL_TEXT_JS = """(name) => { const n = window.__viserSceneTree.getState()[name];
  return n && n.message && n.message.props ? n.message.props.text : null; }"""


def wait_for_label(page, name: str, text: str, timeout_ms: int = 20000) -> None:
    """Waits until the scene label `name` says `text` (labels are drawn in WebGL, not DOM text)."""
    page.wait_for_function(f"([n, t]) => ({LABEL_TEXT_JS})(n) === t", arg=[name, text], timeout=timeout_ms)


def decode_viser_frame(data: bytes) -> tuple[float | None, list[dict]]:
    """(server send time, messages) of one viser websocket frame: u64 len(msgpack) | u64 len(zstd) | zstd(msgpack).

    The send time is the server process's time.perf_counter() (viser's `timestampSec`)."""
    import msgspec
    import zstandard

    if isinstance(data, str) or len(data) < 16:
        return None, []
    msgpack_len, zstd_len = struct.unpack_from("<QQ", data, 0)
    raw = zstandard.ZstdDecompressor().decompress(data[16:16 + zstd_len], max_output_size=max(msgpack_len, 1))
    payload = msgspec.msgpack.decode(raw)
    return payload.get("timestampSec"), payload.get("messages", [])


def record_orientations(page, name: str = "/board") -> list[tuple[float, tuple]]:
    """Starts collecting (arrival time.perf_counter(), wxyz) of every orientation of scene node `name` that
    the page receives (call before opening the page); the list grows while the page is open."""
    received: list[tuple[float, tuple]] = []

    def on_ws(ws) -> None:
        def on_frame(payload) -> None:
            for m in decode_viser_frame(payload if isinstance(payload, bytes) else b"")[1]:
                if m.get("type") == "SetOrientationMessage" and m.get("name") == name:
                    received.append((time.perf_counter(), tuple(float(c) for c in m["wxyz"])))
        ws.on("framereceived", on_frame)

    page.on("websocket", on_ws)
    return received
