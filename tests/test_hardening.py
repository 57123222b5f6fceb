"""The second hardening pass against the real studio: framing, the token's reach, uploads, Host and redirects,
malformed GUI updates, and shutdown with a client that stopped reading (issue 30, items 1-5).

Browser tests (headless Chromium) for what only a browser does (framing, cookies across ports); raw
sockets for the rest, as an attacker's client would.
"""

from __future__ import annotations

import logging
import socket
import subprocess
import sys
import time

import msgspec
import pytest
import viser
import websockets.exceptions
from websockets.sync.client import connect as ws_connect

from studio.recording import END, iter_records
from tests.browser import decode_viser_frame, open_studio
from tests.other_site import other_site
from tests.studio_harness import InProcessStudio, sigterm_seconds
from tests.waiting import wait_until

SUBPROTOCOL = f"viser-v{viser.__version__}"
MiB = 2**20
CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 3.0], "fov": 1.3,
          "near": 0.01, "far": 1000.0, "image_height": 500, "image_width": 800, "look_at": [0.0, 0.0, 0.0],
          "up_direction": [0.0, 0.0, 1.0]}
"""What a page sends first: viser builds a tab's GUI once it knows the tab's camera."""


@pytest.fixture
def studio(port, tmp_path):
    made: list[InProcessStudio] = []

    def make(**kwargs):
        made.append(InProcessStudio(port, tmp_path, **kwargs))
        return made[-1]

    yield make
    for s in made:
        s.close()


def _send(ws, message: dict) -> None:
    ws.send(msgspec.msgpack.encode(message))


def _find_element(ws, kind: str, label: str | None = None, timeout_s: float = 60.0) -> str:
    """The uuid of the first GUI element of message type `kind` (with `label`) the studio sends this client."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            data = ws.recv(timeout=1.0)
        except TimeoutError:
            continue
        for m in decode_viser_frame(data if isinstance(data, bytes) else b"")[1]:
            if m.get("type") == kind and (label is None or m.get("props", {}).get("label") == label):
                return m["uuid"]
    raise AssertionError(f"no {kind} {label or ''} within {timeout_s} s")


def _control_client(port: int, **kwargs):
    """A non-browser control client on loopback (no Origin), its GUI built."""
    ws = ws_connect(f"ws://127.0.0.1:{port}/", subprotocols=[SUBPROTOCOL], open_timeout=30, max_size=None, **kwargs)
    _send(ws, CAMERA)
    return ws


def _raw_http(port: int, request_line: str, host: str) -> bytes:
    """One HTTP request sent byte for byte (no client library normalises the path), the whole answer."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall(f"{request_line}\r\nHost: {host}\r\nConnection: close\r\n\r\n".encode("latin-1"))
        chunks = []
        while True:
            try:
                data = s.recv(65536)
            except (ConnectionResetError, TimeoutError):
                break
            if not data:
                break
            chunks.append(data)
    return b"".join(chunks)


def _headers(response: bytes) -> dict[str, list[str]]:
    head = response.split(b"\r\n\r\n", 1)[0].decode("latin-1").split("\r\n")[1:]
    out: dict[str, list[str]] = {}
    for line in head:
        name, _, value = line.partition(":")
        out.setdefault(name.strip().lower(), []).append(value.strip())
    return out


def _forbids_framing(headers: dict[str, list[str]]) -> bool:
    return headers.get("content-security-policy") == ["frame-ancestors 'self'"] and \
        headers.get("x-frame-options") == ["DENY"]


def _other_server(target: str = "about:blank"):
    """Another service on the studio's host; its page frames `target`."""
    return other_site(f"<p>another site</p><iframe id=f src='{target}' width=600 height=400></iframe>")


# --------------------------------------------------------------------------- 1. no framing by other sites

def test_every_http_response_forbids_framing_raw(studio, port):
    s = studio(host="0.0.0.0")
    control, viewer = s.app.lan_urls("127.0.0.1")
    viewer_path = viewer.split(f":{port}", 1)[1]
    host = f"127.0.0.1:{port}"
    for request_line in (f"GET {viewer_path} HTTP/1.1", "GET / HTTP/1.1", "GET /missing.js HTTP/1.1",
                         f"GET {control.split(f':{port}', 1)[1]} HTTP/1.1"):
        response = _raw_http(port, request_line, host)
        assert _forbids_framing(_headers(response)), (request_line, response[:300])
    refused = _raw_http(port, "GET / HTTP/1.1", "evil.example")
    assert b" 403 " in refused.split(b"\r\n", 1)[0] and _forbids_framing(_headers(refused))
    # the websocket's own answer (101) too
    with ws_connect(f"ws://127.0.0.1:{port}/{viewer_path[1:]}", subprotocols=[SUBPROTOCOL], open_timeout=30) as ws:
        assert ws.response.headers["Content-Security-Policy"] == "frame-ancestors 'self'"
        assert ws.response.headers["X-Frame-Options"] == "DENY"


@pytest.mark.browser
@pytest.mark.parametrize("lan", [False, True], ids=["loopback", "viewer-link"])
def test_another_site_cannot_frame_the_studio(studio, port, page, lan):
    """An attacker's page frames the studio under the user's pointer: Chromium must refuse to show it."""
    s = studio(host="0.0.0.0" if lan else "127.0.0.1")
    target = s.app.lan_urls("127.0.0.1")[1] if lan else f"http://127.0.0.1:{port}/"
    server, _cookies = _other_server(target)
    blocked: list[str] = []
    page.on("console", lambda m: blocked.append(m.text) if "frame" in m.text.lower() else None)
    try:
        page.goto(f"http://localhost:{server.server_port}/", timeout=60000)  # another origin, as an attacker's
        for _ in range(300):  # Chromium says it refused the frame (up to 30 s; the page's events come on its waits)
            if any("frame-ancestors" in text or "X-Frame-Options" in text for text in blocked):
                break
            page.wait_for_timeout(100)
        page.wait_for_timeout(500)  # a frame that was drawn after all would have its page by now
        frame = page.frame_locator("#f")
        assert frame.locator("#root").count() == 0, "the studio's page was drawn inside another site"
        assert len(s.app.tabs) == 0, "no tab connected from inside the frame"
    finally:
        server.shutdown()
    assert any("frame-ancestors" in text or "X-Frame-Options" in text for text in blocked), blocked


# --------------------------------------------------------------------------- 2. the token stays with the studio's port

@pytest.mark.browser
def test_other_ports_of_the_host_never_receive_a_token_and_what_they_get_opens_nothing(studio, port, page):
    s = studio(host="0.0.0.0")
    control, viewer = s.app.lan_urls("127.0.0.1")
    server, cookies = _other_server()
    try:
        for link in (control, viewer):
            open_studio(page, link, timeout_ms=90000)
            assert "token" not in page.url, "the token left the address bar"
            page.reload()  # a reload keeps working: the tab's sessionStorage still has the token
            open_studio(page, page.url, timeout_ms=90000)
            page.goto(f"http://127.0.0.1:{server.server_port}/", timeout=60000)  # same host, another port
        assert cookies, "the other service was visited"
        for cookie in cookies:
            assert s.app.policy.control_token not in cookie and s.app.policy.viewer_token not in cookie, cookie
        received = cookies[-1]
        assert f"studio_page_{port}=" in received, "the page key does reach other ports: it must open nothing"
        # replayed to the studio as its own page would, what the other port got opens no websocket
        with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
            ws_connect(f"ws://127.0.0.1:{port}/", subprotocols=[SUBPROTOCOL], open_timeout=30,
                       origin=f"http://127.0.0.1:{port}", additional_headers={"Cookie": received})
        assert refused.value.response.status_code == 403
    finally:
        server.shutdown()
        page.context.clear_cookies()


# --------------------------------------------------------------------------- 3. uploads bounded by what arrives

@pytest.mark.parametrize("part_count", [300, 1], ids=["300-parts", "1-part"])
def test_an_upload_sending_more_than_it_announced_is_dropped_with_its_connection(studio, port, part_count):
    s = studio()
    ws = _control_client(port)
    uuid = _find_element(ws, "GuiUploadButtonMessage")
    assert wait_until(lambda: len(s.app.tabs) == 1, 60)
    gui = s.app.tabs[0].client.gui
    _send(ws, {"type": "FileTransferStartUpload", "source_component_uuid": uuid, "transfer_uuid": "t1",
               "filename": "x.obj", "mime_type": "text/plain", "part_count": part_count, "size_bytes": 1000})
    part = b"v 0 0 0\n" * (MiB // 8)
    sent = 0
    closed = None
    try:
        for index in range(60):  # 60 MiB: three times the limit
            _send(ws, {"type": "FileTransferPart", "source_component_uuid": uuid, "transfer_uuid": "t1",
                       "part_index": index % part_count, "content": part})
            sent += len(part)
            try:  # give a loaded server its turn to read and drop, else loopback buffers take the whole 60 MiB
                ws.recv(timeout=0.2)
            except TimeoutError:
                pass
        deadline = time.monotonic() + 15  # the close may trail the parts still in flight
        while time.monotonic() < deadline:
            ws.recv(timeout=deadline - time.monotonic())
    except websockets.exceptions.ConnectionClosed as exc:
        closed = exc
    except TimeoutError:
        pass
    finally:
        ws.close()
    assert closed is not None, f"the connection stayed open through {sent / MiB:.0f} MiB"
    assert closed.rcvd is not None and closed.rcvd.code == 1008
    assert sent <= 40 * MiB, f"dropped only after {sent / MiB:.0f} MiB"
    assert wait_until(lambda: gui._current_file_upload_states == {}, 60), "nothing of it is kept"
    assert s.app.gate.malformed >= 1
    with _control_client(port) as again:  # the studio serves on
        assert again.recv(timeout=30)


# --------------------------------------------------------------------------- 4. redirects, Host, malformed updates

def test_the_token_page_echoes_no_path_and_never_redirects(studio, port):
    s = studio(host="0.0.0.0")
    token = s.app.policy.control_token
    host = f"127.0.0.1:{port}"
    for path in (f"/\\evil.example/?token={token}", f"//evil.example/?token={token}", f"/?token={token}&next=//evil"):
        response = _raw_http(port, f"GET {path} HTTP/1.1", host)
        status = response.split(b"\r\n", 1)[0]
        headers = _headers(response)
        assert b" 30" not in status and "location" not in headers, (path, status, headers.get("location"))
        assert b"evil" not in response, path
        assert all(token not in c for c in headers.get("set-cookie", [])), "no token in a cookie"
    page = _raw_http(port, f"GET /?token={token} HTTP/1.1", host)
    assert b" 200 " in page.split(b"\r\n", 1)[0]
    assert b'history.replaceState(null, "", "/")' in page, "the address bar is left at the bare path /"
    assert token.encode() not in page.split(b"\r\n\r\n", 1)[1], "the page does not carry the token itself"


@pytest.mark.parametrize("lan", [False, True], ids=["loopback", "lan"])
def test_a_host_with_userinfo_is_refused_for_websocket_and_http(studio, port, lan):
    s = studio(host="0.0.0.0" if lan else "127.0.0.1")
    query = f"?token={s.app.policy.control_token}" if lan else ""
    for host in (f"evil@127.0.0.1:{port}", f"evil.example@127.0.0.1:{port}", f"127.0.0.1:{port}@evil.example"):
        response = _raw_http(port, f"GET /{query} HTTP/1.1", host)
        assert b" 403 " in response.split(b"\r\n", 1)[0], (host, response[:200])
        with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
            raw.sendall((f"GET /{query} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                         f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                         f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n").encode())
            answer = raw.recv(4096)
        assert b" 403 " in answer.split(b"\r\n", 1)[0], (host, answer[:200])
    assert len(s.app.tabs) == 0


def test_malformed_gui_updates_leave_no_traceback_and_change_nothing(studio, port, caplog, capfd):
    s = studio()
    caplog.set_level(logging.DEBUG)
    ws = _control_client(port)
    uuid = _find_element(ws, "GuiNumberMessage", "Rate [Hz]")
    assert wait_until(lambda: len(s.app.tabs) == 1, 60)
    handle = s.app.tabs[0].client.gui._gui_input_handle_from_uuid[uuid]
    # the value the panel refresh keeps showing: read once it shows the simulator's steady rate
    assert wait_until(lambda: handle._impl.value > 0, 60)
    value_before = handle._impl.value
    for updates in ({"value": "not a number"}, {"value": [1, 2]}, {"update_cb": 5}, {"removed": True},
                    {"nonexistent": 1}, 7, None):
        _send(ws, {"type": "GuiUpdateMessage", "uuid": uuid, "updates": updates})
    _send(ws, {"type": "GuiUpdateMessage", "uuid": [1, 2], "updates": {"value": 1}})
    assert wait_until(lambda: s.app.gate.malformed >= 8, 60), s.app.gate.malformed
    assert handle._impl.value == value_before and isinstance(handle._impl.update_cb, list)
    assert not handle._impl.removed
    # messages viser cannot even decode end that connection, with one line
    for junk in (msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid}), b"\xc1garbage"):
        with _control_client(port) as bad:
            bad.send(junk)
            with pytest.raises(websockets.exceptions.ConnectionClosed):
                deadline = time.monotonic() + 20
                while time.monotonic() < deadline:
                    bad.recv(timeout=max(0.01, deadline - time.monotonic()))
    assert wait_until(lambda: s.app.gate.malformed >= 10, 60), s.app.gate.malformed
    ws.close()
    time.sleep(1.0)
    out, err = capfd.readouterr()
    # the studio's own log: the test's websocket client (websockets.client) may log its own close timing out
    fmt = logging.Formatter()
    studio_log = "\n".join(fmt.format(r) for r in caplog.records if not r.name.startswith("websockets.client"))
    logged = studio_log + out + err
    assert "Traceback" not in logged, logged[-3000:]
    assert logged.count("dropped a GUI update") >= 8
    with _control_client(port) as again:  # the studio serves on
        assert again.recv(timeout=30)


# --------------------------------------------------------------------------- 5. shutdown whatever the clients do

def _stalled_client(port: int):
    """A control client that presses Start recording, then stops reading its socket (a frozen tab)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.settimeout(30)
    sock.connect(("127.0.0.1", port))
    # a queue of one frame: once the test stops calling recv(), websockets stops reading the socket
    ws = ws_connect(f"ws://127.0.0.1:{port}/", sock=sock, subprotocols=[SUBPROTOCOL], open_timeout=30,
                    max_size=None, max_queue=1)
    _send(ws, CAMERA)
    start = _find_element(ws, "GuiButtonMessage", "Start recording", timeout_s=90)
    _send(ws, {"type": "GuiUpdateMessage", "uuid": start, "updates": {"value": True}})
    return ws


@pytest.mark.parametrize("boards", [1, 8])
def test_sigterm_with_a_client_that_stopped_reading_exits_0_within_3_s(tmp_path, port, boards):
    devices = [f"sim://?seed={i}" for i in range(boards)]
    rrd = tmp_path / "live.rrd"
    out_path, err_path = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    with open(out_path, "w") as out, open(err_path, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "studio", "run", "--no-browser", "--port", str(port),
                                 "--rerun", str(rrd), *devices], cwd=tmp_path, stdout=out, stderr=err, text=True)
    ws = None
    try:
        assert wait_until(lambda: "Studio running" in out_path.read_text(), 90), err_path.read_text()
        ws = _stalled_client(port)
        assert wait_until(lambda: list((tmp_path / "recordings").glob("session-*.sfr")), 60), "recording started"
        time.sleep(4.0)  # the studio goes on sending; the client's buffers and then the studio's fill up
        took = sigterm_seconds(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
        if ws is not None:
            ws.socket.close()
    assert took < 3.0, f"SIGTERM took {took:.2f} s; stderr:\n{err_path.read_text()[-2000:]}"
    assert proc.returncode == 0, err_path.read_text()
    [recording] = (tmp_path / "recordings").glob("session-*.sfr")
    report: list = []
    records = list(iter_records(recording, report))
    assert report[0].damaged_bytes == 0 and report[0].clean_end and records[-1].kind == END, "closed cleanly"
    assert rrd.stat().st_size > 0
