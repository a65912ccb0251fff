"""The lab server's options: :class:`ServeOptions`, their ``PENDABSORB_*`` environment twins, the app served.

Every option is validated when the options are made, so a bad flag or variable stops the server
before anything starts, with one line naming it (docs/class-server.md, "The server", lists them).
"""

from __future__ import annotations

import ipaddress
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path

from ..errors import ParameterError

# the dashboard's entry point, served at / unless --app names another file (see :func:`find_app`)
ENTRY_POINT = Path(__file__).resolve().with_name("app.py")

_ORIGIN_RE = re.compile(r"^(\*|[A-Za-z0-9.\-\[\]:*]+)$")
_FRAMER_RE = re.compile(r"^https?://[A-Za-z0-9.\-*]+(:\d{1,5})?$")
_SCHED_RE = re.compile(r"^(tcp|tls|inproc|ucx)://[A-Za-z0-9.\-_\[\]:]+$")


def _int(name: str, value, lo: int, hi: int) -> int:
    if isinstance(value, bool):
        raise ParameterError(name, value, f"an integer in [{lo}, {hi}]")
    try:
        v = int(str(value).strip()) if isinstance(value, str) else int(value)
        if not isinstance(value, str) and v != value:
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(name, value, f"an integer in [{lo}, {hi}]") from None
    if not lo <= v <= hi:
        raise ParameterError(name, value, f"an integer in [{lo}, {hi}]")
    return v


@dataclass(frozen=True)
class ServeOptions:
    """How the lab server runs (frozen, validated; docs/class-server.md says why each default).

    Parameters
    ----------
    app : str or None
        Path of a Panel app file (``.py``) to serve at ``/``; ``None`` serves the dashboard
        (:mod:`pendabsorb.serving.app`).
    address : str
        Interface to listen on; ``127.0.0.1`` (loopback) unless the operator opens it.
    port : int
        TCP port, 1..65535 (0 picks a free port, for tests).
    allow_websocket_origin : tuple of str
        ``host[:port]`` values the browser's Origin may carry (``localhost:PORT`` is always allowed).
    num_procs : int
        Worker processes (1..32).
    max_sessions : int
        Live sessions allowed across all workers (1..10000); beyond it the "lab is full" page.
    unused_session_lifetime_ms, check_unused_sessions_ms : int
        Idle-session lifetime and how often it is checked (ms).
    session_token_expiration_s : int
        Seconds a page's session token stays valid for opening its websocket.
    websocket_max_message_size : int
        Largest client message (bytes).
    show : bool
        Open a browser on start.
    use_xheaders : bool
        Trust ``X-Forwarded-*`` headers (only behind a reverse proxy you run).
    dask_scheduler : str or None
        ``tcp://host:port`` of a Dask scheduler for sweeps, exported as ``PENDABSORB_DASK_SCHEDULER``.
    oauth_provider : str or None
        Panel OAuth provider (``github``, ``google``, ``azure``, ``gitlab``, ``okta``, ``generic``, ...);
        its key, secret and cookie secret come from Panel's ``PANEL_OAUTH_*`` / ``PANEL_COOKIE_SECRET``
        variables only, never from the command line (where ``ps`` would show them).
    frame_ancestors : tuple of str
        Origins (``https://lms.example.org``) allowed to show the lab in a frame, beyond the lab
        itself (CSP ``frame-ancestors``); none by default.
    """

    app: str | None = None
    address: str = "127.0.0.1"
    port: int = 5006
    allow_websocket_origin: tuple[str, ...] = ()
    num_procs: int = 1
    max_sessions: int = 40
    unused_session_lifetime_ms: int = 30_000
    check_unused_sessions_ms: int = 10_000
    session_token_expiration_s: int = 300
    websocket_max_message_size: int = 8 * 1024 * 1024
    show: bool = False
    use_xheaders: bool = False
    dask_scheduler: str | None = None
    oauth_provider: str | None = None
    frame_ancestors: tuple[str, ...] = ()
    title: str = field(default="pendabsorb lab")

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)
        addr = str(self.address).strip()
        try:
            ipaddress.ip_address(addr)
        except ValueError:
            if addr != "localhost" and not re.fullmatch(r"[A-Za-z0-9.\-]{1,253}", addr):
                raise ParameterError("--address", self.address, "an IP address or host name, e.g. 127.0.0.1 "
                                     "(loopback) or 0.0.0.0 (every interface)") from None
        set_("address", addr)
        set_("port", _int("--port", self.port, 0, 65535))
        origins = tuple(o.strip() for o in self.allow_websocket_origin if o.strip())
        for o in origins:
            if not _ORIGIN_RE.match(o):
                raise ParameterError("--allow-websocket-origin", o, "host[:port], e.g. lab.example.org or "
                                     "lab.example.org:443 (no scheme, no path)")
        set_("allow_websocket_origin", origins)
        set_("num_procs", _int("--num-procs", self.num_procs, 1, 32))
        set_("max_sessions", _int("--max-sessions", self.max_sessions, 1, 10_000))
        set_("unused_session_lifetime_ms",
             _int("--unused-session-lifetime", self.unused_session_lifetime_ms, 100, 86_400_000))
        set_("check_unused_sessions_ms",
             _int("--check-unused-sessions", self.check_unused_sessions_ms, 100, 86_400_000))
        set_("session_token_expiration_s",
             _int("--session-token-expiration", self.session_token_expiration_s, 1, 86_400))
        set_("websocket_max_message_size",
             _int("--websocket-max-message-size", self.websocket_max_message_size, 65_536, 512 * 1024 * 1024))
        if self.dask_scheduler is not None:
            s = str(self.dask_scheduler).strip()
            if s == "":
                s = None
            elif not _SCHED_RE.match(s):
                raise ParameterError("--dask-scheduler", self.dask_scheduler, "an address like tcp://scheduler:8786")
            set_("dask_scheduler", s)
        if self.oauth_provider is not None:
            prov = str(self.oauth_provider).strip()
            if prov and not re.fullmatch(r"[a-z_]{2,32}", prov):
                raise ParameterError("--oauth-provider", self.oauth_provider,
                                     "a Panel OAuth provider name, e.g. github")
            set_("oauth_provider", prov or None)
        framers = tuple(f.strip() for f in self.frame_ancestors if f.strip())
        for f in framers:
            if not _FRAMER_RE.match(f):
                raise ParameterError("--frame-ancestors", f, "an origin such as https://lms.example.org (scheme and "
                                     "host, optional :port, no path)")
        set_("frame_ancestors", framers)
        if self.app is not None:
            p = Path(self.app)
            if p.suffix != ".py" or not p.is_file():
                raise ParameterError("--app", self.app, "an existing Panel app file ending in .py")
            set_("app", str(p.resolve()))

    @property
    def loopback(self) -> bool:
        if self.address == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.address).is_loopback
        except ValueError:
            return False

    def warnings(self) -> list[str]:
        """Plain-language notes on choices that weaken the classroom defaults."""
        out = []
        if not self.loopback and not self.allow_websocket_origin:
            out.append(f"listening on {self.address} but no --allow-websocket-origin given: browsers reaching this "
                       "server by any name other than localhost will see a blank page")
        if "*" in self.allow_websocket_origin:
            out.append("--allow-websocket-origin '*' lets any web site open sessions on this server")
        if self.use_xheaders and self.loopback is False and self.address in ("0.0.0.0", "::"):
            out.append("--use-xheaders trusts X-Forwarded-* from anyone who can reach this port: "
                       "expose it only to your reverse proxy")
        return out


# environment variable -> (option field, parser)
_ENV = {
    "PENDABSORB_APP": "app",
    "PENDABSORB_ADDRESS": "address",
    "PENDABSORB_PORT": "port",
    "PENDABSORB_ALLOW_WEBSOCKET_ORIGIN": "allow_websocket_origin",
    "PENDABSORB_NUM_PROCS": "num_procs",
    "PENDABSORB_MAX_SESSIONS": "max_sessions",
    "PENDABSORB_UNUSED_SESSION_LIFETIME": "unused_session_lifetime_ms",
    "PENDABSORB_CHECK_UNUSED_SESSIONS": "check_unused_sessions_ms",
    "PENDABSORB_SESSION_TOKEN_EXPIRATION": "session_token_expiration_s",
    "PENDABSORB_WEBSOCKET_MAX_MESSAGE_SIZE": "websocket_max_message_size",
    "PENDABSORB_USE_XHEADERS": "use_xheaders",
    "PENDABSORB_DASK_SCHEDULER": "dask_scheduler",
    "PENDABSORB_OAUTH_PROVIDER": "oauth_provider",
    "PENDABSORB_FRAME_ANCESTORS": "frame_ancestors",
}
_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off", "")


def options_from_env(environ: Mapping[str, str] | None = None, **overrides) -> ServeOptions:
    """:class:`ServeOptions` from ``PENDABSORB_*`` variables, then ``overrides`` (CLI flags).

    ``None`` overrides are ignored, so an argparse namespace with unset flags can be passed.

    Raises
    ------
    ParameterError
        Naming the variable (or flag) whose value is invalid.
    """
    env = os.environ if environ is None else environ
    values: dict = {}
    names = {f_.name for f_ in fields(ServeOptions)}
    for var, name in _ENV.items():
        raw = env.get(var)
        if raw is None:
            continue
        if name in ("allow_websocket_origin", "frame_ancestors"):
            values[name] = tuple(o for o in raw.split(",") if o.strip())
        elif name == "use_xheaders":
            r = raw.strip().lower()
            if r not in _TRUE + _FALSE:
                raise ParameterError(var, raw, "one of 1/0, true/false, yes/no, on/off")
            values[name] = r in _TRUE
        elif raw.strip() == "":
            continue
        else:
            values[name] = raw
    for k, v in overrides.items():
        if k not in names:
            raise ParameterError(k, v, "one of " + ", ".join(sorted(names)))
        if v is None:
            continue
        if k in ("allow_websocket_origin", "frame_ancestors"):
            v = tuple(v)
        values[k] = v
    try:
        return ServeOptions(**values)
    except ParameterError as exc:
        # name the environment variable when that is where the bad value came from
        for var, name in _ENV.items():
            if name in values and name not in overrides and var in env and exc.name == _flag(name):
                raise ParameterError(var, env[var], exc.allowed) from None
        raise


def _flag(name: str) -> str:
    return {"unused_session_lifetime_ms": "--unused-session-lifetime",
            "check_unused_sessions_ms": "--check-unused-sessions",
            "session_token_expiration_s": "--session-token-expiration"}.get(name, "--" + name.replace("_", "-"))


def find_app(explicit: str | None = None) -> str:
    """Path of the app file to serve: ``explicit`` (``--app`` / ``PENDABSORB_APP``), else the
    dashboard's entry point, the module :mod:`pendabsorb.serving.app` of the installed package."""
    return explicit or str(ENTRY_POINT)


def describe(opts: ServeOptions) -> dict:
    """The effective configuration (for ``--dry-run`` and tests)."""
    d = {f_.name: getattr(opts, f_.name) for f_ in fields(opts)}
    d["allow_websocket_origin"] = list(opts.allow_websocket_origin)
    d["frame_ancestors"] = list(opts.frame_ancestors)
    return d
