"""The fault suite: the real studio under attack and failure, judged by what its user sees.

Each test drives a real studio (in process or as `studio run`) in headless Chromium or over a raw
websocket, and asserts on the page text, the pose still moving, and the files kept.
"""

from __future__ import annotations

import errno
import http.client
import io
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import viser
import websockets.exceptions
from websockets.sync.client import connect as ws_connect

from studio.pipeline import Pipeline
from studio.recording import DATA, END, iter_records
from tests.browser import UPLOT_LENGTHS_JS, board_quat, dismiss_notifications, open_studio, open_tab, press
from tests.studio_harness import InProcessStudio, sigterm_seconds
from tests.conftest import free_port
from tests.other_site import other_site
from tests.rotation_oracle import angle_deg
from tests.waiting import wait_until

pytestmark = pytest.mark.browser

SUBPROTOCOL = f"viser-v{viser.__version__}"
MARKUP = ('**bold** <b id="pwn-b">b</b> [link](http://evil.example) www.evil.example '
          '<div id="pwn" style="position:fixed;inset:0;background:red"><a href="http://evil.example">x</a></div>')
"""What a hostile or careless page types: markdown, a live link, tags, a full-viewport overlay."""


SIM_PORTS = ["sim://", *(f"sim://?seed={i}&rate=25" for i in range(40))]
"""What the Device tab lists: many simulated boards (at 25 Hz, to spare the shared CI machine), so "Add as
another board" has somewhere to go."""


@pytest.fixture
def studio(port, tmp_path):
    made: list[InProcessStudio] = []

    def make(**kwargs):
        made.append(InProcessStudio(port, tmp_path, ports=SIM_PORTS, **kwargs))
        return made[-1]

    yield make
    for s in made:
        s.close()


def _wait(predicate, timeout_s: float = 60.0) -> bool:
    return wait_until(predicate, timeout_s)


def _pose_moves(page, within_s: float = 30.0) -> bool:
    """The page's board turns by more than 0.5° within `within_s` (the simulated tumble pauses now and then)."""
    first = board_quat(page)
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        page.wait_for_timeout(300)
        now = board_quat(page)
        if first is not None and now is not None and angle_deg(tuple(first), tuple(now)) > 0.5:
            return True
    return False


def _status_text(page) -> str:
    return page.evaluate("() => [...document.querySelectorAll('[data-studio-status]')].map(e => e.innerText).join(' | ')")


def _no_injected_markup(page) -> None:
    assert page.evaluate("() => document.querySelector('#pwn, #pwn-b') === null"), "page text became markup"
    assert page.evaluate("() => [...document.querySelectorAll('a')].every(a => !a.href.includes('evil'))")


def _fill(page, handle, text: str) -> None:
    """Types `text` into the page's input of the viser text `handle`, as a user would, and waits for it."""
    # viser labels a text input with <label for=UUID>; the input is the first one in the label's row.
    uuid = handle._impl.uuid
    field = page.locator(f"xpath=//label[@for='{uuid}']/ancestor::*[.//input][1]//input").first
    field.fill(text)
    field.press("Enter")
    deadline = time.monotonic() + 5
    while handle.value != text and time.monotonic() < deadline:
        time.sleep(0.05)
    assert handle.value == text, "the typed text reached the studio"


def _panel(s: InProcessStudio):
    assert _wait(lambda: len(s.app.tabs) == 1)
    return s.app.tabs[0].panel


# --------------------------------------------------------------------------- who may drive the studio

def test_a_foreign_origin_is_refused_at_the_handshake_and_presses_nothing(studio, port, tmp_path):
    s = studio()
    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        ws_connect(f"ws://127.0.0.1:{port}/", origin="http://evil.example", subprotocols=[SUBPROTOCOL],
                   open_timeout=30)
    assert refused.value.response.status_code == 403
    assert b"only answers its own page" in refused.value.response.body
    # The studio's own origin and a non-browser client (no Origin) are served on loopback.
    for origin in (f"http://127.0.0.1:{port}", None):
        with ws_connect(f"ws://127.0.0.1:{port}/", origin=origin, subprotocols=[SUBPROTOCOL], open_timeout=30) as ws:
            assert ws.recv(timeout=30)  # viser's first message: the state replay
    assert s.app.gate.refused >= 1
    assert not (tmp_path / "rec").exists(), "nothing was recorded"


def test_a_foreign_web_page_in_chromium_gets_nothing(studio, port, page, tmp_path):
    """A real page on another origin opens a websocket to the studio, as a malicious site would."""
    studio()
    other = free_port()
    server, _cookies = other_site(
        f"<script>window.got=0;window.wsClosed=null;const ws=new WebSocket('ws://127.0.0.1:{port}/',"
        f"['{SUBPROTOCOL}']);ws.onmessage=()=>window.got++;ws.onclose=e=>window.wsClosed=e.code;"
        f"</script>evil", other)
    try:
        page.goto(f"http://127.0.0.1:{other}/")
        page.wait_for_function("() => window.wsClosed !== null", timeout=90000)
        assert page.evaluate("() => window.got") == 0, "no GUI state reached the foreign page"
        assert page.evaluate("() => window.wsClosed") == 1006  # the handshake failed (HTTP 403)
    finally:
        server.shutdown()


def test_a_lan_session_needs_its_token_and_the_viewer_presses_nothing(studio, port, page, tmp_path):
    s = studio(host="0.0.0.0")
    control, viewer = s.app.lan_urls("127.0.0.1")
    assert "token=" in control and "token=" in viewer and control != viewer
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    conn.request("GET", "/")
    response = conn.getresponse()
    assert response.status == 403 and b"needs its token" in response.read()
    assert response.getheader("Content-Type").startswith("text/plain")
    with pytest.raises(websockets.exceptions.InvalidStatus):
        ws_connect(f"ws://127.0.0.1:{port}/", subprotocols=[SUBPROTOCOL], open_timeout=30)

    open_studio(page, control)
    assert "token" not in page.url, "the token leaves the address bar for the tab's sessionStorage"
    assert page.get_by_role("button", name="Connect", exact=True).count() == 1
    page.context.clear_cookies()

    open_studio(page, viewer)
    assert _pose_moves(page)
    page.wait_for_function("() => document.body.innerText.includes('Read-only view')", timeout=90000)
    # the viewers' charts (one set for all of them, web.viewer_charts) are shown in the viewer's tab, and drawn
    page.wait_for_function(f"() => ({UPLOT_LENGTHS_JS})().filter(n => n > 2).length >= 5", timeout=90000)
    assert page.get_by_role("button", name="Connect", exact=True).count() == 0
    assert page.get_by_text("Start recording").count() == 0
    # exactly one read-only tab, the viewer's (the control tab this page showed before may linger until
    # its websocket closes)
    assert _wait(lambda: sum(t.read_only for t in s.app.tabs) == 1), [t.read_only for t in s.app.tabs]
    page.context.clear_cookies()


# --------------------------------------------------------------------------- nothing typed is markup

def test_markup_typed_in_every_text_field_is_shown_as_text(studio, page, port, tmp_path):
    s = studio()
    open_studio(page, f"http://127.0.0.1:{port}/")
    dismiss_notifications(page)
    open_tab(page, "Record")
    panel = _panel(s)
    _fill(page, panel.record.record_name, MARKUP)
    _fill(page, panel.record.record_note, MARKUP)
    page.get_by_role("button", name="Start recording").click()
    page.wait_for_function("() => document.body.innerText.includes('recording name')", timeout=90000)
    _fill(page, panel.record.marker, MARKUP)
    # not recording (the name was refused): Add marker cannot act, so it is not pressable (#29)
    page.wait_for_function("() => document.body.innerText.includes('not recording')", timeout=90000)
    assert page.get_by_role("button", name="Add marker").is_disabled()
    text = page.evaluate("() => document.body.innerText")
    assert "<b id=\"pwn-b\">" in text or "**bold**" in text, "the typed text is shown literally"
    _no_injected_markup(page)
    assert _pose_moves(page)
    assert not (tmp_path / "rec").exists()


def test_board_and_exception_text_is_escaped_in_every_status_field():
    """Board names, device URLs, reasons and notices reach the page only through these; none may be markup."""
    from studio.pipeline import Notice
    from web.panel import ViewerPanel
    from web.tabs.fusion import angles_html
    from web.tabs.record import recording_html
    from web.status import status_html

    class Gui:
        def add_html(self, content):
            return type("H", (), {"content": content})()

    pipe = Pipeline()
    snap = pipe.snapshot()
    from dataclasses import replace

    from studio.samples import BoardInfo

    hostile = replace(snap, status=MARKUP, device_url=MARKUP, last_error=MARKUP, recording=MARKUP,
                      board=BoardInfo(dialect=MARKUP, name=MARKUP, firmware=MARKUP),
                      notices=(Notice(1, "error", MARKUP, time.monotonic()),))
    panel = ViewerPanel(Gui())
    panel.update(hostile, status_html(hostile))
    rendered = [status_html(hostile), recording_html(hostile), *angles_html(hostile),
                panel.device.content, panel.status.content, panel.recording.content]
    for html_text in rendered:
        assert "<div id=" not in html_text and "<b id=" not in html_text and "<a href" not in html_text
    assert "&lt;div id=&quot;pwn&quot;" in status_html(hostile)


# --------------------------------------------------------------------------- failures are visible, streaming goes on

def test_a_failing_calibration_save_is_shown_and_the_pose_keeps_moving(studio, page, port, tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a regular file")
    studio(cal_dir=blocker / "cal")
    open_studio(page, f"http://127.0.0.1:{port}/")
    dismiss_notifications(page)
    open_tab(page, "Mag cal")
    # a real press, repeated if a loaded machine's page let it come to nothing (see tests/browser.press)
    press(page, page.get_by_role("button", name="Save for this board"),
          lambda: "could not save" in page.evaluate("() => document.body.innerText").lower())
    assert _pose_moves(page), "the reader thread survived the failed save"
    # streaming, not stopped; a loaded machine may show "N s behind" for a while first
    assert _wait(lambda: "streaming" in _status_text(page), 60), _status_text(page)
    assert blocker.read_text() == "a regular file"


def test_a_failing_recording_start_is_shown_and_the_pose_keeps_moving(studio, page, port, tmp_path):
    blocker = tmp_path / "recordings"
    blocker.write_text("a regular file")
    studio(recordings_dir=blocker)
    open_studio(page, f"http://127.0.0.1:{port}/")
    dismiss_notifications(page)
    open_tab(page, "Record")
    page.get_by_role("button", name="Start recording").click()
    page.wait_for_function("() => document.body.innerText.toLowerCase().includes('could not start the recording')",
                           timeout=90000)
    assert _pose_moves(page)
    assert blocker.read_text() == "a regular file"


class FullDisk(io.RawIOBase):
    """A real file that refuses writes with ENOSPC once `capacity` bytes are in it, as a full disk does."""

    def __init__(self, path: Path, capacity: int) -> None:
        self._f = open(path, "xb")
        self.capacity = capacity
        self.written = 0

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        data = bytes(data)
        if self.written + len(data) > self.capacity:
            room = self.capacity - self.written
            if room > 0:
                self._f.write(data[:room])
                self.written += room
            raise OSError(errno.ENOSPC, "No space left on device")
        self._f.write(data)
        self.written += len(data)
        return len(data)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        super().close()  # flushes first, while the file is still open
        self._f.close()


def test_a_full_disk_stops_the_recording_with_a_message_and_keeps_what_was_recorded(studio, page, port, tmp_path):
    disks: list[FullDisk] = []

    def opener(path):
        disks.append(FullDisk(Path(path), capacity=60_000))
        return disks[-1]

    s = studio(recording_opener=opener)
    open_studio(page, f"http://127.0.0.1:{port}/")
    dismiss_notifications(page)
    open_tab(page, "Record")
    _fill(page, _panel(s).record.record_name, "full-disk")
    page.get_by_role("button", name="Start recording").click()
    page.wait_for_function("() => document.body.innerText.toLowerCase().includes('disk is full')", timeout=90000)
    assert _pose_moves(page)
    assert s.pipeline.snapshot().recording is None
    path = tmp_path / "rec" / "full-disk.sfr"
    assert path.stat().st_size > 10_000
    report: list = []
    data = [r for r in iter_records(path, report) if r.kind == DATA]
    assert len(data) > 10, "what was flushed before the disk filled replays"


def test_thirty_add_board_presses_show_eight_boards_and_say_why(studio, page, port):
    s = studio()
    open_studio(page, f"http://127.0.0.1:{port}/")
    dismiss_notifications(page)
    tab = s.app.tabs[0]
    pressed: list[str] = []
    add_board = tab.add_board

    def counted(url: str) -> None:
        pressed.append(url)
        add_board(url)

    tab.add_board = counted
    for i in range(30):
        tab.panel.device.ports.value = SIM_PORTS[1 + i % 12]  # repeats included: duplicates are refused too
        # a DOM click as a quick user makes it: playwright's own click first waits for a still layout,
        # which a page drawing eight boards in software WebGL gives only seconds later
        # (the button is found within 2 min: a loaded machine's page drawing eight boards answers slowly)
        page.get_by_role("button", name="Add as another board").dispatch_event("click", timeout=120000)
        # The press reads the port when its handler runs: a user's pick reaches the studio before the
        # click, but this test sets the port on the server, so the next one waits until this press took
        # its port (the board it adds may still be starting: presses still overlap board starts)
        assert _wait(lambda: len(pressed) == i + 1, 60)
        page.wait_for_timeout(60)
    assert pressed == [SIM_PORTS[1 + i % 12] for i in range(30)]
    assert _wait(lambda: len(s.app.pipelines) == 8, 60)
    page.wait_for_timeout(1000)
    assert len(s.app.pipelines) == 8
    text = page.evaluate("() => document.body.innerText")
    assert "8 boards are shown already" in text or "shown already" in text
    assert threading.active_count() < 80
    assert _pose_moves(page)
    started = time.monotonic()
    assert s.app.close(2.5)
    assert time.monotonic() - started < 3.0


def test_presses_handled_at_once_add_each_port_once_and_never_a_ninth_board(studio):
    s = studio()
    gate = threading.Barrier(12)
    refused: list[str] = []

    def press(url: str) -> None:  # viser runs every press on its own pool thread
        gate.wait()
        try:
            s.app.add_board(url)
        except ValueError as exc:
            refused.append(str(exc))

    presses = [threading.Thread(target=press, args=(SIM_PORTS[1 + i % 9],)) for i in range(12)]
    for t in presses:
        t.start()
    for t in presses:
        t.join(30)
    urls = [p.snapshot().device_url for p in s.app.pipelines]
    assert len(urls) == 8 and len(set(urls)) == 8
    assert len(refused) == 5


# --------------------------------------------------------------------------- bounded shutdown of the real command

def recorded_data_bytes(folder: Path) -> int:
    """The data bytes that the one recording in `folder` holds so far (up to its last flush); 0 before it has any."""
    try:
        [recording] = folder.glob("session-*.sfr")
        return sum(len(r.payload) for r in iter_records(recording) if r.kind == DATA)
    except ValueError:  # no file yet, or no header flushed yet
        return 0


def test_sigterm_stops_eight_boards_a_recording_and_a_rerun_listener_within_3_s(tmp_path, port, page):
    devices = [f"sim://?seed={i}" for i in range(8)]
    rrd = tmp_path / "live.rrd"
    out_path, err_path = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    # files, not pipes: nobody reads a pipe while the test drives the page, and a full one would stall the studio
    with open(out_path, "w") as out, open(err_path, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "studio", "run", "--no-browser", "--port", str(port),
                                 "--rerun", str(rrd), *devices], cwd=tmp_path, stdout=out, stderr=err, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and "Studio running" not in out_path.read_text():
            time.sleep(0.1)
        url = out_path.read_text().split("Studio running at ", 1)[1].split()[0]
        open_studio(page, url, timeout_ms=60000)
        dismiss_notifications(page)
        # DOM clicks: a pointer click lands where the button was a moment ago, and eight boards drawn in
        # software WebGL on a loaded machine keep the layout busy (see the status line's fixed height)
        start = page.get_by_role("button", name="Start recording")
        for _ in range(10):  # the tab opens on a pointer click only; a press lost to a moving layout is pressed again
            open_tab(page, "Record")
            try:
                start.wait_for(state="visible", timeout=3000)
                break
            except Exception:
                continue
        start.dispatch_event("click")
        try:
            page.wait_for_function("() => document.body.innerText.includes('recording to')", timeout=60000)
        except Exception as exc:  # say what the page and the studio said, not only that it timed out
            text = page.evaluate("() => document.body.innerText")
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=10)
            raise AssertionError(f"no recording after 60 s; the page said:\n{text[:2000]}\n"
                                 f"stderr:\n{err_path.read_text()[-3000:]}") from exc
        # some data on disk (the recorder flushes every 0.5 s): the stop must keep it and close the file
        assert wait_until(lambda: recorded_data_bytes(tmp_path / "recordings") > 2000, 60, poll_s=0.1), \
            "nothing recorded"
        took = sigterm_seconds(proc, 10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert took < 3.0, f"SIGTERM took {took:.2f} s"
    assert proc.returncode == 0, err_path.read_text()
    [recording] = (tmp_path / "recordings").glob("session-*.sfr")  # the name the studio gives an unnamed one
    report: list = []
    records = list(iter_records(recording, report))
    # at least what was on disk before the signal, however the reads were chunked under load
    assert sum(len(r.payload) for r in records if r.kind == DATA) > 2000
    assert report[0].damaged_bytes == 0 and report[0].clean_end and records[-1].kind == END, "closed cleanly"


def test_a_second_interrupt_exits_at_once(monkeypatch):
    from studio.commands import run as run_command

    exits: list[int] = []
    monkeypatch.setattr(run_command.os, "_exit", exits.append)
    stop = threading.Event()
    signalled_at: list[float] = []
    handle = run_command._stop_handler(stop, signalled_at)
    handle(signal.SIGINT, None)
    assert stop.is_set() and exits == [] and len(signalled_at) == 1, "the shutdown's bounds count from here"
    handle(signal.SIGINT, None)
    assert exits == [128 + signal.SIGINT]


# --------------------------------------------------------------------------- never "streaming" over a frozen pose

def test_a_silent_board_a_dead_reader_and_a_dead_display_are_red_not_streaming():
    from dataclasses import replace

    from studio.samples import Sample
    from web.status import status_level

    snap = replace(Pipeline().snapshot(), status="streaming from sim://", device_url="sim://", rate_hz=100.0,
                   latest_sample=Sample(t_s=1.0, host_t_s=100.0))
    assert status_level(snap, now_s=100.2) == ("ok", "streaming from sim://")
    level, text = status_level(snap, now_s=103.0)
    assert level == "error" and "no data from sim:// for 3 s" in text
    paused = replace(snap, replay={"paused": True})
    assert status_level(paused, now_s=200.0)[0] == "idle"
    dead = replace(snap, reader_alive=False, status="stopped: the reader failed: boom (RuntimeError)")
    assert status_level(dead, now_s=100.2) == ("error", "stopped: the reader failed: boom (RuntimeError)")
    assert status_level(snap, "the studio's display loop stopped: x", now_s=100.2)[0] == "error"


def test_a_refresh_loop_that_dies_turns_every_tab_red(studio, page, port, monkeypatch):
    s = studio()
    open_studio(page, f"http://127.0.0.1:{port}/")
    assert _wait(lambda: len(s.app.tabs) == 1)

    def broken(parts, deadline_s=None):
        raise RuntimeError("a bug in the display")

    monkeypatch.setattr(s.app, "refresh", broken)
    page.wait_for_function("() => document.body.innerText.includes('display loop stopped')", timeout=90000)
    assert "a bug in the display" in _status_text(page)
    assert page.evaluate("() => document.querySelector('[data-studio-status]').dataset.studioStatus") == "error"


def test_an_oversized_model_upload_is_refused_before_it_is_buffered(studio, page, port):
    from web.gate import MAX_UPLOAD_BYTES

    s = studio()
    assert s.app.gate.max_upload_bytes == MAX_UPLOAD_BYTES == 20 * 2**20
    s.app.gate.max_upload_bytes = 2**20  # the same path with 1 MiB: the page need not push 20 MB through
    open_studio(page, f"http://127.0.0.1:{port}/")
    dismiss_notifications(page)
    open_tab(page, "View")
    assert _wait(lambda: len(s.app.tabs) == 1)
    gui = s.app.tabs[0].client.gui
    model_before = s.app.tabs[0].pose
    page.locator("input[type=file]").set_input_files(
        files=[{"name": "huge.obj", "mimeType": "text/plain", "buffer": b"v 0 0 0\n" * (2**20 // 8 + 1000)}])
    page.wait_for_function("() => document.body.innerText.includes('the limit is 1 MB')", timeout=90000)
    page.wait_for_timeout(1000)  # the page goes on sending its parts: none of them may be kept
    assert gui._current_file_upload_states == {}, "viser holds no part of the refused file"
    assert s.app.tabs[0].pose is model_before
    assert s.app.gate.refused_upload(s.app.tabs[0].client.client_id, "huge.obj") is None, "reported once"
    # The page still sends its 20 MB (viser has no way to cancel); once through, the pose moves again.
    assert _pose_moves(page, 30.0)
