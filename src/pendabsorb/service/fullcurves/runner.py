"""Where a session's full-equation work runs: curve jobs on two threads, sections in the helper pool.

A curve job reports every point to its caller as it finishes and checks for Cancel between two
points: it runs on one of the session's two threads (a helper process would need a queue and a
shared flag for both).  A section is one pure computation with no progress to report: it goes
to the server's one helper pool (:mod:`pendabsorb.service.workers`), off the server's own
process.  With ``sync`` (tests without a server) everything runs inline, in order.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

from .. import workers
from .curve import FullCurveJob, FullCurveResult, compare
from .section import section


def _section_of(args: tuple):
    """:func:`section` of one tuple (what the helper pool sends)."""
    return section(*args)


class Runner:
    """Runs a session's curve jobs, comparisons and sections.

    Parameters
    ----------
    sync : bool
        Run each call in the caller's thread, in order.
    """

    def __init__(self, sync: bool = False):
        self.sync = bool(sync)
        self._pool = None if self.sync else ThreadPoolExecutor(max_workers=2, thread_name_prefix="pendabsorb-full")
        self._section_task = None
        self._closed = False

    def _spawn(self, fn, *args) -> None:
        if self._closed:
            return
        if self.sync:
            fn(*args)
        else:
            self._pool.submit(fn, *args)

    def start(self, job: FullCurveJob, on_done=None) -> FullCurveJob:
        """Run ``job``; then ``on_done(job)``, its :attr:`FullCurveJob.result` set (worker thread)."""
        self._spawn(self._run, job, on_done)
        return job

    @staticmethod
    def _run(job: FullCurveJob, on_done) -> None:
        job.run()
        if on_done is not None:
            on_done(job)

    def compare(self, result: FullCurveResult, curve_of, on_done) -> None:
        """``on_done(compare(result, curve_of()))`` off the caller's thread."""
        self._spawn(lambda: on_done(compare(result, curve_of())))

    def section(self, on_done, *args) -> None:
        """``on_done(section(*args))``, or ``on_done(exception)``; a section not started yet is
        superseded by this one (pool callback thread, or inline when ``sync``)."""
        if self._closed:
            return
        if self.sync:
            try:
                out = section(*args)
            except Exception as exc:  # noqa: BLE001 - shown in the card
                out = exc
            on_done(out)
            return
        if self._section_task is not None:
            self._section_task.cancel()
        try:
            self._section_task = workers.submit(_section_of, args, on_done)
        except RuntimeError as exc:  # no helper pool could start: said in the card
            on_done(exc)

    def shutdown(self) -> None:
        """No new work; work not started is dropped (the session closed)."""
        self._closed = True
        if self._section_task is not None:
            self._section_task.cancel()
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
