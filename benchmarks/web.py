"""Web view performance: pose updates reaching the page, websocket latency, sample to pixel, server CPU, many tabs.

    python benchmarks/web.py [--seconds 8] [--rate 200] [--clients 1,5,10] [--breakdown]
    python benchmarks/web.py --no-render --clients 10 --viewers 50 [--seconds 8] [--rate 200]

`--no-render` measures the studio alone, many tabs at once: headless websocket clients
(tests/headless_clients.py, in a process of their own) open `--clients` control tabs and `--viewers`
read-only viewer tabs from the studio's own Origin and read every message, with no rendering. It prints
each role's pose updates per second (median and slowest tab), the panel delay (websocket open to the
status line) of the tabs and of one more tab opened while the others stream, and the studio's CPU
(this whole process, which runs nothing else). Viewers need the LAN viewer link: with `--viewers` the
studio serves on 127.0.0.2, a loopback address that is not a loopback name, so it runs the LAN policy.

Runs the studio in this process on the simulated board at `--rate` Hz and opens headless Chromium
tabs (Debian's /usr/bin/chromium through playwright), whose session is given this one's autogroup nice
(`browser_in_our_group`: a session favoured with `echo -10 > /proc/self/autogroup` favours its page too).
It decodes the websocket frames each tab receives (zstd + msgpack, viser's wire format) and counts the `/board` orientation messages. The
latency is from the Python assignment of that exact quaternion (`board.wxyz = q`; with several tabs,
the latest assignment of it before the frame left) to the moment viser put the frame carrying it on
the websocket (the frame's `timestampSec`, which is this process's `time.perf_counter()`). Server CPU
is this process's CPU time less the main thread's (which runs the playwright client and the frame
decoding), over wall time, as % of one core: viser, the web refresh loop, the pipeline (decode,
calibration, all seven estimators) and the simulator itself. Figures are medians over the measured
seconds. Each page renders with software WebGL on this machine's cores, beside the studio: with many
tabs the browser, not the studio, may be the limit (`--breakdown` shows the poses drawn per second).

Sample to pixel is the time from a sample's arrival on this computer (`sample_host_t_s`, the
time.monotonic() at which the transport read it) to the end of the first animation frame that draws
a pose including it. How it is measured, and what it assumes:

- Server side, every `/board` quaternion a tab is sent is recorded with the `sample_host_t_s` of the
  snapshot it was drawn from: the newest sample it includes (web.smooth may interpolate towards it).
- viser's page reads the websocket in a Web Worker (WebsocketClientWorker.ts: decode, then a pacing
  timer) and posts the decoded batch to the main thread, which queues it and requests a frame
  (messageQueue.ts, frameloop "demand"). The queue is drained in that frame's first useFrame callback,
  the `/board` object's quaternion is set by SceneTree's pose applier later in the same callback list,
  and three.js renders the scene in that same frame. So the pose a frame draws is the `/board`
  object's quaternion after the frame's callbacks ran.
- The page (an init script, before viser loads) runs a requestAnimationFrame loop whose callback posts
  a MessageChannel task; that task runs after the frame's main-thread work (rAF callbacks, WebGL draw
  calls, style, layout, paint) and records performance.now() whenever the `/board` quaternion differs
  from the previous frame's. That time is the pixel time: when the frame was handed to the compositor.
  Software WebGL rasterises it in the GPU process after that and a real display would add up to one
  refresh of scan-out; neither is counted (headless Chromium has no display).
- The page also records when each `/board` pose reached the main thread from the worker (a listener
  added to viser's Worker before viser's own), for `--breakdown`.
- A drawn quaternion is matched to the latest server record of the same quaternion (within 1e-6)
  sent at or before it was drawn. The page's performance.now() is mapped to time.monotonic() through
  the Unix time: performance.timeOrigin + performance.now() against time.time() − time.monotonic()
  (page_clock_offset_s); one machine's clocks, so the error is Chromium's calibration of its
  timeOrigin, about 1 ms. --breakdown checks it against round trips to the page (how far apart the two
  are, and the round trips' own bound, which is only tight on an idle page: ~1 ms agreement seen).
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from studio.device import Device  # noqa: E402
from studio.pipeline import Pipeline  # noqa: E402
from tests.browser import decode_viser_frame, open_studio  # noqa: E402
from tests.conftest import CHROMIUM, CHROMIUM_FLAGS  # noqa: E402


PAGE_HOOKS_JS = """(() => {
  const rec = window.__benchPose = { arrivals: [], drawn: [] };
  // viser's websocket lives in a Worker that posts decoded batches; listening first sees them before viser does.
  const NativeWorker = window.Worker;
  window.Worker = class extends NativeWorker {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (e) => {
        const d = e.data;
        if (!d || d.type !== "message_batch") return;
        const t = performance.now();
        for (const m of d.messages) {
          if (m.type === "SetOrientationMessage" && m.name === "/board") rec.arrivals.push([t, ...Array.from(m.wxyz)]);
        }
      });
    }
  };
  // A task posted from a rAF callback runs once the frame's main-thread work (render included) is done.
  const channel = new MessageChannel();
  let last = null;
  channel.port1.onmessage = () => {
    const m = window.__viserMutable;
    const o = m && m.nodeRefFromName && m.nodeRefFromName["/board"];
    if (!o) return;
    const q = o.quaternion;
    if (last === null || q.w !== last[0] || q.x !== last[1] || q.y !== last[2] || q.z !== last[3]) {
      last = [q.w, q.x, q.y, q.z];
      rec.drawn.push([performance.now(), ...last]);
    }
  };
  const frame = () => { channel.port2.postMessage(0); requestAnimationFrame(frame); };
  requestAnimationFrame(frame);
})();"""

PAGE_OPEN_TIMEOUT_MS = 120000
"""Ten software-WebGL pages opening on a shared two-core machine can each take a minute."""

WARM_UP_POSES_DRAWN = 20
"""Poses each page has drawn before the measurement starts."""

QUAT_MATCH_TOLERANCE = 1e-6
"""Largest component difference between a drawn and a sent quaternion that are one pose (float64 both ways)."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def parent_pid(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return None


def browser_in_our_group() -> str:
    """Gives the browser this process's scheduling share, and says what was done.

    Linux's autogroup scheduler shares the CPU between sessions before it looks at any nice value, and playwright
    starts the browser in a session of its own: with the benchmark's session favoured (`echo -10 >
    /proc/self/autogroup`, docs/figures.md), the studio had its share but the page that draws its poses got only an
    ordinary session's, beside every other session's work (sample to pixel p50 55-179 ms against 39-44 ms given the
    same share). Each of this process's descendants in another autogroup has that group's nice set to ours (one
    write per group: the browser's later renderers join its group)."""
    try:
        with open("/proc/self/autogroup") as f:
            ours = f.read().split()
    except OSError:
        return "no autogroup scheduler: nothing to do"
    nice = ours[-1]
    groups = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        pid, ancestor = int(entry), int(entry)
        while ancestor is not None and ancestor > 1 and ancestor != os.getpid():
            ancestor = parent_pid(ancestor)
        if ancestor != os.getpid():
            continue
        try:
            with open(f"/proc/{pid}/autogroup") as f:
                group = f.read().split()[0]
        except OSError:
            continue
        if group != ours[0]:
            groups.setdefault(group, pid)
    for pid in groups.values():
        try:
            with open(f"/proc/{pid}/autogroup", "w") as f:
                f.write(nice)
        except OSError as exc:
            return f"the browser's session could not be given nice {nice}: {exc}"
    return f"the browser's {len(groups)} session(s) at this one's autogroup nice ({nice})"


def page_clock_offset_s(page) -> float:
    """offset, s: time.monotonic() = performance.now() / 1000 − offset for `page`.

    performance.timeOrigin + performance.now() is the Unix time in ms (Chromium calibrates it against the
    system clock), and time.time() − time.monotonic() is read here to microseconds: no round trip to the
    page enters, so a busy page cannot blur it."""
    origin_s = page.evaluate("performance.timeOrigin") / 1e3
    wall_minus_monotonic_s = statistics.median(time.time() - time.monotonic() for _ in range(9))
    return wall_minus_monotonic_s - origin_s


def round_trip_offset_s(page, trips: int = 20) -> tuple[float, float]:
    """(offset, error bound), s, as page_clock_offset_s but from round trips (monotonic, performance.now(),
    monotonic): the shortest of `trips` gives it, within half its length. A check on the other."""
    best_rtt_s, best_offset_s = float("inf"), 0.0
    for _ in range(trips):
        t0_s = time.monotonic()
        page_ms = page.evaluate("performance.now()")
        t1_s = time.monotonic()
        if t1_s - t0_s < best_rtt_s:
            best_rtt_s, best_offset_s = t1_s - t0_s, page_ms / 1e3 - (t0_s + t1_s) / 2
    return best_offset_s, best_rtt_s / 2


def match_sent(drawn: np.ndarray, sent_t_s: np.ndarray, sent_q: np.ndarray) -> np.ndarray:
    """For each drawn row (t_s, w, x, y, z), the index of the latest sent pose of that quaternion at or
    before t_s (−1: none)."""
    out = np.full(len(drawn), -1)
    for i, row in enumerate(drawn):
        candidates = np.nonzero(sent_t_s <= row[0])[0]
        if len(candidates) == 0:
            continue
        same = np.max(np.abs(sent_q[candidates] - row[1:]), axis=1) < QUAT_MATCH_TOLERANCE
        if same.any():
            out[i] = candidates[same][-1]
    return out


def percentiles_ms(values_s: list[float] | np.ndarray) -> tuple[float, float]:
    if len(values_s) == 0:
        return float("nan"), float("nan")
    ms = np.asarray(values_s) * 1e3
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 95))


def run(seconds: float, rate_hz: float, clients: int) -> dict:
    from playwright.sync_api import sync_playwright

    import web.app as app_module
    import web.pose as pose_module
    from web.app import StudioApp

    assigned: dict[tuple, list[float]] = {}
    """perf_counter() of each assignment of a quaternion (every tab is sent the same newest pose)."""
    sent: list[tuple[float, float | None, tuple]] = []
    """(time.monotonic() of the assignment, sample_host_t_s of its newest sample, quaternion) per /board pose sent."""
    sent_lock = threading.Lock()
    original_show = pose_module.PoseView.show
    original_refresh_pose = app_module.TabView.refresh_pose

    shared_views: list = []
    """The viewers' broadcast board (StudioApp.viewer_pose): no tab here draws it."""

    def show(self, q):
        original_show(self, q)
        if self in shared_views:
            return
        assigned.setdefault(tuple(round(c, 5) for c in self.shown), []).append(time.perf_counter())
        with sent_lock:
            sent.append((time.monotonic(), getattr(self, "bench_sample_host_t_s", None), tuple(self.shown)))

    def refresh_pose(self, snap, *args):
        self.pose.bench_sample_host_t_s = snap.sample_host_t_s
        original_refresh_pose(self, snap, *args)

    pose_module.PoseView.show = show
    app_module.TabView.refresh_pose = refresh_pose
    pipeline = Pipeline(opener=lambda u, d: Device.open(u, d))
    app = StudioApp(pipeline, port=free_port())
    shared_views.append(app.viewer_pose)
    pipeline.start(f"sim://?rate={rate_hz}&seed=1")
    serve = threading.Thread(target=app.serve, daemon=True)
    serve.start()
    arrivals: list[list[float]] = [[] for _ in range(clients)]
    latencies: list[float] = []
    try:
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(tempfile.mkdtemp(), executable_path=CHROMIUM, headless=True,
                                                       args=CHROMIUM_FLAGS, viewport={"width": 640, "height": 400})
            ctx.add_init_script(PAGE_HOOKS_JS)
            scheduling = browser_in_our_group()
            pages = []
            for i in range(clients):
                page = ctx.new_page()

                def on_ws(ws, i=i):
                    def on_frame(payload):
                        sent_s, messages = decode_viser_frame(payload if isinstance(payload, bytes) else b"")
                        for m in messages:
                            if m.get("type") == "SetOrientationMessage" and m.get("name") == "/board":
                                arrivals[i].append(time.perf_counter())
                                key = tuple(round(float(c), 5) for c in m["wxyz"])
                                if key in assigned and sent_s is not None:
                                    # this tab's assignment: the latest of that pose before the frame left
                                    before = [t for t in assigned[key] if t <= sent_s]
                                    if before:
                                        latencies.append(sent_s - before[-1])
                    ws.on("framereceived", on_frame)

                page.on("websocket", on_ws)
                open_studio(page, app.url, timeout_ms=PAGE_OPEN_TIMEOUT_MS)
                pages.append(page)
            # Warm up: a page's first seconds (shaders, chart setup) can stall it for tens of seconds on a
            # loaded machine; measure once every page draws poses steadily.
            for page in pages:
                page.wait_for_function(f"() => window.__benchPose.drawn.length >= {WARM_UP_POSES_DRAWN}",
                                       timeout=180000)
            pages[0].wait_for_timeout(2000)
            for a in arrivals:
                a.clear()
            latencies.clear()
            rates_in = []
            cpu0, main0, wall0 = time.process_time(), time.thread_time(), time.perf_counter()
            measured_from_s = time.monotonic()
            end = wall0 + seconds
            while time.perf_counter() < end:
                pages[0].wait_for_timeout(500)
                rates_in.append(pipeline.snapshot().rate_hz)
            # The main thread runs playwright and the frame decoding above: it is the test client, not the server.
            server_cpu_s = (time.process_time() - cpu0) - (time.thread_time() - main0)
            cpu = server_cpu_s / (time.perf_counter() - wall0) * 100
            measured_to_s = time.monotonic()
            page_records = []
            clock_checks_ms = []
            for page in pages:
                offset_s = page_clock_offset_s(page)
                check_s, bound_s = round_trip_offset_s(page)
                clock_checks_ms.append((abs(check_s - offset_s) * 1e3, bound_s * 1e3))
                page_records.append((page.evaluate("window.__benchPose"), offset_s))
            ctx.close()
    finally:
        pose_module.PoseView.show = original_show
        app_module.TabView.refresh_pose = original_refresh_pose
        app.stop()
        serve.join(5)
        pipeline.stop()
        app.close()

    with sent_lock:
        sent_t_s = np.array([s[0] for s in sent])
        sent_sample_t_s = np.array([np.nan if s[1] is None else s[1] for s in sent])
        sent_q = np.array([s[2] for s in sent])
    sample_to_pixel: list[float] = []
    sample_to_send: list[float] = []
    send_to_page: list[float] = []
    page_to_pixel: list[float] = []
    drawn_total = matched_total = 0
    for record, offset_s in page_records:
        drawn = np.array(record["drawn"], dtype=float).reshape(-1, 5)
        came = np.array(record["arrivals"], dtype=float).reshape(-1, 5)
        drawn[:, 0] = drawn[:, 0] / 1e3 - offset_s
        came[:, 0] = came[:, 0] / 1e3 - offset_s
        drawn = drawn[(drawn[:, 0] >= measured_from_s) & (drawn[:, 0] <= measured_to_s)]
        index = match_sent(drawn, sent_t_s, sent_q)
        drawn_total += len(drawn)
        for row, k in zip(drawn, index):
            if k < 0 or np.isnan(sent_sample_t_s[k]):
                continue
            matched_total += 1
            sample_to_pixel.append(row[0] - sent_sample_t_s[k])
            sample_to_send.append(sent_t_s[k] - sent_sample_t_s[k])
            # when this pose reached the page's main thread: the first arrival of that quaternion after it was sent
            same = (came[:, 0] >= sent_t_s[k]) & (np.max(np.abs(came[:, 1:] - row[1:]), axis=1) < QUAT_MATCH_TOLERANCE)
            if same.any():
                came_s = came[np.nonzero(same)[0][0], 0]
                send_to_page.append(came_s - sent_t_s[k])
                page_to_pixel.append(row[0] - came_s)
    per_client = [len(a) / seconds for a in arrivals]
    lat = np.array(latencies) * 1e3 if latencies else np.array([np.nan])
    pixel_p50_ms, pixel_p95_ms = percentiles_ms(sample_to_pixel)
    return {
        "clients": clients,
        "pose_updates_per_s": float(np.median(per_client)),
        "min_client_updates_per_s": float(min(per_client)),
        "latency_p50_ms": float(np.percentile(lat, 50)),
        "latency_p95_ms": float(np.percentile(lat, 95)),
        "sample_to_pixel_p50_ms": pixel_p50_ms,
        "sample_to_pixel_p95_ms": pixel_p95_ms,
        "server_cpu_pct": cpu,
        "input_rate_hz": float(np.median(rates_in)),
        "drawn_poses": drawn_total,
        "drawn_per_s": drawn_total / clients / seconds,
        "matched_poses": matched_total,
        "sample_to_send_ms": percentiles_ms(sample_to_send),
        "send_to_page_ms": percentiles_ms(send_to_page),
        "page_to_pixel_ms": percentiles_ms(page_to_pixel),
        "clock_check_ms": max(clock_checks_ms),
        "scheduling": scheduling,
    }


def thread_cpu_s() -> dict[str, float]:
    """CPU time of each live thread of this process, s, by thread name (numbered names merged: `Thread-3 (serve)`
    -> `serve`), for where the studio's CPU goes."""
    out: dict[str, float] = {}
    for t in threading.enumerate():
        try:
            cpu_s = time.clock_gettime(time.pthread_getcpuclockid(t.ident))
        except (OSError, TypeError):
            continue  # ended meanwhile
        name = t.name.split("(")[-1].rstrip(")") if "(" in t.name else t.name.rstrip("0123456789_-")
        out[name] = out.get(name, 0.0) + cpu_s
    return out


HEADLESS_HOST = "127.0.0.2"
"""Where --no-render serves when it opens viewers: loopback, but not a loopback name (the LAN policy, tokens)."""


def run_headless(seconds: float, rate_hz: float, clients: int, viewers: int) -> dict:
    """The studio at `rate_hz` with `clients` control and `viewers` viewer tabs (tests.headless_clients)."""
    import json
    import subprocess

    from web.app import StudioApp

    pipeline = Pipeline(opener=lambda u, d: Device.open(u, d))
    app = StudioApp(pipeline, host=HEADLESS_HOST if viewers else "127.0.0.1", port=free_port())
    pipeline.start(f"sim://?rate={rate_hz}&seed=1")
    serve = threading.Thread(target=app.serve, daemon=True)
    serve.start()
    control_url, viewer_url = app.lan_urls(HEADLESS_HOST) if viewers else (app.url, app.url)
    root = Path(__file__).resolve().parent.parent
    cmd = [sys.executable, "-m", "tests.headless_clients", control_url, "--control", str(clients),
           "--viewer-url", viewer_url, "--viewers", str(viewers), "--seconds", str(seconds)]
    rates_in = []
    try:
        proc = subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, text=True,
                                env={**os.environ, "PYTHONPATH": str(root)})
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if line.strip() != "start":
            raise RuntimeError(f"the headless clients did not start: {line!r}")
        cpu0, wall0, threads0 = time.process_time(), time.perf_counter(), thread_cpu_s()
        poses0 = app.pose_refreshes
        load0 = os.getloadavg()[0]
        while time.perf_counter() < wall0 + seconds:
            time.sleep(0.5)
            rates_in.append(pipeline.snapshot().rate_hz)
        wall_s = time.perf_counter() - wall0
        cpu = (time.process_time() - cpu0) / wall_s * 100
        pose_refresh_hz = (app.pose_refreshes - poses0) / wall_s
        by_thread = {name: (t - threads0.get(name, 0.0)) / wall_s * 100 for name, t in thread_cpu_s().items()}
        result = json.loads(proc.stdout.readline())
        proc.wait(60)
    finally:
        app.stop()
        serve.join(5)
        pipeline.stop()
        app.close()
    tabs = result["tabs"]

    def role(name: str) -> tuple[float, float]:
        rates = [t["rate_hz"] for t in tabs if t["role"] == name]
        return (float(np.median(rates)), float(min(rates))) if rates else (float("nan"), float("nan"))

    delays = [t["panel_delay_s"] for t in tabs if t["panel_delay_s"] is not None]
    return {"clients": clients, "viewers": viewers, "control_hz": role("control"), "viewer_hz": role("viewer"),
            "panel_p50_s": float(np.median(delays)) if delays else float("nan"),
            "panel_max_s": max(delays) if len(delays) == len(tabs) else float("inf"),
            "new_tab_panel_s": result["new_tab_panel_delay_s"], "server_cpu_pct": cpu,
            "client_cpu_pct": result["client_cpu_pct"], "cpu_by_thread_pct": by_thread,
            "input_rate_hz": float(np.median(rates_in)), "pose_refresh_hz": pose_refresh_hz,
            "errors": [t["error"] for t in tabs if t["error"]],
            "load_average": (load0, os.getloadavg()[0])}


def main_headless(args) -> int:
    print(f"input {args.rate:.0f} Hz, no rendering; goal: control tabs ≥ 50 pose updates/s, viewers ≥ 30/s, a new "
          "tab's panel ≤ 1 s, the studio ≤ 100 % of a core")
    print(f"{'control':>7} {'viewers':>7} {'control/s':>9} {'min/s':>6} {'viewer/s':>8} {'min/s':>6} "
          f"{'panel p50 s':>11} {'max s':>6} {'new tab s':>9} {'CPU %':>6} {'input Hz':>8} {'load':>10} {'clients CPU %':>13}")
    for n in (int(c) for c in args.clients.split(",")):
        r = run_headless(args.seconds, args.rate, n, args.viewers)
        new_tab = r["new_tab_panel_s"]
        print(f"{n:>7} {args.viewers:>7} {r['control_hz'][0]:>9.1f} {r['control_hz'][1]:>6.1f} "
              f"{r['viewer_hz'][0]:>8.1f} {r['viewer_hz'][1]:>6.1f} {r['panel_p50_s']:>11.2f} "
              f"{r['panel_max_s']:>6.2f} {new_tab if new_tab is not None else float('nan'):>9.2f} "
              f"{r['server_cpu_pct']:>6.1f} {r['input_rate_hz']:>8.1f} "
              f"{r['load_average'][0]:>4.1f}/{r['load_average'][1]:<4.1f} {r['client_cpu_pct']:>13.1f}", flush=True)
        if args.breakdown:
            busy = sorted(r["cpu_by_thread_pct"].items(), key=lambda kv: -kv[1])[:6]
            print("  CPU % by thread: " + ", ".join(f"{name} {pct:.1f}" for name, pct in busy)
                  + f"; pose refreshes {r['pose_refresh_hz']:.1f}/s")
        for error in r["errors"]:
            print(f"  a tab failed: {error}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--clients", default="1,5,10")
    ap.add_argument("--breakdown", action="store_true",
                    help="also print where sample-to-pixel time goes, and the clock mapping's error bound")
    ap.add_argument("--viewers", type=int, default=0, help="read-only viewer tabs beside the control tabs "
                    "(with --no-render)")
    ap.add_argument("--no-render", action="store_true",
                    help="headless websocket tabs that read every message, no browser: the studio's side alone")
    args = ap.parse_args()
    if args.no_render:
        return main_headless(args)
    if args.viewers:
        ap.error("--viewers needs --no-render")
    if not os.path.exists(CHROMIUM):
        print(f"{CHROMIUM} is missing (apt-get install -y chromium)", file=sys.stderr)
        return 2
    print(f"input {args.rate:.0f} Hz; goal: ≥ 50 pose updates/s, p95 ≤ 20 ms, CPU ≤ 25 % (1 client), "
          "no input-rate drop with 5 clients; sample to pixel p95 ≤ 50 ms at 200 Hz input")
    print(f"{'':>7} {'':>10} {'':>7} {'Python→websocket':>15} {'sample→pixel':>15}")
    print(f"{'clients':>7} {'updates/s':>10} {'min/s':>7} {'p50 ms':>7} {'p95 ms':>7} {'p50 ms':>7} {'p95 ms':>7} "
          f"{'CPU %':>6} {'input Hz':>9}")
    results = []
    for n in (int(c) for c in args.clients.split(",")):
        r = run(args.seconds, args.rate, n)
        results.append(r)
        print(f"{r['clients']:>7} {r['pose_updates_per_s']:>10.1f} {r['min_client_updates_per_s']:>7.1f} "
              f"{r['latency_p50_ms']:>7.1f} {r['latency_p95_ms']:>7.1f} "
              f"{r['sample_to_pixel_p50_ms']:>7.1f} {r['sample_to_pixel_p95_ms']:>7.1f} {r['server_cpu_pct']:>6.1f} "
              f"{r['input_rate_hz']:>9.1f}", flush=True)
        print(f"  ({r['scheduling']}; load average {os.getloadavg()[0]:.1f})", flush=True)
    if args.breakdown:
        print("\nsample→pixel, p50 / p95 ms of each leg: sample arrival → Python assignment (refresh wait,"
              " smoothing), assignment → page main thread (viser, websocket, worker decode and pacing), main"
              " thread → end of the frame that drew it; drawn/s: poses drawn per tab and second; matched: drawn"
              " poses traced to their sample; clock check: the round-trip clock mapping's distance from the one used"
              " ± its own bound, worst tab")
        print(f"{'clients':>7} {'→assign':>13} {'→page':>13} {'→pixel':>13} {'drawn/s':>8} {'matched':>12} "
              f"{'clock check ms':>15}")
        for r in results:
            legs = " ".join(f"{a:>6.1f}/{b:<6.1f}" for a, b in (r["sample_to_send_ms"], r["send_to_page_ms"],
                                                                 r["page_to_pixel_ms"]))
            print(f"{r['clients']:>7} {legs} {r['drawn_per_s']:>8.1f} {r['matched_poses']:>5}/{r['drawn_poses']:<6} "
                  f"{r['clock_check_ms'][0]:>7.2f} ± {r['clock_check_ms'][1]:<5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
