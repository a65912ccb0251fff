"""Security of the served lab: dependency audit, the /components route, headers, logins, logs.

The audit reads ``requirements.lock`` and ``pyproject.toml`` against ``tests/data/advisories.toml``
(pip-audit needs a vulnerability database CI cannot reach).  Servers run as subprocesses on
127.0.0.1 against the fixture app (tests/fixtures/serve_app.py).
"""

import importlib.metadata
import json
import re
import tomllib
from pathlib import Path

import pytest
from fixtures import serving
from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]
ADVISORIES = tomllib.loads((ROOT / "tests" / "data" / "advisories.toml").read_text())["advisory"]


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _lock() -> dict:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, ver = line.partition("==")
            pins[_norm(name)] = Version(ver.strip())
    return pins


def _direct() -> dict:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    return {_norm(r.name): r for r in map(Requirement, deps)}


# ---- dependency audit ------------------------------------------------------------------------
@pytest.mark.parametrize("adv", ADVISORIES, ids=lambda a: f"{a['package']}>={a['fixed_in']}")
def test_pinned_and_installed_versions_include_the_security_fixes(adv):
    name, fixed = _norm(adv["package"]), Version(adv["fixed_in"])
    lock = _lock()
    assert name in lock, f"{name} is not in requirements.lock: drop the stale advisory or pin it"
    assert lock[name] >= fixed, f"requirements.lock pins {name}=={lock[name]}, before the fix in {fixed}: {adv['what']}"
    installed = Version(importlib.metadata.version(name))
    assert installed >= fixed, f"the test environment has {name} {installed}, before {fixed}: {adv['what']}"
    if adv.get("bound"):
        req = _direct().get(name)
        assert req is not None, f"{name} is marked bound but is not a direct dependency in pyproject.toml"
        lows = [Version(s.version) for s in req.specifier if s.operator in (">=", "==", "~=")]
        assert lows and max(lows) >= fixed, f"pyproject.toml allows {req}, which admits {name} before {fixed}"


# ---- one plain server: headers, /components, hostile websocket messages ------------------------
HEADERS = {"content-security-policy": "frame-ancestors 'self'", "x-content-type-options": "nosniff",
           "referrer-policy": "same-origin", "x-frame-options": "SAMEORIGIN"}


def _hdrs(pairs) -> dict:
    return {k.lower(): v for k, v in pairs}


def _assert_safe_headers(pairs, where):
    h = _hdrs(pairs)
    for k, v in HEADERS.items():
        assert h.get(k) == v, f"{where}: {k} is {h.get(k)!r}"
    assert "server" not in h or not re.search(r"\d|tornado", h["server"], re.I), f"{where}: Server {h['server']!r}"


def _canary(tmp_path) -> tuple[Path, Path]:
    """A module that leaves a file behind when something imports it."""
    marker = tmp_path / "imported"
    mod = tmp_path / "canarymods"
    mod.mkdir()
    (mod / "pendabsorb_canary.py").write_text(f"open({str(marker)!r}, 'w').write('imported')\nclass X:\n"
                                              "    __css__ = ['/etc/passwd']\n")
    return mod, marker


COMPONENT_PROBES = [
    "/components/pendabsorb_canary/X/__css__/a.css",  # a module nobody imported: must stay unimported
    "/components/sympy/X/__css__/a.css",
    "/components/scipy.signal/X/__css__/a.css",
    "/components/this",
    "/components/..%2f..%2fetc%2fpasswd",
    "/components/../../etc/passwd",
    "/components/os/path/__css__/a.css",
    "/components/panel/Column/__css__/..%2f..%2f..%2fetc%2fpasswd",
    "/components/panel/Column/_stylesheets/../../../../etc/passwd",
    "/components/" + "a/" * 2000,
]

HTTP_PROBES = ["/", "/liveness", "/readiness", "/full", "/nothing-here", "/static/../../etc/passwd",
               "/ws", "/favicon.ico", "/autoload.js"]


def test_headers_and_the_components_route_refuse_cleanly(tmp_path):
    mods, marker = _canary(tmp_path)
    import os

    env = {"PYTHONPATH": os.pathsep.join([str(mods)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
                                                        if p])}
    with serving.Server(env=env) as s:
        handled = 0
        for path in HTTP_PROBES + COMPONENT_PROBES:
            st, hdrs, body = serving.request("GET", s.url.rstrip("/") + path)
            _assert_safe_headers(hdrs, path)
            assert (st < 500 or (path == "/full" and st == 503)) and "Traceback" not in body, (path, st, body[:300])
            if path.startswith("/components/"):
                assert st in (400, 403, 404), (path, st)
            handled += 1
        assert handled == len(HTTP_PROBES) + len(COMPONENT_PROBES)
        assert not marker.exists(), "a GET of /components imported the module named in its URL"
        out = s.output()
        assert "Traceback" not in out and "Beautiful is better than ugly" not in out, out[-3000:]
        assert serving.get(s.url + "readiness")[0] == 200


def _patch(sid, attr, new, kind="ModelChanged"):
    return {"events": [{"kind": kind, "model": {"id": sid}, "attr": attr, "new": new}]}


# (what, message type, content) a browser never sends; each must be refused in one short log line
WS_CASES = [
    ("1 MiB string as a slider value", "PATCH-DOC", lambda sid: _patch(sid, "value", "x" * (1 << 20))),
    ("list as a slider value", "PATCH-DOC", lambda sid: _patch(sid, "value", [1, 2, 3])),
    ("dict as a slider value", "PATCH-DOC", lambda sid: _patch(sid, "value", {"a": 1})),
    ("string for the slider's end", "PATCH-DOC", lambda sid: _patch(sid, "end", "far")),
    ("unknown attribute", "PATCH-DOC", lambda sid: _patch(sid, "__class__", 1)),
    ("unknown model id", "PATCH-DOC", lambda sid: _patch("p999999999", "value", 1.0)),
    ("unknown event kind", "PATCH-DOC", lambda sid: _patch(sid, "value", 1.0, kind="Explode")),
    ("events not a list", "PATCH-DOC", lambda sid: {"events": "x" * 100_000}),
    ("deeply nested value", "PATCH-DOC", lambda sid: _patch(sid, "value", json_nest(200))),
]

# frames that are not a Bokeh message at all: the connection is closed, with one log line
WS_MALFORMED = [
    ("integer of 5000 digits", lambda sid: ['{"msgid":"1","msgtype":"PATCH-DOC"}', "{}",
                                            json.dumps(_patch(sid, "value", 1)).replace("1}", "9" * 5000 + "}")]),
    ("header not JSON", lambda sid: ["not json", "{}", "{}"]),
    ("content not JSON", lambda sid: ['{"msgid":"1","msgtype":"PATCH-DOC"}', "{}", "{" * 10_000]),
    ("unknown message type", lambda sid: ['{"msgid":"1","msgtype":"' + "Z" * 5000 + '"}', "{}", "{}"]),
    ("binary frame first", lambda sid: [b"\x00\xff" * 1000]),
    ("header without msgtype", lambda sid: ['{"msgid":"1"}', "{}", "{}"]),
    ("buffers announced, none sent", lambda sid: ['{"msgid":"1","msgtype":"PATCH-DOC","num_buffers":3}', "{}",
                                                  "{}", "next"]),
]


def json_nest(n):
    v = 1
    for _ in range(n):
        v = [v]
    return v


def test_hostile_websocket_messages_are_logged_once_briefly_and_an_abusive_connection_is_closed():
    with serving.Server() as s:
        page = serving.get(s.url)[2]
        raw = serving.RawSocket(s.url, serving.session_token(page))
        sid = raw.model_id("Slider")
        before = len(s.output())
        handled = 0
        for what, mtype, content in WS_CASES:
            raw.send(mtype, content(sid), msgid=what)
            reply = raw.read()
            assert reply is not None, f"{what}: the connection closed on the first bad message"
            assert reply[0]["msgtype"] in ("ERROR", "OK"), (what, reply[0])
            handled += 1
        # the same session still works for the page's own messages
        raw.send("PATCH-DOC", _patch(sid, "value", 2.5), msgid="fine")
        assert raw.read()[0]["msgtype"] == "OK"
        for what, frames in WS_MALFORMED:
            page = serving.get(s.url)[2]
            bad = serving.RawSocket(s.url, serving.session_token(page))
            bid = bad.model_id("Slider")
            bad.send_frames(frames(bid))
            assert bad.read() is None, f"{what}: the server answered instead of closing the connection"
            bad.close()
            handled += 1
        log = s.output()[before:]
        assert "Traceback" not in log, log[:3000]
        assert len(log) < 60_000, f"{len(log)} characters of log for {len(WS_CASES) + len(WS_MALFORMED)} messages"
        assert sum("x" * 100 in line for line in log.splitlines()) == 1  # the 1 MiB value: one line, cut short
        assert max(len(line) for line in log.splitlines()) < 600
        # an abusive connection: more rejected messages than the limit in a short time closes it
        from tornado.websocket import WebSocketClosedError

        for k in range(200):
            try:
                raw.send("PATCH-DOC", _patch(sid, "value", "x" * 1000), msgid=f"abuse{k}")
            except WebSocketClosedError:
                break
            if raw.read() is None:
                break
        else:
            pytest.fail("200 rejected messages in a row did not close the connection")
        assert k < 50
        raw.close()
        # refused websockets: a forged token, garbage, an unsigned token of a made-up session
        from bokeh.util.token import generate_jwt_token, generate_session_id

        forged = generate_jwt_token(generate_session_id(secret_key=None, signed=False), secret_key=None, signed=False)
        for token in (forged, "not-a-token", "eyJhIjoxfQ.eyJiIjoyfQ.c2ln", "x" * 5000):
            try:
                sock = serving.RawSocket(s.url, token, timeout=10)
            except Exception:  # noqa: BLE001 - refused at the handshake, however tornado reports it
                sock = None
            assert sock is None or sock.ack is None, f"token {token[:20]!r} opened a session"
            handled += 1
        log = s.output()[before:]
        assert "Traceback" not in log, log[-3000:]
        assert serving.get(s.url + "liveness")[0] == 200
        assert handled == len(WS_CASES) + len(WS_MALFORMED) + 4


# ---- basic auth: starts without a cookie secret, XSRF on the form, cookies, slowed failures --------
def _form(url, fields: dict, cookies: dict, headers: dict | None = None):
    from urllib.parse import urlencode

    h = {"Content-Type": "application/x-www-form-urlencoded",
         "Cookie": "; ".join(f"{k}={v}" for k, v in cookies.items())}
    h.update(headers or {})
    return serving.request("POST", url, body=urlencode(fields).encode(), headers=h)


def _cookie_value(set_cookie: str) -> str:
    return set_cookie.split(";", 1)[0].split("=", 1)[1]


def test_basic_auth_without_a_cookie_secret_works_and_guards_logins():
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("PANEL_")}
    env["PANEL_BASIC_AUTH"] = "letmein"
    with serving.Server("--use-xheaders", env=env) as s:
        out = s.output()
        assert out.count("without PANEL_COOKIE_SECRET") == 1 and "Traceback" not in out
        base = s.url.rstrip("/")
        st, hdrs, _ = serving.request("GET", base + "/")
        assert st == 302 and "/login" in _hdrs(hdrs)["location"]  # before: 500, no cookie_secret
        st, hdrs, _ = serving.request("GET", base + "/components/panel/Column/__css__/a.css")
        assert st in (302, 403) and (st == 403 or "/login" in _hdrs(hdrs)["location"])  # /components behind login
        assert serving.request("GET", base + "/liveness")[0] == 200  # health checks need no login
        st, hdrs, page = serving.request("GET", base + "/login")
        _assert_safe_headers(hdrs, "/login")
        m = re.search(r'name="_xsrf" value="([^"]+)"', page)
        assert st == 200 and m, page[:500]
        xsrf_cookie = serving.cookies_of(hdrs)["_xsrf"]
        assert "samesite=lax" in xsrf_cookie.lower()
        cookies = {"_xsrf": _cookie_value(xsrf_cookie)}
        # no token: refused
        st, _, _ = _form(base + "/login", {"username": "a", "password": "letmein"}, {})
        assert st == 403
        # five wrong passwords from one address are answered; then that address waits
        attacker = {"X-Forwarded-For": "10.0.0.1"}
        for _ in range(5):
            st, hdrs, _ = _form(base + "/login", {"username": "a", "password": "wrong", "_xsrf": m.group(1)}, cookies,
                                attacker)
            assert st == 302 and "error=" in _hdrs(hdrs)["location"]
        st, hdrs, body = _form(base + "/login", {"username": "a", "password": "letmein", "_xsrf": m.group(1)}, cookies,
                               attacker)
        assert st == 429 and int(_hdrs(hdrs)["retry-after"]) >= 1 and "try again" in body
        # another address (over TLS at the proxy) logs in; its cookies are Secure, HttpOnly, SameSite
        st, hdrs, _ = _form(base + "/login", {"username": "teacher", "password": "letmein", "_xsrf": m.group(1)},
                            cookies, {"X-Forwarded-For": "10.0.0.2", "X-Forwarded-Proto": "https"})
        assert st == 302, hdrs
        user = serving.cookies_of(hdrs)["user"].lower()
        assert "secure" in user and "httponly" in user and "samesite=lax" in user
        st, _, page = serving.request("GET", base + "/", headers={
            "Cookie": f"user={_cookie_value(serving.cookies_of(hdrs)['user'])}"})
        assert st == 200 and serving.session_token(page)
        assert "Traceback" not in s.output()


# ---- in a browser: the page works with XSRF cookies and security headers; other sites cannot frame it ---
BROWSER_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _static_site(directory):
    import http.server
    import threading

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), lambda *a, **k: http.server.SimpleHTTPRequestHandler(
        *a, directory=str(directory), **k))
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    return httpd, f"http://127.0.0.1:{httpd.server_address[1]}"


@pytest.mark.ui
def test_page_works_in_a_browser_and_only_allowed_sites_frame_it(tmp_path):
    """XSRF cookies and the headers on: the page loads, a slider move goes to the server and its
    plot update comes back, no console error, a clean log; a site named by --frame-ancestors shows
    the lab in a frame, any other site gets an empty frame."""
    pw = pytest.importorskip("playwright.sync_api")
    site = tmp_path / "site"
    site.mkdir()
    allowed, allowed_url = _static_site(site)
    other, other_url = _static_site(site)
    y0 = "() => Array.from(Bokeh.documents[0].all_models).filter(m => m.type === 'ColumnDataSource')[0].data.y[100]"
    try:
        with serving.Server("--frame-ancestors", allowed_url) as s, pw.sync_playwright() as p:
            (site / "frame.html").write_text(f'<iframe src="{s.url}" width="800" height="600"></iframe>')
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=BROWSER_ARGS)
            try:
                page = browser.new_page()
                problems = []
                page.on("pageerror", lambda e: problems.append(str(e)))
                page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
                resp = page.goto(s.url, timeout=120_000)
                assert resp.headers["content-security-policy"] == f"frame-ancestors 'self' {allowed_url}"
                page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                                       "Bokeh.documents[0].roots().length > 0", timeout=120_000)
                before = page.evaluate(y0)
                page.evaluate("() => { for (const m of Bokeh.documents[0].all_models) "
                              "if (m.type === 'Slider') m.value = 2.5; }")
                page.wait_for_function(f"() => ({y0})() !== {before!r}", timeout=30_000)
                assert not problems, problems

                def framed(site_url):
                    pg = browser.new_page()
                    try:
                        pg.goto(site_url + "/frame.html", timeout=60_000)  # "load" waits for the frame too
                        frame = [f for f in pg.frames if f != pg.main_frame][0]
                        if not frame.url.startswith(s.url.rstrip("/")):  # refused: an error page instead
                            return False
                        frame.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=60_000)
                        return True
                    finally:
                        pg.close()

                assert framed(allowed_url), "the site named by --frame-ancestors cannot frame the lab"
                assert not framed(other_url), "any site can frame the lab"
            finally:
                browser.close()
            assert "Traceback" not in s.output() and "ERROR" not in s.output(), s.output()[-3000:]
    finally:
        allowed.shutdown()
        other.shutdown()


# ---- pieces, without a server ----------------------------------------------------------------------
def test_login_throttle_locks_an_address_out_exponentially_and_forgets_on_success():
    from pendabsorb.serving.web import LoginThrottle

    t = [0.0]
    th = LoginThrottle(free=5, max_s=300.0, clock=lambda: t[0])
    for _ in range(4):
        th.record("a", False)
    assert th.wait("a") == 0.0  # four failures: not slowed yet
    th.record("a", False)
    waits = [th.wait("a")]
    for _ in range(3):
        th.record("a", False)
        waits.append(th.wait("a"))
    assert waits == [1.0, 2.0, 4.0, 8.0] and th.wait("b") == 0.0  # per address
    for _ in range(20):
        th.record("a", False)
    assert th.wait("a") == 300.0  # capped
    t[0] = 301.0
    assert th.wait("a") == 0.0
    th.record("a", True)
    th.record("a", False)
    assert th.wait("a") == 0.0  # a success starts the count afresh


def test_framers_replace_x_frame_options_and_must_be_origins():
    from pendabsorb.errors import ParameterError
    from pendabsorb.serving import ServeOptions
    from pendabsorb.serving.web import security_headers

    h = security_headers(ServeOptions())
    assert h["Content-Security-Policy"] == "frame-ancestors 'self'" and h["X-Frame-Options"] == "SAMEORIGIN"
    h = security_headers(ServeOptions(frame_ancestors=("https://lms.example.org",)))
    assert h["Content-Security-Policy"] == "frame-ancestors 'self' https://lms.example.org"
    assert "X-Frame-Options" not in h  # it cannot name another site; the CSP says it
    for bad in ("lms.example.org", "https://lms.example.org/path", "javascript:alert(1)", "'none'; script-src *"):
        with pytest.raises(ParameterError, match="--frame-ancestors"):
            ServeOptions(frame_ancestors=(bad,))
