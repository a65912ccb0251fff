"""Process control of the lab server through Linux's /proc and prctl: stopping every worker and helper.

With ``--num-procs N`` Tornado forks N workers and restarts any that die by a signal; the parent
forwards SIGTERM/SIGINT/SIGHUP, the workers exit with status 0 (so they are not restarted), and
each worker asks the kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``, through
:func:`pendabsorb.service.workers.set_pdeathsig`, which the helper pool uses too), so even a
``kill -9`` of the parent leaves no worker behind (docs/class-server.md, "The server").
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

from .gate import SessionGauge


def children_of(pid: int) -> list[int]:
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


def descendants_of(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        kids = children_of(todo.pop())
        out += kids
        todo += kids
    return out


def terminate_tree(pid: int, grace_s: float = 3.0) -> None:
    """SIGTERM every process below ``pid`` (the app's helper processes, their resource trackers),
    then SIGKILL whatever is still there after ``grace_s``."""
    import time

    tree = descendants_of(pid)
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


def set_subreaper() -> None:
    """Adopt orphaned descendants (a dead worker's helper processes), so the parent can stop them."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(36, 1)  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        pass


def install_parent_signals(gauge: SessionGauge, parent_pid: int, grace_s: float = 25.0) -> None:
    """Parent of forked workers: forward SIGTERM/SIGINT/SIGHUP, SIGKILL stragglers after ``grace_s``."""

    def forward(signum, frame):
        if os.getpid() != parent_pid:  # a worker inherited this before its own handlers were set
            raise SystemExit(0)
        gauge.stopping.value = 1
        for pid in children_of(parent_pid):
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        signal.signal(signal.SIGALRM, straggle)
        signal.alarm(max(1, int(grace_s)))

    def straggle(signum, frame):
        for pid in descendants_of(parent_pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        os._exit(1)

    for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(s, forward)


def install_worker_signals(server) -> None:
    """Worker (or single process): stop the IOLoop on SIGTERM/SIGINT/SIGHUP and exit with status 0."""
    loop = server.io_loop.asyncio_loop

    def stop(signum, frame):
        loop.call_soon_threadsafe(server.io_loop.stop)

    for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(s, stop)


# this process's clean-ups asked for by the app it serves (the dashboard's helper pool), run by
# the server when it stops, before the processes below it are ended (run_stop_hooks)
_STOP_HOOKS: list = []


def at_stop(fn) -> None:
    """Have ``fn()`` called once when this server process stops, before its child processes are ended.

    The app file runs in each session, so registering the same function again adds nothing.  What
    it stops must go first: the dashboard's helper pool, while multiprocessing's resource tracker
    still runs (left to interpreter exit, its semaphores were unregistered with a tracker already
    stopped by :func:`terminate_tree`, and a relaunched tracker printed a KeyError for each).
    """
    if fn not in _STOP_HOOKS:
        _STOP_HOOKS.append(fn)


def run_stop_hooks() -> None:
    """Call every :func:`at_stop` function, newest first; one that fails does not stop the others."""
    while _STOP_HOOKS:
        fn = _STOP_HOOKS.pop()
        try:
            fn()
        except Exception as exc:  # noqa: BLE001 - shutting down regardless
            print(f"pendabsorb serve: a clean-up at stop failed: {type(exc).__name__}: {exc}", file=sys.stderr)
