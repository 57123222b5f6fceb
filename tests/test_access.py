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


def test_lan_page_trades_the_token_for_a_cookie_and_a_clean_url():
    d = decide(LAN, f"/?token={LAN.control_token}&x=1", {"Host": "192.168.1.5:8080"}, websocket=False)
    assert d.status == 303 and not d.allowed
    headers = dict(d.headers)
    assert headers["Location"] == "/?x=1"
    cookie = headers["Set-Cookie"]
    assert cookie.startswith(f"studio_token_8080={LAN.control_token};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie


def test_lan_needs_the_token_for_the_page_and_the_websocket():
    page = decide(LAN, "/", {"Host": "192.168.1.5:8080"}, websocket=False)
    assert page.status == 403 and "token" in page.reason
    assert not _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080").allowed
    wrong = _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080", cookie="studio_token_8080=guess")
    assert not wrong.allowed
    ok = _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080", cookie=f"a=b; studio_token_8080={LAN.control_token}")
    assert ok.allowed and ok.role == CONTROL
    viewer = _ws(LAN, "192.168.1.5:8080", "http://192.168.1.5:8080", cookie=f"studio_token_8080={LAN.viewer_token}")
    assert viewer.allowed and viewer.role == VIEWER
    # A non-browser client may present the token in the websocket URL itself.
    assert _ws(LAN, "192.168.1.5:8080", path=f"/?token={LAN.viewer_token}").role == VIEWER


def test_a_token_does_not_excuse_a_foreign_origin():
    d = _ws(LAN, "192.168.1.5:8080", "http://evil.example", cookie=f"studio_token_8080={LAN.control_token}")
    assert not d.allowed


def test_another_studios_cookie_on_the_same_machine_is_not_ours():
    other = AccessPolicy.for_host("0.0.0.0", 9090)
    d = _ws(LAN, "192.168.1.5:8080", cookie=f"studio_token_9090={other.control_token}")
    assert not d.allowed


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
