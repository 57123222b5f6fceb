"""What the studio's HTTP responses carry: headers that forbid framing, and on a LAN the page's token script.

**Framing.** Any site could load the studio in an invisible frame and have the user's clicks land on it
(clickjacking). Every response, the viewer link's included, says that only the studio's own origin may
frame it (`frame-ancestors 'self'`; `X-Frame-Options: DENY` for browsers without CSP).

**The token on a LAN.** The token must reach the websocket without ever sitting in a cookie (cookies go
to every port of a host). The script below runs before viser's client: it moves `?token=T` from the
address bar into the tab's `sessionStorage` (readable by this origin only, port included), leaves the
bare path `/` in the address bar, and adds the token to the websocket URL. viser 1.1.1 (pinned) opens
its websocket in a worker and tells it where with a `set_server` message; the script rewrites that one
message, and only when it points at this same origin.
"""

from __future__ import annotations

import gzip

FRAME_HEADERS = (
    ("Content-Security-Policy", "frame-ancestors 'self'"),
    ("X-Frame-Options", "DENY"),
    # the page URL may carry the token for a moment: never pass it on to another site
    ("Referrer-Policy", "no-referrer"),
    ("X-Content-Type-Options", "nosniff"),
)
"""Headers on every HTTP response of the studio."""

TOKEN_STORAGE_KEY = "studio_token"
"""The `sessionStorage` key of the tab's token (storage is per origin, so per studio port)."""

TOKEN_SCRIPT = """<script>(() => {
  const key = "%s";
  const given = new URLSearchParams(location.search).get("token");
  if (given !== null) {
    sessionStorage.setItem(key, given);
    history.replaceState(null, "", "/");
  }
  const token = sessionStorage.getItem(key);
  if (token === null) return;
  const post = Worker.prototype.postMessage;
  Worker.prototype.postMessage = function (message, ...rest) {
    if (message && message.type === "set_server" && typeof message.server === "string") {
      const url = new URL(message.server, location.href);
      if (url.host === location.host) {
        url.searchParams.set("token", token);
        message = Object.assign({}, message, {server: url.href});
      }
    }
    return post.call(this, message, ...rest);
  };
})();</script>""" % TOKEN_STORAGE_KEY
"""Runs first in the page's <head>; it echoes nothing from the request (the token is read by the page)."""


def with_token_script(html: bytes) -> bytes:
    """viser's index page with TOKEN_SCRIPT as the first element of its <head>."""
    marker = html.lower().find(b"<head>")
    at = marker + len(b"<head>") if marker >= 0 else 0
    return html[:at] + TOKEN_SCRIPT.encode() + html[at:]


def with_token_script_encoded(body: bytes, content_encoding: str) -> bytes:
    """`with_token_script` for a body sent with `content_encoding` (viser gzips when the browser accepts it)."""
    if content_encoding == "gzip":
        return gzip.compress(with_token_script(gzip.decompress(body)))
    return with_token_script(body)
