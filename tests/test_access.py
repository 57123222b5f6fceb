"""The access policy on its own: same origin, loopback host names, and the LAN tokens (web.access.decide)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from web.access import CONTROL, VIEWER, AccessPolicy, decide

LOCAL = AccessPolicy.for_host("127.0.0.1", 8080)
LAN = AccessPolicy.for_host("0.0.0.0", 8080)


def _ws(policy, host, origin=None, path="/", cookie=None):
    headers = {"Host": host}
    if origin is not None:
        headers["Origin"] = origin
    if cookie is not None:
        headers["Cookie"] = cookie
    return decide(policy, path, headers, websocket=True)


def test_loopback_serves_its_own_page_and_non_browser_clients():
    assert _ws(LOCAL, "127.0.0.1:8080", "http://127.0.0.1:8080").role == CONTROL
    assert _ws(LOCAL, "localhost:8080", "http://localhost:8080").allowed
    assert _ws(LOCAL, "[::1]:8080", "http://[::1]:8080").allowed
    assert _ws(LOCAL, "127.0.0.1:8080").allowed  # no Origin: not a browser


def test_a_foreign_origin_is_refused_with_a_reason():
    d = _ws(LOCAL, "127.0.0.1:8080", "http://evil.example")
    assert not d.allowed and d.status == 403 and "evil.example" in d.reason
    # Same host, other port, other scheme, or a path in the origin: all foreign.
    for origin in ("http://127.0.0.1:8081", "https://127.0.0.1:8080", "null", "http://127.0.0.1:8080/x",
                   "http://user@127.0.0.1:8080", "file://", ""):
        assert not _ws(LOCAL, "127.0.0.1:8080", origin).allowed, origin


def test_dns_rebinding_is_refused_on_loopback():
    # evil.example re-pointed at 127.0.0.1: the browser sends its own name as Host, with a matching Origin.
    d = _ws(LOCAL, "evil.example:8080", "http://evil.example:8080")
    assert not d.allowed and "127.0.0.1:8080" in d.reason
    assert not decide(LOCAL, "/", {"Host": "evil.example:8080"}, websocket=False).allowed
    assert not _ws(LOCAL, "127.0.0.1:9999").allowed  # the port is part of the name


def test_lan_page_gets_a_page_key_cookie_never_the_token_and_no_redirect():
    d = decide(LAN, f"/?token={LAN.control_token}&x=1", {"Host": "192.168.1.5:8080"}, websocket=False)
    assert d.allowed and d.status == 200  # served here: the page's script moves the token (web.page)
    headers = dict(d.headers)
    assert "Location" not in headers, "no redirect echoes the request path"
    cookie = headers["Set-Cookie"]
    assert cookie.startswith(f"studio_page_8080={LAN.page_key};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert LAN.control_token not in cookie and LAN.viewer_token not in cookie, "no token in a cookie"
    viewer = decide(LAN, f"/?token={LAN.viewer_token}", {"Host": "192.168.1.5:8080"}, websocket=False)
    assert viewer.allowed and LAN.viewer_token not in dict(viewer.headers)["Set-Cookie"]
    # a raw client's path is never echoed anywhere
    raw = decide(LAN, f"/\\evil.example/?token={LAN.control_token}", {"Host": "192.168.1.5:8080"}, websocket=False)
    assert all("evil" not in value for _, value in raw.headers)


def test_lan_needs_the_token_for_the_page_and_the_websocket():
    page = decide(LAN, "/", {"Host": "192.168.1.5:8080"}, websocket=False)
    assert page.status == 403 and "token" in page.reason
    assert not _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080").allowed
    wrong = _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080", path="/?token=guess")
    assert not wrong.allowed
    ok = _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080", path=f"/?token={LAN.control_token}")
    assert ok.allowed and ok.role == CONTROL
    viewer = _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080", path=f"/?token={LAN.viewer_token}")
    assert viewer.allowed and viewer.role == VIEWER
    # A non-browser client presents the token in the websocket URL too.
    assert _ws(LAN, "192.168.1.5:8080", path=f"/?token={LAN.viewer_token}").role == VIEWER
    # The page key reloads the page and nothing else; a wrong token is refused even with it.
    key = f"a=b; studio_page_8080={LAN.page_key}"
    assert decide(LAN, "/", {"Host": "192.168.1.5:8080", "Cookie": key}, websocket=False).allowed
    assert not decide(LAN, "/?token=guess", {"Host": "192.168.1.5:8080", "Cookie": key}, websocket=False).allowed


def test_a_cookie_opens_no_websocket_whatever_it_holds():
    """Browsers send a host's cookies to every port: a cookie another service received must open nothing."""
    for cookie in (f"studio_token_8080={LAN.control_token}", f"studio_page_8080={LAN.page_key}",
                   f"studio_page_8080={LAN.control_token}"):
        d = _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080", cookie=cookie)
        assert not d.allowed and d.status == 403, cookie


def test_a_token_does_not_excuse_a_foreign_origin():
    d = _ws(LAN, "192.168.1.5:8080", "http://evil.example", path=f"/?token={LAN.control_token}")
    assert not d.allowed


def test_another_studios_page_key_on_the_same_machine_is_not_ours():
    other = AccessPolicy.for_host("0.0.0.0", 9090)
    assert not decide(LAN, "/", {"Host": "192.168.1.5:8080", "Cookie": f"studio_page_9090={other.page_key}"},
                      websocket=False).allowed
    assert not decide(LAN, "/", {"Host": "192.168.1.5:8080", "Cookie": f"studio_page_8080={other.page_key}"},
                      websocket=False).allowed


def test_host_is_parsed_strictly_no_userinfo_no_path():
    for host in ("evil@127.0.0.1:8080", "evil.example@127.0.0.1:8080", "127.0.0.1:8080@evil.example",
                 "127.0.0.1:8080/x", "127.0.0.1:8080?x", "127.0.0.1:8080#x", " 127.0.0.1:8080", "127.0.0.1:8080 ",
                 "127.0.0.1:80:8080", "127.0.0.1:", "127.0.0.1:99999", "[::1", "::1:8080", "127.0.0.1\\@x:8080",
                 "127.0.0.1:８０８０", ""):
        for websocket in (True, False):
            assert not decide(LOCAL, "/", {"Host": host}, websocket).allowed, (host, websocket)
            assert not decide(LAN, f"/?token={LAN.control_token}", {"Host": host}, websocket).allowed, (host, websocket)
    assert decide(LOCAL, "/", {"Host": "LOCALHOST:8080"}, True).allowed  # names are case-insensitive
    assert decide(LOCAL, "/", {"Host": "[::1]:8080"}, False).allowed
    assert not _ws(LAN, "192.168.1.5:9999", path=f"/?token={LAN.control_token}").allowed, "another port's name"
    # the origin is parsed the same way
    assert not _ws(LOCAL, "127.0.0.1:8080", "http://evil@127.0.0.1:8080").allowed


def test_tokens_are_fresh_per_launch_and_long():
    a, b = AccessPolicy.for_host("0.0.0.0", 8080), AccessPolicy.for_host("0.0.0.0", 8080)
    assert a.control_token != b.control_token and a.viewer_token != a.control_token
    assert len(a.control_token) >= 40  # 32 random bytes, URL-safe base64
    assert a.url("192.168.1.5").endswith(f"?token={a.control_token}")
    assert a.url("192.168.1.5", VIEWER).endswith(f"?token={a.viewer_token}")
    assert LOCAL.url("127.0.0.1") == "http://127.0.0.1:8080/"
    assert AccessPolicy.for_host("::", 8080).url("fe80::1").startswith("http://[fe80::1]:8080/")


HEADER_TEXT = st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=0x2FF), max_size=60)


@settings(max_examples=400, deadline=None)
@given(host=HEADER_TEXT, origin=st.one_of(st.none(), HEADER_TEXT), path=HEADER_TEXT,
       cookie=st.one_of(st.none(), HEADER_TEXT), websocket=st.booleans(), lan=st.booleans())
def test_fuzzed_requests_never_raise_and_never_let_a_foreign_origin_in(host, origin, path, cookie, websocket, lan):
    policy = LAN if lan else LOCAL
    headers = {"Host": host, **({"Origin": origin} if origin is not None else {}),
               **({"Cookie": cookie} if cookie is not None else {})}
    d = decide(policy, path, headers, websocket)
    if d.allowed and origin is not None:
        assert origin.rstrip("/").lower().startswith("http://")
    if d.allowed and not lan:
        assert host.split(":")[0].strip("[]") in ("127.0.0.1", "localhost", "::1") or host.startswith("[::1]")
    if d.allowed and lan:
        assert LAN.control_token in (cookie or "") + path or LAN.viewer_token in (cookie or "") + path
    if d.allowed and lan and websocket:
        assert LAN.control_token in path or LAN.viewer_token in path, "a websocket opens by its URL's token only"
    if d.allowed:
        assert "@" not in host and "/" not in host
