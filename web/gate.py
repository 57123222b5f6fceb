"""Applies the access policy to viser's server: foreign pages are refused at the handshake, each tab gets a role.

viser 1.1.1 (pinned in pyproject.toml) has no hook for the handshake, so this module is the one place
the studio reaches inside viser, and only at two named attributes, `ViserServer._websock_server` and
its `_live_connections`. Two layers, so that neither alone must be perfect:

1. **At the handshake.** Right after the server starts, a probe connection of our own (marked with a
   per-launch secret header) finds the `websockets` server behind viser and wraps its public
   `process_request`. From then on every HTTP request and websocket handshake is decided by
   `web.access.decide` first: a refused one gets HTTP 403 (or the LAN token's 303 redirect) and never
   reaches viser.
2. **Before any state is sent.** viser runs its connection callbacks before it starts sending to a new
   client. Ours decides again from the same request and closes a refused connection there (code 1008),
   so even a connection that raced the probe never sees a GUI element. It also records each tab's role.

viser would also open a public share tunnel when any client asks (`ShareUrlRequest`); the studio
never does.
"""

from __future__ import annotations

import http
import logging
import secrets
import threading

import viser
from websockets.sync.client import connect as ws_connect
from websockets.typing import Subprotocol

from viser import _messages as viser_messages

from web.access import CONTROL, VIEWER, AccessPolicy, Decision, decide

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


class GateError(RuntimeError):
    """The access check could not be installed; the studio must not run without it."""


class Gate:
    """Decides every request to `server` by `policy`; `role(client_id)` says what a tab may do."""

    def __init__(self, server: viser.ViserServer, policy: AccessPolicy, probe_host: str,
                 max_upload_bytes: int = MAX_UPLOAD_BYTES) -> None:
        self.policy = policy
        self.max_upload_bytes = max_upload_bytes
        self.refused = 0
        """Requests and connections refused so far (HTTP and websocket)."""
        self._roles: dict[int, str] = {}
        self._refused_uploads: dict[tuple[int, str], int] = {}
        self._lock = threading.Lock()
        self._probe_secret = secrets.token_hex(16)
        self._installed = threading.Event()
        self._websock = server._websock_server  # viser 1.1.1 internals: see the module docstring
        self._websock.on_client_connect(self._on_connection)
        self._websock.on_client_disconnect(self._on_disconnection)
        # Server-level handlers run before a tab's own, so an oversized upload is cut before it is buffered.
        self._websock.register_handler(viser_messages.FileTransferStartUpload, self._check_upload)
        # viser looks this method up when a ShareUrlRequest arrives: the studio never opens a public tunnel.
        server.request_share_url = self._refuse_share  # type: ignore[method-assign]
        self._probe(probe_host, server.get_port())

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

        def process_request(connection, request):
            websocket = request.headers.get("Upgrade", "").lower() == "websocket"
            if websocket and request.headers.get(PROBE_HEADER) is not None:
                return None  # only ever our own probe; checked again in _on_connection
            decision = decide(self.policy, request.path, request.headers, websocket)
            if decision.status != 200:
                return self._respond(connection, decision)
            return original(connection, request) if original is not None else None

        websockets_server.process_request = process_request
        self._installed.set()

    def _respond(self, connection, decision: Decision):
        if decision.status == 403:
            self._count_refusal(decision)
        response = connection.respond(http.HTTPStatus(decision.status), decision.reason + "\n")
        for name, value in decision.headers:
            response.headers[name] = value
        # The refusal page is plain text, never markup, and is not cached.
        response.headers["Content-Type"] = "text/plain; charset=utf-8"
        response.headers["Cache-Control"] = "no-store"
        return response

    # ------------------------------------------------------------------ per connection

    async def _on_connection(self, conn) -> None:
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

    def _check_upload(self, client_id: int, message) -> None:
        if 0 <= message.size_bytes <= self.max_upload_bytes:
            return
        # viser finishes a zero-part transfer at once, with no bytes, and ignores the parts that follow.
        with self._lock:
            self._refused_uploads[(client_id, message.filename)] = int(message.size_bytes)
        log.warning("refused an upload of %d bytes (limit %d)", message.size_bytes, self.max_upload_bytes)
        message.part_count = 0
        message.size_bytes = 0

    def _count_refusal(self, decision: Decision) -> None:
        with self._lock:
            self.refused += 1
        log.warning("refused a connection: %s", decision.reason)

    def _refuse_share(self, *_args, **_kwargs) -> None:
        log.warning("a page asked for a public share link; the studio never opens one")


def _close_reason(text: str) -> str:
    """A websocket close reason fits 123 bytes of UTF-8 (RFC 6455 §5.5)."""
    data = text.encode()[:123]
    return data.decode(errors="ignore")
