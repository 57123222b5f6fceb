"""Web view performance: pose updates reaching the page, Python-to-websocket latency, server CPU, many tabs.

    python benchmarks/web.py [--seconds 10] [--rate 200] [--clients 1,5]

Runs the studio in this process on the simulated board at `--rate` Hz and opens headless Chromium
tabs (Debian's /usr/bin/chromium through playwright). It decodes the websocket frames each tab
receives (zstd + msgpack, viser's wire format) and counts the `/board` orientation messages. The
latency is from the Python assignment of that exact quaternion (`board.wxyz = q`) to the moment
viser put the frame carrying it on the websocket (the frame's `timestampSec`, which is this
process's `time.perf_counter()`). Server CPU is this process's CPU time less the main thread's (which runs the playwright
client and the frame decoding), over wall time, as % of one core: viser, the web refresh loop,
the pipeline (decode, calibration, all seven estimators) and the simulator itself. Figures are medians over the measured seconds.
"""

from __future__ import annotations

import argparse
import os
import socket
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgspec
import numpy as np
import zstandard

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from studio.device import Device  # noqa: E402
from studio.pipeline import Pipeline  # noqa: E402
from tests.browser import open_studio  # noqa: E402
from tests.conftest import CHROMIUM, CHROMIUM_FLAGS  # noqa: E402

_ZSTD = zstandard.ZstdDecompressor()


def decode_frame(data: bytes) -> tuple[float | None, list[dict]]:
    """(server send time, messages) of one viser websocket frame: u64 len(msgpack) | u64 len(zstd) | zstd(msgpack)."""
    if isinstance(data, str) or len(data) < 16:
        return None, []
    msgpack_len, zstd_len = struct.unpack_from("<QQ", data, 0)
    payload = msgspec.msgpack.decode(_ZSTD.decompress(data[16:16 + zstd_len], max_output_size=max(msgpack_len, 1)))
    return payload.get("timestampSec"), payload.get("messages", [])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(seconds: float, rate_hz: float, clients: int) -> dict:
    from playwright.sync_api import sync_playwright

    import web.pose as pose_module
    from web.app import StudioApp

    assigned: dict[tuple, float] = {}
    original_show = pose_module.PoseView.show

    def show(self, q):
        original_show(self, q)
        assigned[tuple(round(c, 5) for c in self.shown)] = time.perf_counter()

    pose_module.PoseView.show = show
    pipeline = Pipeline(opener=lambda u, d: Device.open(u, d))
    app = StudioApp(pipeline, port=free_port())
    pipeline.start(f"sim://?rate={rate_hz}&seed=1")
    serve = threading.Thread(target=app.serve, daemon=True)
    serve.start()
    arrivals: list[list[float]] = [[] for _ in range(clients)]
    latencies: list[float] = []
    try:
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(tempfile.mkdtemp(), executable_path=CHROMIUM, headless=True,
                                                       args=CHROMIUM_FLAGS, viewport={"width": 640, "height": 400})
            pages = []
            for i in range(clients):
                page = ctx.new_page()

                def on_ws(ws, i=i):
                    def on_frame(payload):
                        sent_s, messages = decode_frame(payload if isinstance(payload, bytes) else b"")
                        for m in messages:
                            if m.get("type") == "SetOrientationMessage" and m.get("name") == "/board":
                                arrivals[i].append(time.perf_counter())
                                key = tuple(round(float(c), 5) for c in m["wxyz"])
                                if key in assigned and sent_s is not None:
                                    latencies.append(sent_s - assigned[key])
                    ws.on("framereceived", on_frame)

                page.on("websocket", on_ws)
                open_studio(page, app.url)
                pages.append(page)
            pages[0].wait_for_timeout(2000)  # warm up
            for a in arrivals:
                a.clear()
            latencies.clear()
            rates_in = []
            cpu0, main0, wall0 = time.process_time(), time.thread_time(), time.perf_counter()
            end = wall0 + seconds
            while time.perf_counter() < end:
                pages[0].wait_for_timeout(500)
                rates_in.append(pipeline.snapshot().rate_hz)
            # The main thread runs playwright and the frame decoding above: it is the test client, not the server.
            server_cpu_s = (time.process_time() - cpu0) - (time.thread_time() - main0)
            cpu = server_cpu_s / (time.perf_counter() - wall0) * 100
            ctx.close()
    finally:
        pose_module.PoseView.show = original_show
        app.stop()
        serve.join(5)
        pipeline.stop()
        app.close()
    per_client = [len(a) / seconds for a in arrivals]
    lat = np.array(latencies) * 1e3 if latencies else np.array([np.nan])
    return {
        "clients": clients,
        "pose_updates_per_s": float(np.median(per_client)),
        "min_client_updates_per_s": float(min(per_client)),
        "latency_p50_ms": float(np.percentile(lat, 50)),
        "latency_p95_ms": float(np.percentile(lat, 95)),
        "server_cpu_pct": cpu,
        "input_rate_hz": float(np.median(rates_in)),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--clients", default="1,5")
    args = ap.parse_args()
    if not os.path.exists(CHROMIUM):
        print(f"{CHROMIUM} is missing (apt-get install -y chromium)", file=sys.stderr)
        return 2
    print(f"input {args.rate:.0f} Hz; goal: ≥ 50 pose updates/s, p95 ≤ 20 ms, CPU ≤ 25 % (1 client), "
          "no input-rate drop with 5 clients")
    print(f"{'clients':>7} {'updates/s':>10} {'min/s':>7} {'p50 ms':>7} {'p95 ms':>7} {'CPU %':>6} {'input Hz':>9}")
    for n in (int(c) for c in args.clients.split(",")):
        r = run(args.seconds, args.rate, n)
        print(f"{r['clients']:>7} {r['pose_updates_per_s']:>10.1f} {r['min_client_updates_per_s']:>7.1f} "
              f"{r['latency_p50_ms']:>7.1f} {r['latency_p95_ms']:>7.1f} {r['server_cpu_pct']:>6.1f} "
              f"{r['input_rate_hz']:>9.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
