"""The server's memory policy: how often the cyclic collector runs, and giving memory back.

A class's sessions hold a few million long-lived objects (Bokeh models, Panel/param objects);
the policy keeps the collector from re-scanning them (:func:`collect_less`,
:meth:`MemoryPolicy.freeze`) and hands freed heap back to the OS while the class works and after
it leaves (:meth:`MemoryPolicy.trim_in_background`, :meth:`MemoryPolicy.session_destroyed`).
The figures quoted below are measured by bench/load.py and bench/coldstart.py
(docs/benchmarks.md; docs/class-server.md, "Sizing, memory and start-up").
"""

from __future__ import annotations

import ctypes
import gc
import os
import threading
from collections.abc import Callable

# young-generation threshold of the cyclic collector for the server (CPython's default is 700)
GC_THRESHOLD = (50_000, 20, 20)
TRIM_GROWTH = 32 << 20  # bytes of RSS growth since the last trim that call for the next one


def rss_bytes() -> int:
    """This process's resident set size (Linux ``/proc``; 0 where unavailable)."""
    try:
        with open("/proc/self/statm", "rb") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def malloc_trim() -> None:
    """Hand the heap's free pages back to the OS (glibc; a no-op elsewhere)."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def collect_less() -> None:
    """Let the cyclic collector run ~70x less often in the server (``gc.set_threshold``).

    Starting allocates about a million objects (Panel, Bokeh and numba's imports, then the first
    session's ~300 Bokeh models and their Panel/param twins), nearly all alive for good.  At the
    default threshold, importing the dashboard and building its first two sessions ran ~290
    young and 2 full collections, 0.21-0.25 s spent re-scanning objects that never die (0.03 s
    now); bench/coldstart.py, 6 interleaved rounds: the page's HTML 0.14 s and its first paint
    0.09 s sooner.  Each collection now looks at up to 50 000 young objects (a few ms); what open
    sessions build is still frozen out of full collections (:meth:`MemoryPolicy.freeze`).
    ``PENDABSORB_GC_DEFAULT=1`` keeps CPython's defaults.
    """
    if os.environ.get("PENDABSORB_GC_DEFAULT", "").strip() not in ("", "0"):
        return
    gc.set_threshold(*GC_THRESHOLD)


class MemoryPolicy:
    """One server process's memory policy, told of every session created and destroyed.

    Parameters
    ----------
    interval_s : float
        Period (s) of the freeze tick, started by the first session on the running Tornado loop.
    trim_delay_s : float
        Delay (s) of the collection and trim after the last of the sessions closing one after the other.
    growth : int
        Bytes of RSS growth since the last trim that call for the next one while sessions are open.
    rss, trim : callable
        How RSS is read and the heap trimmed (:func:`rss_bytes`, :func:`malloc_trim`; tests pass stand-ins).
    """

    def __init__(self, interval_s: float = 5.0, trim_delay_s: float = 2.0, growth: int = TRIM_GROWTH,
                 rss: Callable[[], int] = rss_bytes, trim: Callable[[], None] = malloc_trim):
        self.interval_s, self.trim_delay_s, self.growth = interval_s, trim_delay_s, growth
        self._rss, self._trim = rss, trim
        self.timer = None  # the freeze tick (a PeriodicCallback), once a session was built
        self.dirty = False  # sessions were built since the last freeze
        self.pending = None  # the collection and trim scheduled after closes (a loop timeout)
        self.open = 0  # sessions open in this process
        self.trimming = False  # a background trim is running
        self.trimmed_rss = 0  # RSS (bytes) after the last background trim

    def trim_in_background(self) -> None:
        """``malloc_trim`` in a short-lived thread, at most one at a time, once RSS grew by ``growth``.

        While a class works, every slider move allocates and frees ~1 MB of arrays and messages per
        session in the session's worker thread and the event loop; glibc keeps the freed pages in its
        per-thread arenas, so RSS can climb above what the sessions hold. (Most of the climb
        bench/load.py once saw -- 19.7-21.7 MB per session at the peak against 12.4 settled -- was live
        garbage, reference cycles holding each move's arrays, now gone: see service.Job and ui.ticks;
        the peak is ~11 MB per session.) ctypes releases the GIL for the call, so the event loop keeps
        running meanwhile; a trim takes ~25 ms when there is heap to give back. It trims only once RSS
        grew by ``growth`` since the last trim: a trim holds each arena's lock while it returns
        pages, which the next allocations fault in again. The tick stays at 5 s: a 1 s tick gave
        18.6-20.3 MB per session but p95 289-951 ms, 5 s 19.5-20.8 MB and p95 184-299 ms (bench/load.py,
        N = 20, interleaved with the machine's slow and fast hours).
        """
        if self.trimming or self._rss() < self.trimmed_rss + self.growth:
            return
        self.trimming = True

        def run():
            try:
                self._trim()
            finally:
                self.trimmed_rss = self._rss()
                self.trimming = False

        threading.Thread(target=run, name="pendabsorb-malloc-trim", daemon=True).start()

    def freeze(self) -> None:
        """Move every object alive now out of the cyclic collector's reach (``gc.freeze``).

        A server holding a class's sessions has a few million tracked objects, nearly all of them
        long-lived Bokeh models and Panel/param objects of open sessions.  CPython's automatic full
        collections scan them all: bench/load.py (N = 20) logged full collections every 1-2 s of
        150-800 ms each -- the event loop stops, and every student's update waits behind it (they were
        the p95 and max latency).  Frozen objects are skipped by automatic collections; they are
        still freed by reference counting, and cyclic garbage among them is collected when sessions
        close (:meth:`session_destroyed` unfreezes, collects and freezes again).
        """
        if self.dirty:
            self.dirty = False
            gc.freeze()
        if self.open > 0:
            self.trim_in_background()

    def session_created(self) -> None:
        """A session was created: freeze what it built at the next tick of the per-process timer (which
        also trims the heap while sessions are open and RSS has grown, :meth:`trim_in_background`)."""
        self.dirty = True
        self.open += 1
        if self.timer is not None:
            return
        try:
            from tornado.ioloop import IOLoop, PeriodicCallback

            IOLoop.current()
        except RuntimeError:
            return
        self.timer = PeriodicCallback(self.freeze, self.interval_s * 1000.0)
        self.timer.start()

    def session_destroyed(self) -> None:
        """A session closed: collect garbage and hand freed heap back to the OS (glibc), soon.

        CPython frees a closed session's objects into malloc's arenas, which glibc keeps; without
        ``malloc_trim`` the server's RSS stays at its peak after a class leaves.  Debounced: one trim
        ``trim_delay_s`` after the last of the sessions closing one after the other.  The frozen
        generation (see :meth:`freeze`) is unfrozen for the collection, so closed sessions' cycles go too.
        """
        self.open = max(self.open - 1, 0)
        try:
            from tornado.ioloop import IOLoop

            loop = IOLoop.current()
        except RuntimeError:
            return
        # trailing debounce: each close pushes the trim back, so a class leaving over a minute costs
        # one full collection (a pause of ~0.5-0.9 s for everyone still working), not one per close
        if self.pending is not None:
            loop.remove_timeout(self.pending)

        def collect():
            self.pending = None
            gc.unfreeze()
            gc.collect()
            gc.freeze()
            self._trim()

        self.pending = loop.call_later(self.trim_delay_s, collect)

    def stop(self) -> None:
        """Stop the freeze tick (tests; a server stops with its process)."""
        if self.timer is not None:
            self.timer.stop()
            self.timer = None
