"""The session gate: live sessions counted across worker processes, and the "lab is full" page.

A page load beyond ``--max-sessions`` is redirected to :data:`FULL_PATH` (HTTP 503 with
``Retry-After``) before any session is built (docs/class-server.md, "The server").
"""

from __future__ import annotations

import ctypes
import html

from .memory import MemoryPolicy
from .options import ServeOptions

FULL_PATH = "/full"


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


def make_full_handler():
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


def install_session_gate(opts: ServeOptions, gauge: SessionGauge, memory: MemoryPolicy) -> None:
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
        memory.session_created()

    def destroyed(session_context):
        gauge.destroyed(getattr(session_context, "id", None))
        memory.session_destroyed()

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
