"""The server's web hardening: security headers, ``/components``, ``/readiness`` and logins.

docs/class-server.md ("Security note"; "Behind a TLS reverse proxy, with logins") says what each
piece guards against.
"""

from __future__ import annotations

import secrets
import sys

from ..errors import ParameterError
from .logs import log, short
from .options import ServeOptions

SERVER_HEADER = "pendabsorb"
COMPONENT_MODULES = ("panel", "bokeh", "panel_material_ui", "pendabsorb")  # what the page loads from /components


def security_headers(opts: ServeOptions) -> dict:
    """Headers sent with every HTTP response (docs/class-server.md, "Security note").

    ``frame-ancestors`` stops other sites from framing the lab (click-jacking) unless the operator
    names them (``--frame-ancestors``); ``X-Frame-Options`` says the same to older browsers, which
    cannot list other origins, so it is left out when some are named.  Scripts and styles are not
    restricted: Bokeh's page is built by inline scripts.
    """
    framers = " ".join(("'self'",) + opts.frame_ancestors)
    h = {"Content-Security-Policy": f"frame-ancestors {framers}",
         "X-Content-Type-Options": "nosniff",
         "Referrer-Policy": "same-origin",
         "Server": SERVER_HEADER}
    if not opts.frame_ancestors:
        h["X-Frame-Options"] = "SAMEORIGIN"
    return h


def make_header_transform(opts: ServeOptions):
    from tornado.web import OutputTransform

    headers = security_headers(opts)

    class SecurityHeaders(OutputTransform):
        """Adds :func:`security_headers` to every response (and replaces Tornado's versioned ``Server``)."""

        def transform_first_chunk(self, status_code, hdrs, chunk, finishing):
            for k, v in headers.items():
                hdrs[k] = v
            return status_code, hdrs, chunk

    return SecurityHeaders


def make_components_handler():
    """Panel's ``/components`` route, behind the login when one is configured, for the page's own packages.

    Panel >= 1.9.6 no longer imports the module named in the URL (it looks it up in ``sys.modules``);
    this also limits the route to the packages the page loads resources from, and runs the login
    check Panel's static-file routes run, which its ``/components`` route skipped.
    """
    from panel.io.server import AuthenticatedStaticFileHandler, ComponentResourceHandler
    from tornado.web import HTTPError

    class GuardedComponentHandler(AuthenticatedStaticFileHandler, ComponentResourceHandler):
        def parse_url_path(self, path: str) -> str:
            top = path.split("/", 1)[0].split(".", 1)[0]
            if top not in COMPONENT_MODULES:
                raise HTTPError(404)
            return super().parse_url_path(path)

        def write_error(self, status_code, **kwargs):  # no traceback page, whatever went wrong
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.finish(f"{status_code}\n")

        def log_exception(self, typ, value, tb):
            if isinstance(value, HTTPError):
                return
            log.error("components: %s: %s", typ.__name__, short(str(value)))

    return GuardedComponentHandler


class ReadinessProbe:
    """Whether this process can serve a page: the numba kernels load and the app builds a document.

    ``/liveness`` only says the process answers; a server whose kernels cannot compile (no
    writable numba cache) or whose app raises answered it while every page was blank.  The probe
    runs once per process on the first ``/readiness`` request (a tiny integration in a thread, and
    one document built from the app on the event loop, not counted as a session); a success is
    kept for the life of the process (code and kernels do not change under it), a failure is
    retried at most every ``retry_s`` seconds.
    """

    def __init__(self, retry_s: float = 5.0):
        self.retry_s = retry_s
        self.ok = False
        self.reason = "not checked yet"
        self._last = -1e9
        self._running = None

    @staticmethod
    def _kernels() -> None:
        from .. import Parameters, simulate

        traj = simulate(Parameters(), t_end=0.05, points=3)
        if len(traj.t) != 3:
            raise RuntimeError("the integrator returned no samples")

    @staticmethod
    def _build(application) -> None:
        from panel.io.document import _cleanup_doc
        from panel.io.session import generate_session

        session = generate_session(application)
        doc = session.document
        try:
            failed = [h for h in application.handlers if getattr(h, "failed", False)]
            if failed:
                raise RuntimeError(short(str(getattr(failed[0], "error", "") or "the app failed to build")))
            if not doc.roots:
                raise RuntimeError("the app built an empty page")
        finally:
            _cleanup_doc(doc, destroy=True)

    async def check(self, application) -> tuple[bool, str]:
        import asyncio
        import time

        if self.ok:
            return True, "ready"
        if self._running is not None:
            return await asyncio.shield(self._running)
        if time.monotonic() - self._last < self.retry_s:
            return False, self.reason
        self._running = asyncio.ensure_future(self._run(application))
        try:
            return await asyncio.shield(self._running)
        finally:
            self._running = None

    async def _run(self, application) -> tuple[bool, str]:
        import asyncio
        import time

        try:
            self._build(application)  # first: a page that cannot be built needs no kernel
            await asyncio.get_running_loop().run_in_executor(None, self._kernels)
            self.ok, self.reason = True, "ready"
        except Exception as exc:  # noqa: BLE001 - any failure means "not ready", said in one line
            self.ok, self.reason = False, short(f"{type(exc).__name__}: {exc}")
            log.error("readiness: not ready: %s", self.reason)
        self._last = time.monotonic()
        return self.ok, self.reason


def make_readiness_handler():
    import json

    from tornado import web

    class ReadinessHandler(web.RequestHandler):
        """``/readiness``: 200 ``{"ready": true}`` when :class:`ReadinessProbe` passes, else 503 with the reason."""

        def initialize(self, probe):
            self.probe = probe

        async def get(self):
            contexts = list(getattr(self.application, "_applications", {}).values())
            if not contexts:
                ok, why = False, "no application"
            else:
                ok, why = await self.probe.check(contexts[0].application)
            self.set_status(200 if ok else 503)
            self.set_header("Cache-Control", "no-store")
            self.set_header("Content-Type", "application/json")
            self.write(json.dumps({"ready": ok, "reason": why}))

    return ReadinessHandler


class LoginThrottle:
    """Failed logins per address: after ``free`` failures, each further failure locks the address out
    for ``2**(n - free)`` s (at most ``max_s``); a success clears it.  Per process, bounded in size."""

    def __init__(self, free: int = 5, max_s: float = 300.0, size: int = 10_000, clock=None):
        import time

        self.free, self.max_s, self.size = free, max_s, size
        self.clock = clock or time.monotonic
        self._seen: dict[str, tuple[int, float]] = {}  # address -> (failures, locked until)

    def wait(self, addr: str) -> float:
        n, until = self._seen.get(addr, (0, 0.0))
        return max(0.0, until - self.clock())

    def record(self, addr: str, ok: bool) -> None:
        if ok:
            self._seen.pop(addr, None)
            return
        n, _ = self._seen.pop(addr, (0, 0.0))
        n += 1
        until = self.clock() + min(2.0 ** (n - self.free), self.max_s) if n >= self.free else 0.0
        self._seen[addr] = (n, until)
        while len(self._seen) > self.size:  # oldest first (dicts keep insertion order)
            self._seen.pop(next(iter(self._seen)))


def _make_basic_auth_provider(use_xheaders: bool):
    """Panel's basic-auth provider with a login form that carries an XSRF token, cookies marked
    SameSite (and Secure over TLS), and failed logins slowed per address (:class:`LoginThrottle`)."""
    from panel.auth import BasicAuthProvider, BasicLoginHandler

    throttle = LoginThrottle()

    class LabLoginHandler(BasicLoginHandler):
        def write(self, chunk):
            if isinstance(chunk, str) and "<form" in chunk and 'name="_xsrf"' not in chunk:
                head, sep, tail = chunk.partition("<form")
                tag_end = tail.index(">") + 1
                chunk = head + sep + tail[:tag_end] + self.xsrf_form_html() + tail[tag_end:]
            return super().write(chunk)

        def set_cookie(self, name, value, *args, **kwargs):
            kwargs.setdefault("samesite", "Lax")
            kwargs.setdefault("httponly", name != "_xsrf")
            if self.request.protocol == "https":
                kwargs["secure"] = True
            return super().set_cookie(name, value, *args, **kwargs)

        def post(self):
            wait = throttle.wait(self.request.remote_ip)
            if wait > 0:
                self.set_status(429)
                self.set_header("Retry-After", str(int(wait) + 1))
                self.set_header("Content-Type", "text/plain; charset=utf-8")
                self.finish(f"Too many failed logins from this address: try again in {int(wait) + 1} s.\n")
                return
            return super().post()

        def _validate(self, username, password):
            ok = bool(super()._validate(username, password))
            throttle.record(self.request.remote_ip, ok)
            if not ok:
                log.warning("failed login from %s", self.request.remote_ip)
            return ok

    class LabBasicAuthProvider(BasicAuthProvider):
        @property
        def login_handler(self):
            LabLoginHandler._login_endpoint = self._login_endpoint
            LabLoginHandler._login_template = self._login_template
            return LabLoginHandler

    return LabBasicAuthProvider


def auth_kwargs(opts: ServeOptions) -> dict:
    """Panel's OAuth / basic-auth settings: provider from the option or PANEL_OAUTH_PROVIDER,
    secrets from Panel's own environment variables (read by ``panel.config``).

    Basic auth without ``PANEL_COOKIE_SECRET`` failed every request with a 500 ("You must define
    the 'cookie_secret' setting"): a secret is made for this start instead (before the workers
    fork, so all share it), and one line says so -- logins then end when the server restarts.
    """
    from panel.auth import AUTH_PROVIDERS
    from panel.config import config

    provider = opts.oauth_provider or config.oauth_provider
    if provider:
        if provider not in AUTH_PROVIDERS:
            raise ParameterError("--oauth-provider", provider, "one of " + ", ".join(sorted(AUTH_PROVIDERS)))
        if not config.cookie_secret:
            raise ParameterError("PANEL_COOKIE_SECRET", None, "a long random string when OAuth is on",
                                 "Panel signs its login cookies with it")
        return {"oauth_provider": provider}
    if config.basic_auth:
        if not config.cookie_secret:
            config.cookie_secret = secrets.token_urlsafe(32)
            print("pendabsorb serve: PANEL_BASIC_AUTH is set without PANEL_COOKIE_SECRET: using a secret made for "
                  "this start (logins end when the server restarts; set PANEL_COOKIE_SECRET to keep them)",
                  file=sys.stderr, flush=True)
        provider_cls = _make_basic_auth_provider(opts.use_xheaders)
        return {"auth_provider": provider_cls(), "cookie_secret": config.cookie_secret}
    return {}
