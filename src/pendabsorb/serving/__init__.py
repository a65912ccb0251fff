"""``pendabsorb serve``: the dashboard served for a classroom, with safe defaults.

What this adds to a plain ``panel serve app/app.py``:

* **Loopback by default** (``127.0.0.1``); listening elsewhere needs an explicit address, and
  the websocket origins the browser will use (``--allow-websocket-origin``).
* **A session cap** (``--max-sessions``, counted across all ``--num-procs`` workers in shared
  memory): a visitor beyond it is redirected to a small self-contained "the lab is full" page
  (HTTP 503 with ``Retry-After``) before any session is built.  Sessions are *signed* with a
  per-start secret, so a hand-made websocket cannot create sessions the page check never saw;
  tokens expire after ``--session-token-expiration`` seconds.
* **Idle cleanup**: a session with no open connection is destroyed after
  ``--unused-session-lifetime`` ms, checked every ``--check-unused-sessions`` ms, so a closed
  tab's memory comes back.
* **Small websocket messages** (``--websocket-max-message-size``): the dashboard sends only
  widget events, so multi-megabyte client messages are refused.
* **/liveness** always answers (Panel's ``liveness=True``) for the Docker ``HEALTHCHECK``.
* **Clean stop**: SIGTERM/SIGINT to the server stops every worker process.  With
  ``--num-procs N`` Tornado forks N workers and restarts any that die by a signal; the parent
  here forwards the signal, the workers exit with status 0 (so they are not restarted), and
  each worker also asks the kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), so
  even a ``kill -9`` of the parent leaves no worker behind.

Every option has an environment twin (``PENDABSORB_ADDRESS``, ``PENDABSORB_PORT``,
``PENDABSORB_ALLOW_WEBSOCKET_ORIGIN`` (comma separated), ``PENDABSORB_NUM_PROCS``,
``PENDABSORB_MAX_SESSIONS``, ``PENDABSORB_UNUSED_SESSION_LIFETIME``,
``PENDABSORB_CHECK_UNUSED_SESSIONS``, ``PENDABSORB_SESSION_TOKEN_EXPIRATION``,
``PENDABSORB_DASK_SCHEDULER``, ``PENDABSORB_APP``) so the Docker image is configured without
rebuilding; a command-line flag wins over its variable.

This is the service layer's server: it imports panel/bokeh/tornado, and nothing in the
scientific core imports it.
"""

from __future__ import annotations

import ctypes
import html
import ipaddress
import logging
import os
import re
import secrets
import signal
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from ..errors import ParameterError

log = logging.getLogger("pendabsorb.serving")

FULL_PATH = "/full"
_ORIGIN_RE = re.compile(r"^(\*|[A-Za-z0-9.\-\[\]:*]+)$")
_FRAMER_RE = re.compile(r"^https?://[A-Za-z0-9.\-*]+(:\d{1,5})?$")
_SCHED_RE = re.compile(r"^(tcp|tls|inproc|ucx)://[A-Za-z0-9.\-_\[\]:]+$")


# ---- options --------------------------------------------------------------------------------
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
    """How the lab server runs (frozen, validated; see the module docstring for the why).

    Parameters
    ----------
    app : str or None
        Path of the Panel app file (``.py``) to serve at ``/``; ``None`` finds ``app/app.py``.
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
    """Path of the dashboard's app file.

    Order: ``explicit``; ``./app/app.py``; ``app/app.py`` next to the source tree (editable
    install).  The Docker image sets ``PENDABSORB_APP``, which :func:`options_from_env` reads.
    """
    if explicit:
        return explicit
    here = Path(__file__).resolve()
    for cand in (Path.cwd() / "app" / "app.py", here.parents[3] / "app" / "app.py"):
        if cand.is_file():
            return str(cand)
    raise ParameterError("--app", None, "a Panel app file: none given and no app/app.py found",
                         "pass --app PATH or set PENDABSORB_APP")


# ---- session counting across worker processes ------------------------------------------------
class SessionGauge:
    """Live browser sessions across forked workers, each counted once, in shared memory.

    With ``--num-procs N`` a page is built by the worker that answered its GET, and its websocket
    may land on another worker, which builds the same session (same id) again; the first copy then
    sits unused until idle clean-up.  Counting creations counted that session twice, so a class
    arriving together filled a cap of 5 with 3-4 visitors.  Here each worker publishes a hash of
    each of its live session ids in its own region of a shared array, and the count is the number
    of *distinct* ids, plus places reserved by page loads whose session is not built yet.

    A page load *reserves* its place (:meth:`reserve`) under a lock shared by the workers, before
    its session is built, so visitors arriving at the same moment on different workers cannot
    overshoot the cap; the session's creation takes the reservation over (:meth:`created`), and a
    reservation whose session never came (a failed build) lapses after ``pending_s``.  A worker
    restarted after a crash starts its region afresh.
    """

    def __init__(self, slots: int, per_slot: int = 256, pending_s: float = 60.0):
        import multiprocessing
        from multiprocessing.sharedctypes import RawArray, RawValue

        n = max(1, slots)
        self._slots = RawArray(ctypes.c_long, n)  # per worker: reservations + sessions that found no cell
        self._per = max(1, per_slot)
        self._ids = RawArray(ctypes.c_uint64, n * self._per)  # per worker: hashes of live session ids, 0 = free
        self.stopping = RawValue(ctypes.c_int, 0)
        self._lock = multiprocessing.get_context("fork").Lock()
        self._slot = 0
        self._pending: list[float] = []  # this worker's reservations (monotonic times), oldest first
        self.pending_s = pending_s
        self.live: dict[str, int] = {}  # this worker's session ids -> their cell (-1: counted in the slot)

    def bind(self, slot: int) -> None:
        self._slot = slot
        self._slots[slot] = 0
        for k in range(slot * self._per, (slot + 1) * self._per):
            self._ids[k] = 0
        self._pending = []
        self.live = {}

    def add(self, n: int) -> None:
        self._slots[self._slot] = max(0, self._slots[self._slot] + n)

    @staticmethod
    def _hash(session_id: str) -> int:
        import hashlib

        return int.from_bytes(hashlib.blake2b(session_id.encode("utf-8", "replace"), digest_size=8).digest(),
                              "little") or 1

    def _ids_view(self):
        import numpy as np

        return np.frombuffer(self._ids, dtype=np.uint64)

    def _lapse(self, now: float) -> None:
        while self._pending and now - self._pending[0] > self.pending_s:
            self._pending.pop(0)
            self.add(-1)

    def reserve(self, cap: int, clock=None) -> bool:
        """Take a place for a page load if fewer than ``cap`` are taken, atomically across workers;
        ``False`` when the lab is full."""
        import time

        now = (clock or time.monotonic)()
        with self._lock:
            self._lapse(now)
            if self.total >= cap:
                return False
            self.add(1)
            self._pending.append(now)
            return True

    def counted(self, session_id: str) -> bool:
        """Whether some worker holds a live session of this id (its websocket needs no new place)."""
        return bool((self._ids_view() == self._hash(session_id)).any())

    def created(self, session_id: str | None = None) -> None:
        """A session was built here: it takes over a reservation of this worker (or, for a copy of a
        session another worker counts, nothing: the count is of distinct ids)."""
        with self._lock:
            if self._pending:
                self._pending.pop(0)
                self.add(-1)
            if session_id is None or session_id in self.live:
                return
            region = self._ids_view()[self._slot * self._per:(self._slot + 1) * self._per]
            free = (region == 0).nonzero()[0]
            if free.size:
                cell = self._slot * self._per + int(free[0])
                self._ids[cell] = self._hash(session_id)
                self.live[session_id] = cell
            else:  # more sessions than cells: count it plainly (it may be counted twice; never missed)
                self.add(1)
                self.live[session_id] = -1

    def destroyed(self, session_id: str | None = None) -> None:
        with self._lock:
            cell = self.live.pop(session_id, None)
            if cell is None:
                return
            if cell >= 0:
                self._ids[cell] = 0
            else:
                self.add(-1)

    @property
    def total(self) -> int:
        """Distinct live sessions of every worker plus pending reservations."""
        import numpy as np

        ids = self._ids_view()
        return int(sum(self._slots)) + int(np.unique(ids[ids != 0]).size)

    @property
    def mine(self) -> int:
        """This worker's live sessions and reservations."""
        return len(self.live) + len(self._pending)


def _full_page(opts: ServeOptions, gauge: SessionGauge) -> str:
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><meta http-equiv="refresh" content="30;url=/">
<title>{html.escape(opts.title)} is full</title>
<style>body{{font-family:system-ui,sans-serif;max-width:36em;margin:4em auto;line-height:1.5;color:#222}}
h1{{font-size:1.4em}}</style></head>
<body><h1>The lab is full right now</h1>
<p>This server allows {opts.max_sessions} sessions at a time and all of them are in use.
A place frees up when someone closes their tab (idle sessions close after
{opts.unused_session_lifetime_ms / 1000:g} s).</p>
<p>This page tries again by itself in 30 seconds, or <a href="/">try again now</a>.</p>
</body></html>"""


def _make_full_handler():
    from tornado import web

    class FullHandler(web.RequestHandler):
        """The polite page for visitors beyond ``max_sessions`` (503 + Retry-After)."""

        def initialize(self, opts, gauge):
            self.opts, self.gauge = opts, gauge

        def get(self):
            self.set_status(503)
            self.set_header("Retry-After", "30")
            self.set_header("Cache-Control", "no-store")
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.write(_full_page(self.opts, self.gauge))

    return FullHandler


# per process: the freeze timer, whether sessions were built since the last freeze, the pending
# trim after closes, the open sessions, whether a background trim is running
_gc_state = {"timer": None, "dirty": False, "trim": None, "open": 0, "trimming": False, "trimmed_rss": 0}
_TRIM_GROWTH = 32 << 20  # bytes of RSS growth since the last trim that call for the next one


def _rss_bytes() -> int:
    """This process's resident set size (Linux ``/proc``; 0 where unavailable)."""
    try:
        with open("/proc/self/statm", "rb") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _malloc_trim() -> None:
    """Hand the heap's free pages back to the OS (glibc; a no-op elsewhere)."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _trim_in_background() -> None:
    """``malloc_trim`` in a short-lived thread, at most one at a time, once RSS grew by 32 MB.

    While a class works, every slider move allocates and frees ~1 MB of arrays and messages per
    session in the session's worker thread and the event loop; glibc keeps the freed pages in its
    per-thread arenas, so RSS can climb above what the sessions hold. (Most of the climb
    bench/load.py once saw -- 19.7-21.7 MB per session at the peak against 12.4 settled -- was live
    garbage, reference cycles holding each move's arrays, now gone: see service.Job and ui.ticks;
    the peak is ~11 MB per session.) ctypes releases the GIL for the call, so the event loop keeps
    running meanwhile; a trim takes ~25 ms when there is heap to give back. It trims only once RSS
    grew by ``_TRIM_GROWTH`` since the last trim: a trim holds each arena's lock while it returns
    pages, which the next allocations fault in again. The tick stays at 5 s: a 1 s tick gave
    18.6-20.3 MB per session but p95 289-951 ms, 5 s 19.5-20.8 MB and p95 184-299 ms (bench/load.py,
    N = 20, interleaved with the machine's slow and fast hours).
    """
    import threading

    if _gc_state["trimming"] or _rss_bytes() < _gc_state["trimmed_rss"] + _TRIM_GROWTH:
        return
    _gc_state["trimming"] = True

    def run():
        try:
            _malloc_trim()
        finally:
            _gc_state["trimmed_rss"] = _rss_bytes()
            _gc_state["trimming"] = False

    threading.Thread(target=run, name="pendabsorb-malloc-trim", daemon=True).start()


# young-generation threshold of the cyclic collector for the server (CPython's default is 700)
GC_THRESHOLD = (50_000, 20, 20)


def _collect_less() -> None:
    """Let the cyclic collector run ~70x less often in the server (``gc.set_threshold``).

    Starting allocates about a million objects (Panel, Bokeh and numba's imports, then the first
    session's ~300 Bokeh models and their Panel/param twins), nearly all alive for good.  At the
    default threshold, importing the dashboard and building its first two sessions ran ~290
    young and 2 full collections, 0.21-0.25 s spent re-scanning objects that never die (0.03 s
    now); bench/coldstart.py, 6 interleaved rounds: the page's HTML 0.14 s and its first paint
    0.09 s sooner.  Each collection now looks at up to 50 000 young objects (a few ms); what open
    sessions build is still frozen out of full collections (:func:`_freeze_sessions`).
    ``PENDABSORB_GC_DEFAULT=1`` keeps CPython's defaults.
    """
    import gc

    if os.environ.get("PENDABSORB_GC_DEFAULT", "").strip() not in ("", "0"):
        return
    gc.set_threshold(*GC_THRESHOLD)


def _freeze_sessions() -> None:
    """Move every object alive now out of the cyclic collector's reach (``gc.freeze``).

    A server holding a class's sessions has a few million tracked objects, nearly all of them
    long-lived Bokeh models and Panel/param objects of open sessions.  CPython's automatic full
    collections scan them all: bench/load.py (N = 20) logged full collections every 1-2 s of
    150-800 ms each -- the event loop stops, and every student's update waits behind it (they were
    the p95 and max latency).  Frozen objects are skipped by automatic collections; they are
    still freed by reference counting, and cyclic garbage among them is collected when sessions
    close (:func:`_trim_soon` unfreezes, collects and freezes again).
    """
    import gc

    if _gc_state["dirty"]:
        _gc_state["dirty"] = False
        gc.freeze()
    if _gc_state["open"] > 0:
        _trim_in_background()


def _sessions_grew(interval_s: float = 5.0) -> None:
    """A session was created: freeze what it built at the next tick of a per-process timer (which
    also trims the heap while sessions are open and RSS has grown, :func:`_trim_in_background`)."""
    _gc_state["dirty"] = True
    _gc_state["open"] += 1
    if _gc_state["timer"] is not None:
        return
    try:
        from tornado.ioloop import IOLoop, PeriodicCallback

        IOLoop.current()
    except RuntimeError:
        return
    _gc_state["timer"] = PeriodicCallback(_freeze_sessions, interval_s * 1000.0)
    _gc_state["timer"].start()


def _trim_soon(delay_s: float = 2.0) -> None:
    """After sessions close, collect garbage and hand freed heap back to the OS (glibc).

    CPython frees a closed session's objects into malloc's arenas, which glibc keeps; without
    ``malloc_trim`` the server's RSS stays at its peak after a class leaves.  Debounced: one trim
    ``delay_s`` after the last of the sessions closing one after the other.  The frozen generation (see
    :func:`_freeze_sessions`) is unfrozen for the collection, so closed sessions' cycles go too.
    """
    _gc_state["open"] = max(_gc_state["open"] - 1, 0)
    try:
        from tornado.ioloop import IOLoop

        loop = IOLoop.current()
    except RuntimeError:
        return
    # trailing debounce: each close pushes the trim back, so a class leaving over a minute costs
    # one full collection (a pause of ~0.5-0.9 s for everyone still working), not one per close
    if _gc_state["trim"] is not None:
        loop.remove_timeout(_gc_state["trim"])

    def trim():
        import gc

        _gc_state["trim"] = None
        gc.unfreeze()
        gc.collect()
        gc.freeze()
        _malloc_trim()

    _gc_state["trim"] = loop.call_later(delay_s, trim)


def _websocket_session_id(request) -> str | None:
    """The session id a websocket upgrade request asks for (from its token), or ``None`` for a page load."""
    path = getattr(request, "path", "") or ""
    if not path.endswith("/ws"):
        return None
    from bokeh.util.token import get_session_id

    headers = getattr(request, "headers", {}) or {}
    proto = headers.get("Sec-Websocket-Protocol") or headers.get("Sec-WebSocket-Protocol") or ""
    parts = [p.strip() for p in str(proto).split(",")]
    token = parts[1] if len(parts) == 2 and parts[0] == "bokeh" else ""
    try:
        return get_session_id(token) if token else ""
    except Exception:  # noqa: BLE001 - a forged token: Bokeh refuses the connection itself
        return ""


def _install_session_gate(opts: ServeOptions, gauge: SessionGauge) -> None:
    """Count sessions and refuse new page loads beyond ``max_sessions`` (before any is built).

    Panel runs the authorize callback for the page *and again for its websocket* (so that a token
    cannot open an app its user may not see).  The websocket of a session some worker holds is let
    through without a new place, even when it lands on another worker, which builds its own copy
    (:class:`SessionGauge` counts distinct ids).  A websocket naming a session no worker holds any
    more (a token kept past its session's idle clean-up would rebuild it) needs a free place like
    a page load.
    """
    import panel as pn

    def created(session_context):
        gauge.created(getattr(session_context, "id", None))
        _sessions_grew()

    def destroyed(session_context):
        gauge.destroyed(getattr(session_context, "id", None))
        _trim_soon()

    pn.state.on_session_created(created)
    pn.state.on_session_destroyed(destroyed)

    previous = pn.config.authorize_callback  # an operator's OAuth rule, if any, still applies

    def authorize(user_info, path):
        if previous is not None:
            import inspect

            n = len(inspect.signature(previous).parameters)
            ok = previous(user_info) if n == 1 else previous(user_info, path)
            if not ok or isinstance(ok, str):
                return ok
        doc = pn.state.curdoc
        ctx = getattr(doc, "session_context", None) if doc is not None else None
        request = getattr(ctx, "request", None) if ctx is not None else None
        sid = _websocket_session_id(request) if request is not None else None
        if sid and gauge.counted(sid):
            return True
        # a page load, or a websocket that would build its session: that creation takes the place over
        return True if gauge.reserve(opts.max_sessions) else FULL_PATH

    pn.config.authorize_callback = authorize


# ---- web hardening: headers, /components, /readiness, logins, logs ----------------------------
SERVER_HEADER = "pendabsorb"
COMPONENT_MODULES = ("panel", "bokeh", "panel_material_ui", "pendabsorb")  # what the page loads from /components


def security_headers(opts: ServeOptions) -> dict:
    """Headers sent with every HTTP response (see README: Running the lab for a class).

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


def _make_header_transform(opts: ServeOptions):
    from tornado.web import OutputTransform

    headers = security_headers(opts)

    class SecurityHeaders(OutputTransform):
        """Adds :func:`security_headers` to every response (and replaces Tornado's versioned ``Server``)."""

        def transform_first_chunk(self, status_code, hdrs, chunk, finishing):
            for k, v in headers.items():
                hdrs[k] = v
            return status_code, hdrs, chunk

    return SecurityHeaders


def _make_components_handler():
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
            log.error("components: %s: %s", typ.__name__, _short(str(value)))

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
                raise RuntimeError(_short(str(getattr(failed[0], "error", "") or "the app failed to build")))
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
            self.ok, self.reason = False, _short(f"{type(exc).__name__}: {exc}")
            log.error("readiness: not ready: %s", self.reason)
        self._last = time.monotonic()
        return self.ok, self.reason


def _make_readiness_handler():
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


# ---- logs: one short line per rejected browser message, tracebacks only for the server's faults ----
LOG_LINE_MAX = 2000  # characters of one log message
VALUE_MAX = 200  # characters of a rejected value shown in the log
REJECTS_PER_CONNECTION = 20  # rejected messages within REJECT_WINDOW_S that close a connection
REJECT_WINDOW_S = 10.0


def _short(text: str, n: int = VALUE_MAX) -> str:
    text = str(text)
    return text if len(text) <= n else f"{text[:n]}... ({len(text):,} characters)"


def _install_log_limits() -> None:
    """Cap every log record's message (``LOG_LINE_MAX``) and each traceback line (300 characters).

    A browser can send a 1 MiB string; Bokeh's own log lines quote the message and the error, each
    holding it: ten such messages grew the log by 63 MB.  Applied to every record, whoever logs it.
    """
    import traceback

    old = logging.getLogRecordFactory()
    if getattr(old, "_pendabsorb", False):
        return

    def factory(*args, **kwargs):
        rec = old(*args, **kwargs)
        try:
            text = rec.getMessage()
        except Exception:  # noqa: BLE001 - a bad format string is the logger's business
            return rec
        if len(text) > LOG_LINE_MAX:
            rec.msg, rec.args = _short(text, LOG_LINE_MAX), ()
        if rec.exc_info and rec.exc_info[1] is not None and not rec.exc_text:
            lines = "".join(traceback.format_exception(*rec.exc_info)).rstrip("\n").splitlines()
            rec.exc_text = "\n".join(_short(line, 300) for line in lines)
        return rec

    factory._pendabsorb = True
    logging.setLogRecordFactory(factory)


def _server_fault(exc: BaseException) -> bool:
    """Whether an error handling a browser's message is this server's own fault -- this package's or
    the app's code in the traceback -- rather than a message Bokeh refused (validation,
    deserialization, an unknown event or reference, however Bokeh words it)."""
    tb = exc.__traceback__
    here = str(Path(__file__).resolve().parents[1])  # the package
    me = str(Path(__file__).resolve())
    while tb is not None:
        fn = tb.tb_frame.f_code.co_filename
        if (fn.startswith(here) and fn != me) or fn.endswith("app.py"):
            return True
        tb = tb.tb_next
    return False


def _note_reject(connection) -> None:
    """Count a rejected message on its connection; close the connection beyond the rate limit."""
    import time

    now = time.monotonic()
    times = getattr(connection, "_pendabsorb_rejects", None)
    if times is None:
        times = []
        connection._pendabsorb_rejects = times
    times.append(now)
    while times and now - times[0] > REJECT_WINDOW_S:
        times.pop(0)
    if len(times) > REJECTS_PER_CONNECTION:
        sock = getattr(connection, "_socket", None)
        log.warning("closing a browser connection: %d rejected messages in %g s", len(times), REJECT_WINDOW_S)
        if sock is not None:
            sock.close(1008, "too many rejected messages")


def _install_message_guard() -> None:
    """Bokeh's message handler, logging a rejected browser message once, briefly, without traceback.

    Bokeh logged each failed PATCH-DOC with the whole message, the error and a traceback (about six
    copies of a 1 MiB value); now a value Bokeh refuses is one warning line with the value cut at
    ``VALUE_MAX`` characters, the error sent back to the browser is cut too, and a connection
    sending more than ``REJECTS_PER_CONNECTION`` rejected messages in ``REJECT_WINDOW_S`` is
    closed.  Errors raised by this server's own code keep their traceback (log lines capped).
    """
    from bokeh.protocol.exceptions import ProtocolError
    from bokeh.server.protocol_handler import ProtocolHandler

    if getattr(ProtocolHandler.handle, "_pendabsorb", False):
        return

    async def handle(self, message, connection):
        handler = self._handlers.get(message.msgtype)
        if handler is None:
            raise ProtocolError(f"{_short(message.msgtype, 40)} message not expected on server")
        try:
            return await handler(message, connection)
        except Exception as exc:  # noqa: BLE001 - what Bokeh's own handler catches, logged better
            text = _short(f"{type(exc).__name__}: {exc}")
            if _server_fault(exc):
                log.error("error handling a %s message: %s", message.msgtype, text, exc_info=True)
            else:
                log.warning("rejected a %s message from a browser: %s", message.msgtype, text)
                _note_reject(connection)
            return connection.error(message, text)

    handle._pendabsorb = True
    ProtocolHandler.handle = handle

    class RefusedWebsocket(logging.Filter):
        """Tornado's "Uncaught exception" for a websocket Bokeh refused in ``open`` (a forged, garbled
        or expired token: ProtocolError, KeyError, UnicodeDecodeError, ...): one line, no traceback."""

        def filter(self, record):
            exc = record.exc_info[1] if record.exc_info else None
            if exc is None or not str(record.msg).startswith("Uncaught exception"):
                return True
            try:
                text = record.getMessage()
            except Exception:  # noqa: BLE001
                return True
            if " /ws" in text.split("\n", 1)[0] and not _server_fault(exc):
                record.msg, record.args = "refused a websocket: %s", (_short(f"{type(exc).__name__}: {exc}"),)
                record.exc_info = record.exc_text = None
                record.levelno, record.levelname = logging.WARNING, "WARNING"
            return True

    logging.getLogger("tornado.application").addFilter(RefusedWebsocket())

    class UnparsedMessage(logging.Filter):
        """Bokeh's "Unhandled exception receiving a message" (frames that are not a Bokeh message, e.g.
        a header that is not JSON): one line, no traceback; Bokeh closes the connection itself."""

        def filter(self, record):
            if str(record.msg).startswith("Unhandled exception receiving a message"):
                exc = record.exc_info[1] if record.exc_info else None
                record.msg, record.args = "refused a websocket frame that is not a Bokeh message: %s", (
                    _short(f"{type(exc).__name__}: {exc}" if exc is not None else "?"),)
                record.exc_info = record.exc_text = None
                record.levelno, record.levelname = logging.WARNING, "WARNING"
            return True

    logging.getLogger("bokeh.server.views.ws").addFilter(UnparsedMessage())


# ---- process control --------------------------------------------------------------------------
def _children_of(pid: int) -> list[int]:
    """Child pids of ``pid`` from /proc (Linux); Tornado keeps its own list private."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as fh:
                stat = fh.read().decode("ascii", "replace")
        except OSError:
            continue
        # the command name may contain spaces and parentheses: ppid is the 2nd field after the last ')'
        rest = stat.rsplit(")", 1)[-1].split()
        if len(rest) > 1 and int(rest[1]) == pid:
            out.append(int(entry))
    return out


def _descendants_of(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        kids = _children_of(todo.pop())
        out += kids
        todo += kids
    return out


def _terminate_tree(pid: int, grace_s: float = 3.0) -> None:
    """SIGTERM every process below ``pid`` (the app's helper processes, their resource trackers),
    then SIGKILL whatever is still there after ``grace_s``."""
    import time

    tree = _descendants_of(pid)
    for p in tree:
        try:
            os.kill(p, signal.SIGTERM)
        except (ProcessLookupError, PermissionError):
            pass
    end = time.monotonic() + grace_s
    while time.monotonic() < end:
        for p in tree:  # reap our own children so they do not linger as zombies
            try:
                os.waitpid(p, os.WNOHANG)
            except ChildProcessError:
                pass
        tree = [p for p in tree if os.path.exists(f"/proc/{p}") and not _zombie(p)]
        if not tree:
            return
        time.sleep(0.05)
    for p in tree:
        try:
            os.kill(p, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().decode("ascii", "replace").rsplit(")", 1)[-1].split()[0] == "Z"
    except OSError:
        return True


def _destroy_sessions(server, timeout_s: float = 5.0) -> None:
    """Run every live session's on-destroyed callbacks before the process leaves.

    The dashboard cancels work and shuts its helper thread/process down in
    ``pn.state.on_session_destroyed``; sessions still open at shutdown must get that call too.
    """
    import asyncio

    try:
        contexts = list(server._tornado._applications.values())
    except AttributeError:
        return

    async def destroy_all():
        for ctx in contexts:
            for session in list(ctx.sessions):
                sc = ctx._session_contexts.get(session.id)
                if sc is None:
                    continue
                try:
                    r = ctx._application.on_session_destroyed(sc)
                    if asyncio.iscoroutine(r):
                        await r
                except Exception as exc:  # noqa: BLE001 - one bad session must not block the others
                    log.warning("session %s: destroy callback failed: %s", session.id, exc)

    try:
        server.io_loop.run_sync(destroy_all, timeout=timeout_s)
    except Exception as exc:  # noqa: BLE001 - shutting down regardless
        log.warning("destroying sessions at shutdown: %s", exc)


def _set_subreaper() -> None:
    """Adopt orphaned descendants (a dead worker's helper processes), so the parent can stop them."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(36, 1)  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        pass


def _set_pdeathsig(sig: int = signal.SIGTERM) -> bool:
    """Ask Linux to send this process ``sig`` when its parent dies; whether it could (Linux only)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, sig)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return False
    return True


def die_with_parent(parent_pid: int) -> None:
    """In a helper process (the dashboard's pool initializer): be killed when ``parent_pid`` dies.

    A server killed outright (the OOM killer, ``kill -9``) runs none of its clean-up, and its
    helper (~150 MB) and multiprocessing's resource tracker were left running for good, adopted
    by init (seen: two such pairs still alive 80 min later).  Exits at once if the parent is
    already gone.
    """
    if _set_pdeathsig(signal.SIGKILL) and os.getppid() != parent_pid:
        os._exit(0)


def _install_parent_signals(gauge: SessionGauge, parent_pid: int, grace_s: float = 25.0) -> None:
    """Parent of forked workers: forward SIGTERM/SIGINT/SIGHUP, SIGKILL stragglers after ``grace_s``."""

    def forward(signum, frame):
        if os.getpid() != parent_pid:  # a worker inherited this before its own handlers were set
            raise SystemExit(0)
        gauge.stopping.value = 1
        for pid in _children_of(parent_pid):
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        signal.signal(signal.SIGALRM, straggle)
        signal.alarm(max(1, int(grace_s)))

    def straggle(signum, frame):
        for pid in _descendants_of(parent_pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        os._exit(1)

    for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(s, forward)


def _install_worker_signals(server) -> None:
    """Worker (or single process): stop the IOLoop on SIGTERM/SIGINT/SIGHUP and exit with status 0."""
    loop = server.io_loop.asyncio_loop

    def stop(signum, frame):
        loop.call_soon_threadsafe(server.io_loop.stop)

    for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(s, stop)


def _quiet_closed_sockets(loop) -> None:
    """Log a write to a websocket the browser already closed as one line, not a traceback.

    A student closing the tab while an update is in flight makes Tornado's unawaited write task
    fail with ``WebSocketClosedError``; asyncio then prints "Task exception was never retrieved"
    with a traceback for an event that is normal on a shared server.  Anything else goes to the
    default handler unchanged.
    """
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    def handler(lp, context):
        if isinstance(context.get("exception"), (WebSocketClosedError, StreamClosedError)):
            print("pendabsorb serve: a browser closed its connection during an update", file=sys.stderr)
            return
        lp.default_exception_handler(context)

    loop.set_exception_handler(handler)


def serve(opts: ServeOptions) -> int:
    """Run the lab server until it is told to stop; returns the process exit status (0).

    Raises
    ------
    ParameterError
        If no app file is found.
    """
    _collect_less()
    _install_log_limits()
    from panel.io.server import get_server

    _install_message_guard()

    app_path = find_app(opts.app)
    for w in opts.warnings():
        print(f"pendabsorb serve: warning: {w}", file=sys.stderr)
    if opts.dask_scheduler:
        os.environ["PENDABSORB_DASK_SCHEDULER"] = opts.dask_scheduler
    # Bokeh's "expensive error diagnostics" check every callback's signature with inspect at each
    # on_change -- ~680 per session, ~9 % of building one (bench/session_build.py); the tests run
    # the callbacks with them on.  An operator debugging a changed app can set it back to true.
    os.environ.setdefault("BOKEH_PERFORM_ERROR_DIAGNOSTICS", "false")
    # one secret for every worker (created before the fork), unless the operator pins one so that
    # tokens survive restarts; signed sessions refuse session ids the server did not issue.
    secret = os.environ.get("BOKEH_SECRET_KEY") or secrets.token_urlsafe(32)
    gauge = SessionGauge(opts.num_procs, per_slot=2 * opts.max_sessions + 64)
    _install_session_gate(opts, gauge)
    parent_pid = os.getpid()
    if opts.num_procs > 1:
        _set_subreaper()
        _install_parent_signals(gauge, parent_pid)

    try:
        server = _get_server(get_server, opts, app_path, secret, gauge)
    finally:
        if os.getpid() == parent_pid and opts.num_procs > 1:
            # only the parent gets here this way: Tornado's fork loop ends with sys.exit(0) once every
            # worker has exited; cancel the straggler alarm, then stop any orphan it adopted
            signal.alarm(0)
            _terminate_tree(parent_pid, 2.0)
    # from here on this is a worker (or the only process)
    from tornado.process import task_id

    tid = task_id()
    if tid is not None:
        _set_pdeathsig()
        if os.getppid() != parent_pid or gauge.stopping.value:
            os._exit(0)  # the parent died or is stopping while we were being forked
        gauge.bind(tid)
    _install_worker_signals(server)
    _quiet_closed_sockets(server.io_loop.asyncio_loop)
    url = f"http://{'localhost' if opts.address in ('0.0.0.0', '::') else opts.address}:{server.port}/"
    if tid in (None, 0):
        print(f"pendabsorb serve: {url} ({opts.num_procs} process{'es' if opts.num_procs > 1 else ''}, "
              f"at most {opts.max_sessions} sessions; health check {url}liveness)", file=sys.stderr, flush=True)
        if opts.show:
            server.io_loop.add_callback(lambda: server.show("/"))
    server.start()
    try:
        server.io_loop.start()
    finally:
        _destroy_sessions(server)
        try:
            server.stop(wait=False)
        except Exception:  # noqa: BLE001 - shutting down anyway; never turn a stop into a traceback
            pass
        # the dashboard's helper pool first, while multiprocessing's resource tracker still runs:
        # left to interpreter exit, its semaphores were unregistered with a tracker already
        # stopped below, and a relaunched tracker printed a KeyError for each
        ui_app = sys.modules.get("pendabsorb.ui.app")
        if ui_app is not None:
            ui_app.shutdown_helpers()
        _terminate_tree(os.getpid())
    if tid is not None:
        # a worker leaves at once: interpreter finalisation of the whole numba/panel stack takes
        # seconds, and the parent (and `docker stop`) should not wait for it
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
    return 0


def _auth_kwargs(opts: ServeOptions) -> dict:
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


def _get_server(get_server, opts: ServeOptions, app_path: str, secret: str, gauge: SessionGauge):
    probe = ReadinessProbe()
    auth = _auth_kwargs(opts)
    # XSRF cookies (Tornado checks the token of every form POST): the page posts nothing, the basic-auth
    # login form here carries the token; Panel's OAuth "password" provider posts a form without one
    xsrf = auth.get("oauth_provider") != "password"
    patterns = [
        (FULL_PATH, _make_full_handler(), dict(opts=opts, gauge=gauge)),
        (r"/readiness", _make_readiness_handler(), dict(probe=probe)),
        (r"/components/(.*)", _make_components_handler(), {}),
    ]
    server = get_server(
        {"/": app_path},
        port=opts.port,
        address=opts.address,
        websocket_origin=list(opts.allow_websocket_origin) or None,
        show=False,
        start=False,
        title=opts.title,
        liveness=True,
        num_procs=opts.num_procs,
        check_unused_sessions_milliseconds=opts.check_unused_sessions_ms,
        unused_session_lifetime_milliseconds=opts.unused_session_lifetime_ms,
        session_token_expiration=opts.session_token_expiration_s,
        websocket_max_message_size=opts.websocket_max_message_size,
        use_xheaders=opts.use_xheaders,
        secret_key=secret.encode(),
        sign_sessions=True,
        generate_session_ids=True,
        xsrf_cookies=xsrf,
        # the login form's _xsrf cookie: SameSite here, Secure per request over TLS (LabLoginHandler)
        xsrf_cookie_kwargs={"samesite": "Lax"},
        extra_patterns=patterns,
        **auth,
    )
    server._tornado.transforms.append(_make_header_transform(opts))
    return server


def describe(opts: ServeOptions) -> dict:
    """The effective configuration (for ``--dry-run`` and tests)."""
    d = {f_.name: getattr(opts, f_.name) for f_ in fields(opts)}
    d["allow_websocket_origin"] = list(opts.allow_websocket_origin)
    d["frame_ancestors"] = list(opts.frame_ancestors)
    return d


__all__ = ["FULL_PATH", "ServeOptions", "SessionGauge", "describe", "die_with_parent", "find_app", "options_from_env",
           "replace", "serve"]
