"""Where a session's work runs: its worker thread, the service's helper processes, the event loop.

Heavy work (later chunks of a run) must not block the event loop, or the next keypress would
wait behind it: it runs in the session's one worker thread, and its result is applied on the
event loop (``doc.add_next_tick_callback``, the one Document method safe to call from another
thread).  Work that would hold the GIL for seconds (resonance curves, equations) goes to the
service's helper processes (:mod:`pendabsorb.service.workers`).  In sync mode (tests, no
server) everything runs inline.
"""

from __future__ import annotations

import asyncio
import time
from concurrent.futures import ThreadPoolExecutor

from panel.io.state import set_curdoc

from ..service import workers
from .bokeh.pull import before_pull
from .ticks import Once

# seconds of further chunks the page may wait for after its first (first_chunks)
FIRST_PAGE_BUDGET = 0.15


def next_chunk(job):
    """The next chunk of ``job``, or None when it has ended."""
    try:
        return next(job)
    except StopIteration:
        return None


def first_chunks(job, budget: float = FIRST_PAGE_BUDGET) -> list:
    """The first chunk of ``job``, then further chunks while ``budget`` seconds allow.

    The page's default run is done in three chunks (~10 ms after the first); a long run from a
    shared link still shows its first samples at once, and streams the rest after the pull.
    A failure ends the list, as it ends the run.
    """
    out, t0 = [], None
    while True:
        try:
            chunk = next_chunk(job)
        except Exception as exc:  # shown in the page like any failed run
            chunk = exc
        out.append(chunk)
        if chunk is None or isinstance(chunk, Exception) or chunk.done:
            return out
        t0 = time.perf_counter() if t0 is None else t0
        if time.perf_counter() - t0 > budget:
            return out


class Runner:
    """One session's worker thread and helper jobs.

    Parameters
    ----------
    doc : bokeh.document.Document or None
    sync : bool
        Run everything inline (no worker thread).
    on_failure : callable
        ``on_failure(exc)`` when applying a result raised: the page reports it and keeps its plots.
    """

    def __init__(self, doc, sync: bool, on_failure):
        self.doc, self.sync, self._on_failure = doc, sync, on_failure
        self.closed = False
        self.tasks: set = set()  # helper jobs in flight (cancelled when the session closes)
        self.executor = None if sync else ThreadPoolExecutor(max_workers=1, thread_name_prefix="pendabsorb-session")

    def apply_in_doc(self, apply, out) -> None:
        # the apply functions batch their own changes under pn.io.hold (one PATCH-DOC message each);
        # not here: a chunk's message must leave before the next chunk starts in the worker thread
        with set_curdoc(self.doc):
            try:
                apply(out)
            except Exception as exc:  # never leave the page dead: report and keep the last plots
                self._on_failure(exc)

    def post(self, apply, out) -> None:
        """``apply(out)`` on the event loop (from any thread); dropped once the session is closed."""
        if self.closed:
            return
        try:
            self.doc.add_next_tick_callback(Once(self.apply_in_doc, apply, out))
        except Exception:  # the session went away meanwhile: nothing to show it on
            pass

    def background(self, work, apply) -> None:
        """Run ``work()`` in the session's worker thread, then ``apply(result)`` on the event loop
        (a failure is delivered like a result: never a silently dead worker and a busy page)."""
        def run():
            try:
                return work()
            except Exception as exc:  # handed to apply, shown in the page
                return exc

        if self.sync:
            apply(run())
            return
        self.executor.submit(lambda: self.post(apply, run()))

    def in_helper(self, fn, arg, apply):
        """Run ``fn(arg)`` in a helper *process* of the service, then ``apply(result)`` on the event
        loop (inline when sync).  Returns the :class:`~pendabsorb.service.workers.HelperTask`."""
        if self.sync:
            try:
                out = fn(arg)
            except Exception as exc:
                out = exc
            apply(out)
            return None
        sent = []

        def done(out):
            self.tasks.difference_update(sent)
            self.post(apply, out)

        task = workers.submit(fn, arg, done)
        sent.append(task)
        self.tasks.add(task)
        return task

    async def first_run_locked(self, job, step) -> None:
        """Compute the page's first run in the worker thread and apply it, holding the document.

        ``step(job, chunk, first=, follow=)`` applies one chunk (and schedules the next if
        ``follow``).  A coroutine run as a next-tick callback: Bokeh's server session holds the
        document lock for the whole coroutine, and the browser's document pull waits for that
        lock.  Scheduled while the session is created, so it takes the lock long before any
        browser can ask.  A process's first run pays for numba loading its cached kernels
        (0.35-0.6 s), which now overlaps the browser fetching and starting BokehJS instead of
        delaying the page's HTML; and the browser pulls the whole run (or as much as
        :data:`FIRST_PAGE_BUDGET` allows), not its first chunk followed by patches that make it
        lay the page out again while it is drawing it (bench/coldstart.py).
        """
        # one turn of the event loop first, so the page's HTML is written before the thread
        # competes for the GIL with it
        await asyncio.sleep(0)
        try:
            chunks = await asyncio.wrap_future(self.executor.submit(first_chunks, job))
        except asyncio.CancelledError:  # the session was closed before its page was pulled
            return
        if self.closed:
            return
        # the spinner only if the run goes on after the pull: a spinner started and stopped in one
        # go sometimes reached the pulled document still spinning (Panel's update of it came late)
        whole = getattr(chunks[-1], "done", False)  # a failure or a stale end is not a whole run
        with set_curdoc(self.doc), before_pull(self.doc):
            for i, chunk in enumerate(chunks):
                step(job, chunk, first=i == 0 and not whole, follow=i == len(chunks) - 1)

    def shutdown(self) -> None:
        """Stop the worker thread and drop this session's helper jobs (the pool is the server's)."""
        self.closed = True
        if self.executor is not None:
            self.executor.shutdown(wait=False, cancel_futures=True)
        for task in list(self.tasks):
            task.cancel()
