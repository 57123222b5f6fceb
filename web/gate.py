"""Applies the access policy to viser's server: foreign pages are refused at the handshake, each tab gets a role.

viser 1.1.1 (pinned in pyproject.toml) has no hook for the handshake, so this module is the one place
the studio reaches inside viser's server, and only at two named attributes, `ViserServer._websock_server` and
its `_live_connections` (web.viser_casts is the one place inside its handles). Two layers, so that neither
alone must be perfect:

1. **At the handshake.** Right after the server starts, a probe connection of our own (marked with a
   per-launch secret header) finds the `websockets` server behind viser and wraps its public
   `process_request`. From then on every HTTP request and websocket handshake is decided by
   `web.access.decide` first: a refused one gets HTTP 403 (or the LAN token's 303 redirect) and never
   reaches viser.
2. **Before any state is sent.** viser runs its connection callbacks before it starts sending to a new
   client. Ours decides again from the same request and closes a refused connection there (code 1008),
   so even a connection that raced the probe never sees a GUI element. It also records each tab's role.

The gate also gives viser's message buffers an event that a thread other than the server's loop
cannot corrupt (`LoopSafeEvent`, on `_broadcast_buffer` and each tab's `_client_state_from_id` buffer).
Around the same two attributes the gate also puts `web.page`'s headers on every HTTP response (and
the token script in the LAN page), bounds uploads by the bytes that arrive (`web.uploads`), refuses
malformed GUI updates before viser applies them (`web.gui_updates`), and at shutdown closes every
connection without waiting on a client that stopped reading.

viser would also open a public share tunnel when any client asks (`ShareUrlRequest`); the studio
never does.
"""

from __future__ import annotations

import asyncio
import dataclasses
import http
import logging
import secrets
import threading

import viser
from websockets.sync.client import connect as ws_connect
from websockets.typing import Subprotocol

from viser import _messages as viser_messages

from web.access import CONTROL, VIEWER, AccessPolicy, Decision, decide
from web.gui_updates import update_problem
from web.page import FRAME_HEADERS, with_token_script_encoded
from web.uploads import Refusal, UploadLedger

log = logging.getLogger(__name__)

PROBE_HEADER = "X-Studio-Probe"
MAX_UPLOAD_BYTES = 20 * 1024 * 1024
"""Largest file a page may upload (a board model), bytes (default 20 MiB)."""
VIEWER_REFUSED_MESSAGES = (
    viser_messages.GuiUpdateMessage, viser_messages.GuiButtonHoldMessage, viser_messages.GuiFormSubmitMessage,
    viser_messages.GuiFormDirtyMessage, viser_messages.FileTransferStartUpload, viser_messages.FileTransferPart,
    viser_messages.CommandTriggerMessage,
)
"""Everything a page sends to press, type or upload: a viewer's connection has no handler for any of them."""
CLOSE_POLICY_VIOLATION = 1008
"""RFC 6455 close code for "the endpoint received a message that violates its policy"."""
CLOSE_GOING_AWAY = 1001
"""RFC 6455 close code for "the server is going down"."""
DROPPED = "\0dropped by the studio"
"""What a refused message's id is set to, so that none of viser's handlers finds its target."""


class LoopSafeEvent(asyncio.Event):
    """An `asyncio.Event` whose `set()` from a thread other than its loop's wakes no waiter there.

    viser 1.1.1's message buffer calls `message_event.set()` from whichever thread pushes a message (the
    studio's refresh and tab threads), then `loop.call_soon_threadsafe(message_event.set)`. The first call
    walks the event's waiter deque off the loop while the loop adds and removes waiters: under load that
    raised `RuntimeError: deque mutated during iteration` in the pushing thread and killed the display
    loop. Off the loop this `set()` does nothing; the thread-safe call that always follows it (at once, or
    when an atomic block ends) sets the flag and wakes the waiters on the loop. viser reads the flag only
    on the loop (`wait()`, `clear()`), so nothing reads it in between.
    """

    def set(self) -> None:
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            return  # another thread: the loop's own set() follows through call_soon_threadsafe
        loop = getattr(self, "_loop", None)
        if loop is not None and running is not loop:
            return
        super().set()


class GateError(RuntimeError):
    """The access check could not be installed; the studio must not run without it."""


class Gate:
    """Decides every request to `server` by `policy`; `role(client_id)` says what a tab may do."""

    def __init__(self, server: viser.ViserServer, policy: AccessPolicy, probe_host: str,
                 max_upload_bytes: int = MAX_UPLOAD_BYTES) -> None:
        self.policy = policy
        self.refused = 0
        """Requests and connections refused so far (HTTP and websocket)."""
        self._roles: dict[int, str] = {}
        self.malformed = 0
        """Messages refused as malformed so far (GUI updates, uploads that broke their announcement)."""
        self._refused_uploads: dict[tuple[int, str], int] = {}
        self._uploads = UploadLedger(max_upload_bytes)
        self._dropped: set[int] = set()
        """Tabs whose connection is being closed for a broken upload: nothing more of theirs is kept."""
        self._closing: set[asyncio.Task] = set()
        self._page_cache: dict[tuple[bytes, str], bytes] = {}
        self._lock = threading.Lock()
        self._probe_secret = secrets.token_hex(16)
        self._installed = threading.Event()
        self._server = server
        self._ws_server = None
        """The `websockets` server behind viser (found by the probe)."""
        self._websock = server._websock_server  # viser 1.1.1 internals: see the module docstring
        # Before any tab connects, so that no producer waits on the event being replaced.
        self._websock._broadcast_buffer.message_event = LoopSafeEvent()
        self._websock.on_client_connect(self._on_connection)
        self._websock.on_client_disconnect(self._on_disconnection)
        # Server-level handlers run before a tab's own (its task is created first), and ours first among
        # them: an upload is cut, and a malformed update refused, before viser keeps or applies anything.
        for message_cls, check in ((viser_messages.FileTransferStartUpload, self._check_upload),
                                   (viser_messages.FileTransferPart, self._count_upload_part),
                                   (viser_messages.GuiUpdateMessage, self._check_gui_update)):
            self._websock._incoming_handlers.setdefault(message_cls, []).insert(0, check)
        # viser looks this method up when a ShareUrlRequest arrives: the studio never opens a public tunnel.
        server.request_share_url = self._refuse_share  # type: ignore[method-assign]
        self._probe(probe_host, server.get_port())

    @property
    def max_upload_bytes(self) -> int:
        """Largest upload a tab may have in flight, bytes."""
        return self._uploads.max_bytes

    @max_upload_bytes.setter
    def max_upload_bytes(self, value: int) -> None:
        self._uploads.max_bytes = value

    def role(self, client_id: int) -> str | None:
        """CONTROL or VIEWER for a tab that passed the check; None for one that did not (or is gone)."""
        with self._lock:
            return self._roles.get(client_id)

    def refused_upload(self, client_id: int, filename: str) -> int | None:
        """The announced size in bytes when this tab's upload `filename` was refused as too large (once)."""
        with self._lock:
            return self._refused_uploads.pop((client_id, filename), None)

    # ------------------------------------------------------------------ installation

    def _probe(self, host: str, port: int) -> None:
        target = f"[{host}]" if ":" in host else host
        try:
            with ws_connect(f"ws://{target}:{port}/", open_timeout=5.0, close_timeout=2.0,
                            subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
                            additional_headers={PROBE_HEADER: self._probe_secret}) as probe:
                if not self._installed.wait(5.0):
                    raise GateError("the access check did not install within 5 s")
                probe.close()
        except GateError:
            raise
        except Exception as exc:  # any failure here means the studio would run unguarded
            raise GateError(f"cannot install the access check on {host}:{port}: {exc}") from exc
        if not self._installed.is_set():
            raise GateError("the access check did not install")

    def _install(self, websockets_server) -> None:
        original = websockets_server.process_request
        original_handler = websockets_server.handler

        def process_request(connection, request):
            websocket = request.headers.get("Upgrade", "").lower() == "websocket"
            if websocket and request.headers.get(PROBE_HEADER) is not None:
                return None  # only ever our own probe; checked again in _on_connection
            decision = decide(self.policy, request.path, request.headers, websocket)
            if decision.status != 200:
                return self._respond(connection, decision)
            response = original(connection, request) if original is not None else None
            return self._page(response, decision) if response is not None else None

        def process_response(_connection, _request, response):
            # Every HTTP response, refusals and the websocket's 101 included, forbids framing.
            for name, value in FRAME_HEADERS:
                _replace_header(response.headers, name, value)
            return None

        async def handler(connection) -> None:
            # viser lets a message it cannot decode end its handler with an exception, which websockets
            # logs with a traceback: one line here instead, and the connection is closed for it.
            try:
                await original_handler(connection)
            except Exception as exc:
                self._count_malformed(f"closed a websocket after a message viser could not read "
                                      f"({type(exc).__name__}: {str(exc)[:120]})")
                await _close_within(connection, CLOSE_POLICY_VIOLATION, "malformed message", 1.0)

        websockets_server.process_request = process_request
        websockets_server.process_response = process_response
        websockets_server.handler = handler
        self._ws_server = websockets_server
        self._installed.set()

    def _respond(self, connection, decision: Decision):
        if decision.status == 403:
            self._count_refusal(decision)
        response = connection.respond(http.HTTPStatus(decision.status), decision.reason + "\n")
        for name, value in decision.headers:
            response.headers[name] = value
        # The refusal page is plain text, never markup, and is not cached.
        _replace_header(response.headers, "Content-Type", "text/plain; charset=utf-8")
        _replace_header(response.headers, "Cache-Control", "no-store")
        return response

    def _page(self, response, decision: Decision):
        """viser's response to an allowed HTTP request, with the decision's headers; on a LAN its page
        carries the token script (web.page)."""
        for name, value in decision.headers:
            response.headers[name] = value
        if not (self.policy.lan and response.status_code == 200
                and response.headers.get("Content-Type", "").startswith("text/html")):
            return response
        encoding = response.headers.get("Content-Encoding", "identity")
        key = (response.body, encoding)
        if key not in self._page_cache:  # viser sends the same cached bytes every time
            self._page_cache[key] = with_token_script_encoded(response.body, encoding)
        body = self._page_cache[key]
        _replace_header(response.headers, "Content-Length", str(len(body)))
        _replace_header(response.headers, "Cache-Control", "no-store")
        return dataclasses.replace(response, body=body)

    # ------------------------------------------------------------------ shutdown

    def close_connections(self, timeout_s: float = 0.5) -> None:
        """Closes every websocket within `timeout_s`: politely when the client reads, cut off when not.

        websockets waits for a close frame to be written, without a bound, and viser's stop waits for
        that: a page that stopped reading its socket held the studio's shutdown for seconds.
        """
        loop = self._websock._background_event_loop
        if self._ws_server is None or loop is None or loop.is_closed():
            return
        connections = list(self._ws_server.handlers)

        async def close_all() -> None:
            await asyncio.gather(*(_close_within(c, CLOSE_GOING_AWAY, "the studio is stopping", timeout_s)
                                   for c in connections))
        try:
            asyncio.run_coroutine_threadsafe(close_all(), loop).result(timeout_s + 0.5)
        except Exception as exc:  # a loop already stopping: viser's own stop follows regardless
            log.debug("closing the connections: %s", exc)

    # ------------------------------------------------------------------ per connection

    async def _on_connection(self, conn) -> None:
        state = self._websock._client_state_from_id.get(conn.client_id)
        if state is not None:  # connect callbacks run before the tab's producers start waiting
            state.message_buffer.message_event = LoopSafeEvent()
        raw = self._websock._live_connections.get(conn.client_id)
        if raw is None:
            return
        request = raw.request
        probe = request.headers.get(PROBE_HEADER) if request is not None else None
        if probe is not None and secrets.compare_digest(probe, self._probe_secret) and not self._installed.is_set():
            self._install(raw.server)
            await raw.close(1000, "probe done")
            return
        decision = (decide(self.policy, request.path, request.headers, websocket=True) if request is not None
                    else Decision(False, reason="no handshake request"))
        if probe is not None or not decision.allowed:
            if decision.allowed:  # a probe header that is not ours, or a second probe
                decision = Decision(False, reason="unexpected probe")
            self._count_refusal(decision)
            await raw.close(CLOSE_POLICY_VIOLATION, _close_reason(decision.reason))
            return
        role = decision.role or CONTROL
        if role == VIEWER:
            # A viewer's tab is sent everything but nothing it sends can press, type or upload.
            for message_cls in VIEWER_REFUSED_MESSAGES:
                try:
                    conn.unregister_handler(message_cls)
                except (AssertionError, KeyError):
                    pass  # no handler of that kind was registered
        with self._lock:
            self._roles[conn.client_id] = role

    async def _on_disconnection(self, conn) -> None:
        with self._lock:
            self._roles.pop(conn.client_id, None)
            for key in [k for k in self._refused_uploads if k[0] == conn.client_id]:
                del self._refused_uploads[key]
            self._uploads.forget(conn.client_id)
            self._dropped.discard(conn.client_id)

    # ------------------------------------------------------------------ what a tab sends (on viser's loop)

    def _check_upload(self, client_id: int, message) -> None:
        if client_id in self._dropped:
            message.source_component_uuid = DROPPED  # viser starts no transfer for an unknown input
            return
        if not _ints(message.size_bytes, message.part_count) or not isinstance(message.transfer_uuid, str):
            refusal = Refusal(False, "its size or part count is not a number")
        else:
            refusal = self._uploads.start(client_id, message.transfer_uuid, message.size_bytes, message.part_count)
        if refusal is None:
            return
        if not refusal.too_large:
            message.source_component_uuid = DROPPED  # viser starts no transfer for an unknown input
            self._drop(client_id, f"dropped an upload and its connection (tab {client_id}): {refusal.reason}")
            return
        # The tab is told (TabView.load_model). viser finishes a zero-part transfer at once, with no
        # bytes, and ignores the parts that follow.
        with self._lock:
            self._refused_uploads[(client_id, message.filename)] = int(message.size_bytes)
        log.warning("refused an upload of %d bytes (limit %d)", message.size_bytes, self.max_upload_bytes)
        message.part_count = 0
        message.size_bytes = 0

    def _count_upload_part(self, client_id: int, message) -> None:
        if client_id in self._dropped:
            message.transfer_uuid = DROPPED
            return
        if not _ints(message.part_index) or not isinstance(message.content, bytes) \
                or not isinstance(message.transfer_uuid, str):
            problem = "a part that is not bytes at an index"
        else:
            problem = self._uploads.part(client_id, message.transfer_uuid, message.part_index, len(message.content))
        if problem is None:
            return
        message.transfer_uuid = DROPPED  # viser keeps nothing of this part
        self._drop(client_id, f"dropped an upload and its connection (tab {client_id}): {problem}")
        # what viser buffered of it goes with the connection (viser drops a closed tab's uploads)

    def _check_gui_update(self, client_id: int, message) -> None:
        if not isinstance(message.uuid, str):
            problem = "its input id is not a string"
        else:
            handle = self._input_handle(client_id, message.uuid)
            if handle is None:
                return  # viser ignores an update for an input it does not know
            problem = update_problem(handle._impl.value, message.updates)
        if problem is not None:
            self._count_malformed(f"dropped a GUI update from tab {client_id}: {problem}")
            message.uuid = DROPPED

    def _input_handle(self, client_id: int, uuid: str):
        client = self._server.get_clients().get(client_id)
        for gui in ((client.gui,) if client is not None else ()) + (self._server.gui,):
            handle = gui._gui_input_handle_from_uuid.get(uuid)  # viser 1.1.1 internals, as above
            if handle is not None:
                return handle
        return None

    def _drop(self, client_id: int, message: str) -> None:
        self._count_malformed(message)
        self._dropped.add(client_id)
        raw = self._websock._live_connections.get(client_id)
        if raw is not None:
            task = asyncio.get_running_loop().create_task(
                _close_within(raw, CLOSE_POLICY_VIOLATION, "an upload broke its announcement", 1.0))
            self._closing.add(task)
            task.add_done_callback(self._closing.discard)

    def _count_malformed(self, message: str) -> None:
        with self._lock:
            self.malformed += 1
        log.warning("%s", message)

    def _count_refusal(self, decision: Decision) -> None:
        with self._lock:
            self.refused += 1
        log.warning("refused a connection: %s", decision.reason)

    def _refuse_share(self, *_args, **_kwargs) -> None:
        log.warning("a page asked for a public share link; the studio never opens one")


async def _close_within(connection, code: int, reason: str, timeout_s: float) -> None:
    """Closes `connection` with `code`, or cuts it off after `timeout_s` (a client that stopped reading
    never takes the close frame)."""
    try:
        await asyncio.wait_for(connection.close(code, _close_reason(reason)), timeout_s)
    except (TimeoutError, asyncio.TimeoutError):
        pass
    except Exception as exc:  # already closed or failed: nothing left to wait for
        log.debug("closing a websocket: %s", exc)
    connection.transport.abort()


def _ints(*values) -> bool:
    return all(isinstance(v, int) and not isinstance(v, bool) for v in values)


def _replace_header(headers, name: str, value: str) -> None:
    """Sets header `name` to `value` alone (websockets' Headers appends on assignment)."""
    if name in headers:
        del headers[name]
    headers[name] = value


def _close_reason(text: str) -> str:
    """A websocket close reason fits 123 bytes of UTF-8 (RFC 6455 §5.5)."""
    data = text.encode()[:123]
    return data.decode(errors="ignore")
