"""Who may open the studio's page and websocket: its own page only, and on a LAN only with a token.

A browser tab on any site can open `ws://127.0.0.1:8080` and press the studio's buttons unless the
server checks who is asking. Three rules, decided here from the request alone (no I/O):

- **Same origin.** A browser always sends `Origin` on a websocket handshake. It must be the studio's
  own origin, `http://` + the `Host` the browser used. A client with no `Origin` is not a browser.
- **Known host on loopback.** Served on 127.0.0.1, the `Host` must be a loopback name with our port.
  This refuses DNS rebinding (`evil.example` re-pointed at 127.0.0.1 sends `Host: evil.example`).
- **A token on a LAN.** Served wider than loopback, every request needs the per-launch token, as Jupyter
  does: `/?token=T` once (answered with a cookie and a redirect to the clean URL), then the cookie.
  A second token gives a read-only viewer. A non-browser client may send `?token=T` itself.

`decide()` returns a `Decision`; `web.gate` applies it to viser's server.
"""

from __future__ import annotations

import hmac
import secrets
from dataclasses import dataclass
from http.cookies import CookieError, SimpleCookie
from typing import Mapping
from urllib.parse import parse_qs, parse_qsl, urlencode, urlsplit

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

    @staticmethod
    def for_host(host: str, port: int) -> "AccessPolicy":
        """Loopback for a loopback `host`; otherwise a LAN policy with fresh tokens (32 random bytes each)."""
        if host in LOOPBACK_HOSTS:
            return AccessPolicy(port=port, lan=False)
        return AccessPolicy(port=port, lan=True, control_token=secrets.token_urlsafe(32),
                            viewer_token=secrets.token_urlsafe(32))

    @property
    def cookie_name(self) -> str:
        # Cookies ignore the port: two studios on one machine must not read each other's token.
        return f"studio_token_{self.port}"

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
    """HTTP status when answered here (403 refused, 303 redirect); 200 means: let viser serve it."""
    reason: str = ""
    """Why it was refused, in plain words (sent as the response body and the websocket close reason)."""
    headers: tuple[tuple[str, str], ...] = ()
    """Extra response headers (the token cookie and the redirect)."""


def decide(policy: AccessPolicy, path: str, headers: Mapping[str, str], websocket: bool) -> Decision:
    """Allows, refuses or redirects one HTTP request or websocket handshake.

    `headers` is looked up case-insensitively by the caller's mapping (websockets' `Headers` is).
    """
    host = headers.get("Host") or ""
    origin = headers.get("Origin")
    hostname, port = _split_host(host)
    if origin is not None and not _same_origin(origin, host):
        return _refuse(f"this studio only answers its own page, not {origin}")
    if not policy.lan:
        if hostname not in LOOPBACK_HOSTS or port != policy.port:
            return _refuse(f"this studio answers on 127.0.0.1:{policy.port}, not {host or 'an unnamed host'}")
        return Decision(True, CONTROL)
    query_token = _query_token(path)
    role = policy.role_of_token(query_token)
    if role is not None and not websocket:
        # Trade the token in the URL for a cookie, so it leaves the address bar and the history.
        cookie = (f"{policy.cookie_name}={query_token}; Path=/; HttpOnly; SameSite=Strict")
        return Decision(False, role, 303, "", (("Set-Cookie", cookie), ("Location", _without_token(path))))
    if role is None:
        role = policy.role_of_token(_cookie_token(headers.get("Cookie"), policy.cookie_name))
    if role is None:
        return _refuse("this studio is served on the network and needs its token: "
                       "open the link that `studio run` printed")
    return Decision(True, role)


def _refuse(reason: str) -> Decision:
    return Decision(False, None, 403, reason)


def _bracket(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def _split_host(host: str) -> tuple[str, int | None]:
    """`Host` header → (name, port); IPv6 brackets removed, port None when absent or not a number."""
    try:
        parts = urlsplit(f"//{host}")
        return (parts.hostname or "", parts.port)
    except ValueError:
        return ("", None)


def _same_origin(origin: str, host: str) -> bool:
    """True when `origin` is `http://HOST` exactly as the browser reached us (ports compared as numbers)."""
    try:
        o = urlsplit(origin)
        o_port = o.port or 80
    except ValueError:
        return False
    name, port = _split_host(host)
    if o.scheme != "http" or not name or o.path not in ("", "/") or o.query or o.username is not None:
        return False
    return (o.hostname or "") == name and o_port == (port or 80)


def _query_token(path: str) -> str | None:
    values = parse_qs(urlsplit(path).query).get("token")
    return values[0] if values else None


def _without_token(path: str) -> str:
    parts = urlsplit(path)
    query = urlencode([(k, v) for k, v in parse_qsl(parts.query, keep_blank_values=True) if k != "token"])
    return (parts.path or "/") + (f"?{query}" if query else "")


def _cookie_token(header: str | None, name: str) -> str | None:
    if not header:
        return None
    jar = SimpleCookie()
    try:
        jar.load(header)
    except CookieError:
        return None
    morsel = jar.get(name)
    return morsel.value if morsel is not None else None
