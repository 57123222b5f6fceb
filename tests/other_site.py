"""Another web site on this machine, for browser tests: it serves one page and records each request's Cookie header."""

from __future__ import annotations

import http.server
import threading

from tests.conftest import free_port


def other_site(html: str, port: int | None = None) -> tuple[http.server.ThreadingHTTPServer, list[str]]:
    """Serves `html` at every path on 127.0.0.1:`port` (a free one by default); returns the server (call
    `shutdown()`) and the list the Cookie header of every request is appended to ("" for none)."""
    cookies: list[str] = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            cookies.append(self.headers.get("Cookie") or "")
            body = html.encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", port or free_port()), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, cookies
