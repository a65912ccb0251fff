"""The helper processes of a server process: one shared pool, killed with its parent.

Resonance curves (continuation, seconds of pure Python at worst) would hold the GIL against the
event loop if run in a thread, so every keypress would wait behind them; a helper *process* has
its own interpreter.  One pool serves every session of a server process: the jobs are pure
functions of a hashable request, so nothing mutable is shared, and a classroom of sessions costs
a couple of interpreters instead of one spawned interpreter (~150 MB) per session
(docs/class-server.md).

* :func:`submit` runs ``fn(arg)`` in the pool and hands the result (or the exception) to a
  callback; a job whose helper died (:class:`BrokenProcessPool`: killed, out of memory -- perhaps
  under another session's job) is sent once more to a fresh pool before anything is reported.
* :func:`die_with_parent` is the pool's initializer: a server killed outright (``kill -9``, the
  OOM killer) runs none of its clean-up, and its helpers must not outlive it.
* :func:`shutdown_helpers` stops the pool (server shutdown; also registered with :mod:`atexit`).

This module imports the standard library only.
"""

from __future__ import annotations

import atexit
import ctypes
import multiprocessing as mp
import os
import pickle
import signal
import threading
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

__all__ = ["HelperTask", "die_with_parent", "helper_count", "set_pdeathsig", "shutdown_helpers", "submit"]

_POOL: ProcessPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def helper_count() -> int:
    """Helper processes of the pool: ``PENDABSORB_HELPER_PROCS`` (default 1), clipped to [1, 8]."""
    try:
        n = int(os.environ.get("PENDABSORB_HELPER_PROCS", "1"))
    except ValueError:
        n = 1
    return min(max(n, 1), 8)


def set_pdeathsig(sig: int = signal.SIGTERM) -> bool:
    """Ask Linux to send this process ``sig`` when its parent dies; whether it could (Linux only)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, sig)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return False
    return True


def die_with_parent(parent_pid: int) -> None:
    """In a helper process (the pool's initializer): be killed when ``parent_pid`` dies.

    A server killed outright (the OOM killer, ``kill -9``) runs none of its clean-up, and its
    helper (~150 MB) and multiprocessing's resource tracker were left running for good, adopted
    by init (seen: two such pairs still alive 80 min later).  Exits at once if the parent is
    already gone.
    """
    if set_pdeathsig(signal.SIGKILL) and os.getppid() != parent_pid:
        os._exit(0)


def _helper_call(fn, arg):
    """``fn(arg)`` in a helper process, failing only with an exception that survives pickling.

    An exception the parent cannot unpickle (one whose ``__init__`` takes other arguments than
    its message) marked the whole pool broken, and every session's job in flight failed with it;
    such an exception travels as a ``RuntimeError`` carrying its type and text instead.
    """
    try:
        return fn(arg)
    except Exception as exc:
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:
            raise RuntimeError(f"{type(exc).__name__}: {str(exc)[:500]}") from None
        raise


def _pool_submit(fn, arg) -> Future:
    """Submit ``fn(arg)`` to the shared pool (a fresh pool if the last one broke)."""
    global _POOL
    with _POOL_LOCK:
        for _attempt in (0, 1):
            if _POOL is None:
                _POOL = ProcessPoolExecutor(max_workers=helper_count(), mp_context=mp.get_context("spawn"),
                                            initializer=die_with_parent, initargs=(os.getpid(),))
            try:
                return _POOL.submit(_helper_call, fn, arg)
            except BrokenProcessPool:  # a helper died (killed, OOM): start a fresh pool once
                _POOL = None
        raise RuntimeError("helper processes unavailable")


class HelperTask:
    """One job in the helper pool: ``on_done(result or exception)`` once it ends, unless cancelled.

    Parameters
    ----------
    fn : callable
        A module-level (picklable) function of one argument.
    arg : object
        Its (picklable) argument.
    on_done : callable
        Called with the return value, or with the exception the job raised, in the pool's
        callback thread (hand it to the event loop from there).  Not called for a cancelled job.
    """

    def __init__(self, fn: Callable, arg, on_done: Callable[[object], None]):
        self._fn, self._arg, self._on_done = fn, arg, on_done
        self._cancelled = False
        self.retried = False
        self.future: Future = None
        self._send()

    def _send(self) -> None:
        # the future is recorded before its callback is attached: a job already finished calls
        # back at once, and a re-send from there must not be overwritten by this one
        self.future = _pool_submit(self._fn, self._arg)
        self.future.add_done_callback(self._done)

    def _done(self, f: Future) -> None:
        if f.cancelled() or self._cancelled:
            return
        try:
            out = f.result()
        except BrokenProcessPool as exc:
            # a helper died under some job (perhaps another session's): this job is not to blame,
            # so it goes once more to a fresh pool before anything is shown
            out = exc
            if not self.retried:
                self.retried = True
                try:
                    self._send()
                    return
                except Exception as again:  # no pool can be started: reported as the outcome
                    out = again
        except Exception as exc:
            out = exc
        self._on_done(out)

    def cancel(self) -> bool:
        """Drop the job: a job not yet started never runs; a running one is not reported."""
        self._cancelled = True
        return self.future.cancel()

    def cancelled(self) -> bool:
        return self._cancelled

    def done(self) -> bool:
        return self._cancelled or self.future.done()


def submit(fn: Callable, arg, on_done: Callable[[object], None]) -> HelperTask:
    """Run ``fn(arg)`` in the shared helper pool; ``on_done(result or exception)`` when it ends.

    Raises
    ------
    RuntimeError
        When no helper process can be started.
    """
    return HelperTask(fn, arg, on_done)


def shutdown_helpers() -> None:
    """Stop the shared helper processes (server shutdown); queued jobs are cancelled."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is not None:
            _POOL.shutdown(wait=False, cancel_futures=True)
            _POOL = None


atexit.register(shutdown_helpers)
