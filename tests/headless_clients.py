"""Headless websocket tabs for tests and benchmarks/web.py: many cheap clients that read every message, no rendering.

Each client opens the studio's websocket as its page would (the studio's own Origin, viser's subprotocol,
a LAN token in the URL when given), sends the camera message a page sends first, then reads and decodes
every frame. It records when its panel arrived (the status line's first message) and every `/board` pose
of the scene it sees: its own (client-scoped) `/board` once the studio sent it one, else the shared one.

    python -m tests.headless_clients URL --control N --viewer-url URL --viewers M --seconds S

prints `start` when every client has its panel and a pose (then S seconds are counted), then one JSON line:
each tab's pose rate and panel delay, and the panel delay of one more control tab opened after the count.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import threading
import time
from dataclasses import dataclass, field
from urllib.parse import urlsplit

import msgspec
import viser

from tests.browser import decode_viser_frame

SUBPROTOCOL = f"viser-v{viser.__version__}"
CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 3.0], "fov": 1.3,
          "near": 0.01, "far": 1000.0, "image_height": 500, "image_width": 800, "look_at": [0.0, 0.0, 0.0],
          "up_direction": [0.0, 0.0, 1.0]}
"""What a page sends first: viser builds a tab's GUI once it knows the tab's camera."""
STATUS_MARK = "Status:"
"""The status line's first content (web.panel): its arrival is the panel being ready."""


@dataclass
class TabRecord:
    """What one headless tab saw (filled in while it reads)."""

    role: str
    opened_s: float | None = None
    """time.monotonic() when the websocket opened."""
    panel_s: float | None = None
    """time.monotonic() when the status line arrived."""
    own_board: bool = False
    """The studio gave this tab its own `/board` (a control tab's scene)."""
    poses_s: list[float] = field(default_factory=list)
    """time.monotonic() of each pose of the `/board` this tab shows."""
    notifications: list[str] = field(default_factory=list)
    """Titles and bodies of the notifications it was sent."""
    folders: dict[str, tuple[str, bool]] = field(default_factory=dict)
    """uuid -> (label, shown) of each GUI folder it was sent, `shown` as its latest `visible` says."""
    gui_created: set[str] = field(default_factory=set)
    """uuids of the GUI components it was sent."""
    stray_updates: int = 0
    """GUI updates it was sent for a component not sent yet (viser's page drops them)."""
    error: str | None = None

    @property
    def panel_delay_s(self) -> float | None:
        return None if self.panel_s is None or self.opened_s is None else self.panel_s - self.opened_s

    def shown_folders(self) -> list[str]:
        """Labels of the GUI folders this tab shows."""
        return sorted(label for label, shown in self.folders.values() if shown)

    def rate_hz(self, from_s: float, to_s: float) -> float:
        return sum(from_s <= t < to_s for t in self.poses_s) / (to_s - from_s)

    def see(self, messages: list[dict], now_s: float) -> None:
        for m in messages:
            kind, name, owner = m.get("type"), m.get("name"), m.get("owner") or ""
            if kind and kind.startswith("Gui") and "uuid" in m and "props" in m:
                self.gui_created.add(m["uuid"])
                if kind == "GuiFolderMessage":
                    self.folders[m["uuid"]] = (m["props"].get("label"), bool(m["props"].get("visible", True)))
            if name == "/board":
                if owner and kind != "SetOrientationMessage":
                    self.own_board = True
                if kind == "SetOrientationMessage" and bool(owner) == self.own_board:
                    self.poses_s.append(now_s)
            elif kind == "GuiHtmlMessage" and self.panel_s is None \
                    and STATUS_MARK in str(m.get("props", {}).get("content", "")):
                self.panel_s = now_s
            elif kind == "GuiUpdateMessage":
                uuid = m.get("uuid")
                self.stray_updates += uuid not in self.gui_created
                if uuid in self.folders and "visible" in m.get("updates", {}):
                    self.folders[uuid] = (self.folders[uuid][0], bool(m["updates"]["visible"]))
            elif kind == "NotificationShowMessage":
                props = m.get("props", {})
                self.notifications.append(f"{props.get('title', '')}: {props.get('body', '')}")


async def _read(url: str, record: TabRecord, stop: asyncio.Event) -> None:
    from websockets.asyncio.client import connect

    parts = urlsplit(url)
    ws_url = f"ws://{parts.netloc}/" + (f"?{parts.query}" if parts.query else "")
    try:
        async with connect(ws_url, origin=f"http://{parts.netloc}", subprotocols=[SUBPROTOCOL], max_size=None,
                           open_timeout=120, ping_interval=None) as ws:
            record.opened_s = time.monotonic()
            await ws.send(msgspec.msgpack.encode(CAMERA))
            while not stop.is_set():
                try:
                    data = await asyncio.wait_for(ws.recv(), 0.5)
                except asyncio.TimeoutError:
                    continue
                record.see(decode_viser_frame(data if isinstance(data, bytes) else b"")[1], time.monotonic())
    except Exception as exc:  # a benchmark or test reports it; it must not take the other tabs down
        record.error = f"{type(exc).__name__}: {exc}"


class HeadlessTabs:
    """`control` tabs at `url` and `viewers` at `viewer_url`, read on an asyncio loop in a thread of their own."""

    def __init__(self, url: str, control: int, viewer_url: str | None = None, viewers: int = 0) -> None:
        self.records = [TabRecord("control") for _ in range(control)] + [TabRecord("viewer") for _ in range(viewers)]
        self._urls = [url] * control + [viewer_url or url] * viewers
        self._loop = asyncio.new_event_loop()
        self._stop = asyncio.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="headless-tabs")

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(asyncio.gather(*(_read(u, r, self._stop) for u, r in zip(self._urls,
                                                                                               self.records))))

    def __enter__(self) -> "HeadlessTabs":
        self._thread.start()
        return self

    def __exit__(self, *_exc) -> None:
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(30)

    def all_ready(self) -> bool:
        """Every tab has its panel and a pose (or failed)."""
        return all(r.error is not None or (r.panel_s is not None and r.poses_s) for r in self.records)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("url")
    ap.add_argument("--control", type=int, default=1)
    ap.add_argument("--viewer-url")
    ap.add_argument("--viewers", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--warm-up", type=float, default=2.0)
    ap.add_argument("--ready-timeout", type=float, default=180.0)
    args = ap.parse_args()
    with HeadlessTabs(args.url, args.control, args.viewer_url, args.viewers) as tabs:
        deadline = time.monotonic() + args.ready_timeout
        while not tabs.all_ready() and time.monotonic() < deadline:
            time.sleep(0.2)
        time.sleep(args.warm_up)
        print("start", flush=True)
        from_s, cpu0_s = time.monotonic(), time.process_time()
        time.sleep(args.seconds)
        to_s, cpu_s = time.monotonic(), time.process_time() - cpu0_s
        out = [{"role": r.role, "rate_hz": r.rate_hz(from_s, to_s), "panel_delay_s": r.panel_delay_s,
                "error": r.error} for r in tabs.records]
        # one more tab while the others stream: how soon its panel is ready
        with HeadlessTabs(args.url, 1) as new:
            deadline = time.monotonic() + args.ready_timeout
            while not new.all_ready() and time.monotonic() < deadline:
                time.sleep(0.05)
            new_tab = new.records[0].panel_delay_s
    print(json.dumps({"tabs": out, "new_tab_panel_delay_s": new_tab, "client_cpu_pct": cpu_s / (to_s - from_s) * 100}),
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
