"""Document callbacks that let go of what they carry once they have run.

Bokeh wraps every one-shot callback (``add_next_tick_callback``, ``add_timeout_callback``) in a
closure that refers back to its own callback object, so each callback object is a reference
cycle, freed only by a garbage collection reaching it.  Whatever the callable refers to waits
with it -- here a chunk of a run's arrays, or the job and its suspended generator.  Under load
(bench/load.py, N = 20, ~10 moves a second per server process) that garbage piled up between
full collections and made a ~60 MB saw-tooth in each process's heap.  :class:`Once` drops its
callable and arguments when called, so what stays in the cycle is a few hundred bytes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class Once:
    """``Once(fn, *args)()`` calls ``fn(*args)`` the first time, then forgets ``fn`` and ``args``.

    A second call does nothing and returns ``None`` (Bokeh never makes one: the callbacks are
    one-shot; a cancelled one is never called, and its payload is kept until Bokeh drops it).
    """

    __slots__ = ("_fn", "_args")

    def __init__(self, fn: Callable[..., Any], *args: Any):
        self._fn, self._args = fn, args

    def __call__(self) -> Any:
        fn, args = self._fn, self._args
        self._fn = self._args = None
        if fn is None:
            return None
        return fn(*args)
