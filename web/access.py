"""Who may open the studio's page and websocket: its own page only, and on a LAN only with a token.

A browser tab on any site can open `ws://127.0.0.1:8080` and press the studio's buttons unless the
server checks who is asking. Three rules, decided here from the request alone (no I/O):

- **Same origin.** A browser always sends `Origin` on a websocket handshake. It must be the studio's
  own origin, `http://` + the `Host` the browser used. A client with no `Origin` is not a browser.
- **Known host on loopback.** Served on 127.0.0.1, the `Host` must be a loopback name with our port.
  This refuses DNS rebinding (`evil.example` re-pointed at 127.0.0.1 sends `Host: evil.example`).
- **A token on a LAN.** Served wider than loopback, every websocket needs the per-launch token in its
  URL (`?token=T`). A browser opens `/?token=T` once; the page keeps the token in its tab's
  `sessionStorage`, which only the studio's own origin (scheme, host *and port*) can read, and hands it
  to the websocket (`web.page`). The token is never put in a cookie: browsers send cookies to every
  port of a host, so any other service there would receive it. The cookie the page gets instead holds
  a separate page key that only serves the page again (viser's public client, no state): replayed to
  the websocket it opens nothing. A second token gives a read-only viewer.
- **A strict `Host`.** A name or address, an optional port and nothing else (no userinfo, no path).

`decide()` returns a `Decision`; `web.gate` applies it to viser's server.
"""

from __future__ import annotations

import hmac
import re
import secrets
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from typing import Mapping
from urllib.parse import parse_qs

LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})
"""Host names that mean this machine; `--host` among them serves loopback only."""

CONTROL = "control"
VIEWER = "viewer"


@dataclass(frozen=True, slots=True)
class AccessPolicy:
    """What a request must show to reach the studio on `port`."""

    port: int
    """The port the studio serves on (the browser's `Host` carries it)."""
    lan: bool
    """Served beyond loopback: every request needs a token."""
    control_token: str | None = None
    """Opens the full studio (LAN only)."""
    viewer_token: str | None = None
    """Opens a read-only view: everything shown, nothing pressed (LAN only)."""
    page_key: str | None = None
    """Serves the page again on a reload (LAN only; kept in a cookie): never a websocket, never a role."""

    @staticmethod
    def for_host(host: str, port: int) -> "AccessPolicy":
        """Loopback for a loopback `host`; otherwise a LAN policy with fresh tokens (32 random bytes each)."""
        if host in LOOPBACK_HOSTS:
            return AccessPolicy(port=port, lan=False)
        return AccessPolicy(port=port, lan=True, control_token=secrets.token_urlsafe(32),
                            viewer_token=secrets.token_urlsafe(32), page_key=secrets.token_urlsafe(32))

    @property
    def cookie_name(self) -> str:
        # Cookies ignore the port: two studios on one machine must not read each other's page key.
        return f"studio_page_{self.port}"

    def page_cookie(self) -> str:
        """The `Set-Cookie` value that lets this browser reload the page (the page key, not a token)."""
        return f"{self.cookie_name}={self.page_key}; Path=/; HttpOnly; SameSite=Strict"

    def is_page_key(self, value: str | None) -> bool:
        return bool(self.lan and self.page_key and value
                    and hmac.compare_digest(value.encode(), self.page_key.encode()))

    def role_of_token(self, token: str | None) -> str | None:
        if not self.lan or not token:
            return None
        # Constant-time comparison: the token must not leak through timing.
        if self.control_token and hmac.compare_digest(token.encode(), self.control_token.encode()):
            return CONTROL
        if self.viewer_token and hmac.compare_digest(token.encode(), self.viewer_token.encode()):
            return VIEWER
        return None

    def url(self, host: str, role: str = CONTROL) -> str:
        """The URL to print for `host`: with the role's token on a LAN."""
        base = f"http://{_bracket(host)}:{self.port}/"
        if not self.lan:
            return base
        return f"{base}?token={self.control_token if role == CONTROL else self.viewer_token}"


@dataclass(frozen=True, slots=True)
class Decision:
    """The answer to one request."""

    allowed: bool
    role: str | None = None
    """CONTROL or VIEWER when allowed."""
    status: int = 200
    """HTTP status when answered here (403 refused); 200 means: let viser serve it."""
    reason: str = ""
    """Why it was refused, in plain words (sent as the response body and the websocket close reason)."""
    headers: tuple[tuple[str, str], ...] = ()
    """Extra response headers (the page key's cookie)."""


def decide(policy: AccessPolicy, path: str, headers: Mapping[str, str], websocket: bool) -> Decision:
    """Allows or refuses one HTTP request or websocket handshake.

    `headers` is looked up case-insensitively by the caller's mapping (websockets' `Headers` is).
    """
    host = headers.get("Host") or ""
    origin = headers.get("Origin")
    parsed = parse_host(host)
    if parsed is None:
        # Not echoed: a malformed name is no one's address.
        return _refuse("this studio refuses a malformed or missing Host header")
    hostname, port = parsed
    if origin is not None and not _same_origin(origin, parsed):
        return _refuse(f"this studio only answers its own page, not {origin}")
    if not policy.lan:
        if hostname not in LOOPBACK_HOSTS or port != policy.port:
            return _refuse(f"this studio answers on 127.0.0.1:{policy.port}, not {host or 'an unnamed host'}")
        return Decision(True, CONTROL)
    if (port or 80) != policy.port:
        return _refuse(f"this studio answers on port {policy.port}")
    query_token = _query_token(path)
    role = policy.role_of_token(query_token)
    if websocket:
        # Only the URL's token opens a websocket: a cookie reaches every port of this host.
        return Decision(True, role) if role is not None else _refuse(NEEDS_TOKEN)
    if role is not None:
        return Decision(True, role, headers=(("Set-Cookie", policy.page_cookie()),))
    if query_token is None and policy.is_page_key(_cookie_value(headers.get("Cookie"), policy.cookie_name)):
        return Decision(True, None)
    return _refuse(NEEDS_TOKEN)


NEEDS_TOKEN = "this studio is served on the network and needs its token: open the link that `studio run` printed"


def _refuse(reason: str) -> Decision:
    return Decision(False, None, 403, reason)


def _bracket(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


_HOST = re.compile(r"(?:\[(?P<v6>[0-9A-Fa-f:.]+)\]|(?P<name>[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?))"
                   r"(?::(?P<port>[0-9]{1,5}))?")
"""A `Host` header: a bracketed IPv6 address or a name (letters, digits, dots, hyphens), then an optional
port. Nothing else: no userinfo (`evil@127.0.0.1`), no path, no spaces."""


def parse_host(host: str) -> tuple[str, int | None] | None:
    """`Host` header -> (lower-case name, port or None); None when it is not strictly a host and port."""
    m = _HOST.fullmatch(host)
    if m is None:
        return None
    port = int(m["port"]) if m["port"] is not None else None
    if port is not None and not 0 < port <= 65535:
        return None
    return ((m["v6"] or m["name"]).lower(), port)


def _same_origin(origin: str, host: tuple[str, int | None]) -> bool:
    """True when `origin` is `http://HOST` exactly as the browser reached us (ports compared as numbers)."""
    if not origin.startswith("http://"):
        return False
    netloc = origin[len("http://"):]
    parsed = parse_host(netloc[:-1] if netloc.endswith("/") else netloc)
    if parsed is None:
        return False
    return parsed[0] == host[0] and (parsed[1] or 80) == (host[1] or 80)


def _query_token(path: str) -> str | None:
    values = parse_qs(path.partition("#")[0].partition("?")[2]).get("token")
    return values[0] if values else None


def _cookie_value(header: str | None, name: str) -> str | None:
    if not header:
        return None
    jar = SimpleCookie()
    try:
        jar.load(header)
    except CookieError:
        return None
    morsel = jar.get(name)
    return morsel.value if morsel is not None else None
