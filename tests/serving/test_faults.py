"""Faults: stopping a multi-process server, killing its parent, a session dropped mid-work.

A Dask worker killed mid-sweep is tested next to the sweeps themselves
(``tests/service/test_distributed.py``, owned with ``src/pendabsorb/distributed.py``).
"""

import signal
import sys
import time
from pathlib import Path

import pytest
from fixtures import serving


def _wait_gone(pids, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        left = [p for p in pids if serving.alive(p)]
        if not left:
            return []
        time.sleep(0.1)
    return left


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_stopping_a_two_process_server_stops_every_worker(sig):
    with serving.Server("--num-procs", "2") as s:
        workers = s.workers()
        assert len(workers) == 2, s.output()
        # both workers serve (the kernel spreads connections; liveness answers from either)
        for _ in range(4):
            assert serving.get(s.url + "liveness")[0] == 200
        rc = s.stop(sig)
        assert rc == 0, s.output()
        assert _wait_gone(workers) == [], s.output()
        assert "restarting" not in s.output()  # Tornado did not respawn a worker while we stopped


def test_killing_the_parent_leaves_no_worker_behind():
    with serving.Server("--num-procs", "2") as s:
        workers = s.workers()
        assert len(workers) == 2
        s.proc.kill()  # SIGKILL: no handler runs in the parent; PR_SET_PDEATHSIG must fire
        s.proc.wait(10)
        assert _wait_gone(workers) == [], s.output()


def test_a_dead_worker_is_replaced_and_the_server_keeps_answering():
    with serving.Server("--num-procs", "2") as s:
        victim = s.workers()[0]
        import os

        os.kill(victim, signal.SIGKILL)
        assert _wait_gone([victim]) == []
        end = time.monotonic() + 30
        while time.monotonic() < end and len(s.workers()) < 2:
            time.sleep(0.2)
        assert len(s.workers()) == 2, s.output()
        assert serving.wait_liveness(s.url, timeout=20)
        assert s.stop() == 0


def test_session_dropped_mid_computation_leaves_no_running_work(tmp_path):
    """The fixture app starts 60 s of cancellable work per session and cancels it in
    ``pn.state.on_session_destroyed``; the server must destroy the session soon after its
    websocket closes (idle cleanup), and the work must stop with it."""
    from fixtures import bkclient

    jobfile = tmp_path / "jobs"
    with serving.Server("--unused-session-lifetime", "500", "--check-unused-sessions", "200",
                        env={"PENDABSORB_TEST_JOBFILE": str(jobfile)}) as s:
        page = serving.get(s.url + "?work=60")[2]
        sess = bkclient.open_session(s.url, serving.session_token(page))
        end = time.monotonic() + 20
        while time.monotonic() < end and not (jobfile.exists() and jobfile.read_text() == "1"):
            time.sleep(0.05)
        assert jobfile.read_text() == "1", s.output()  # work is running for this session
        sess.close()  # the student closes the tab mid-computation
        end = time.monotonic() + 20
        while time.monotonic() < end and jobfile.read_text() != "0":
            time.sleep(0.1)
        assert jobfile.read_text() == "0", s.output()


def _helpers(root: int) -> list[int]:
    """Processes below ``root`` that do work: multiprocessing's per-process resource tracker is
    an idle singleton that lives as long as its worker, so it is not counted."""
    out = []
    for pid in serving.descendants(root):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if "resource_tracker" not in cmd:
            out.append(pid)
    return out


def _cpu_ticks(pids) -> int:
    """utime + stime (clock ticks) summed over ``pids`` still alive."""
    total = 0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])
    return total


@pytest.mark.slow
def test_dashboard_sessions_leave_no_work_or_process_behind():
    """The dashboard runs long work in a per-session thread and a pool of helper processes shared
    by the server's sessions.  (1) A student closes the tab mid-run: once the session is destroyed
    (idle cleanup) nothing works for it any more -- the helpers fall idle (no CPU over 2 s).
    (2) The server is stopped with a session open: every process below it is gone, helpers and
    multiprocessing resource trackers included.  The server serves its default app, the package's
    entry point (pendabsorb.serving.app), which hands the helper pool's shutdown to the stop."""
    # a raw websocket joins the session as a browser does, without deserializing the page's own
    # Bokeh models on this side (the dashboard defines some; only the server needs them)
    with serving.Server("--num-procs", "2", "--unused-session-lifetime", "500", "--check-unused-sessions", "200",
                        app=None) as s:
        workers = s.workers()
        page = serving.get(s.url + "?t_end=1000&points=20000", timeout=120)[2]
        sess = serving.RawSocket(s.url, serving.session_token(page), timeout=120)
        end = time.monotonic() + 60
        while time.monotonic() < end and not [h for w in workers for h in _helpers(w)]:
            time.sleep(0.2)
        helpers = [h for w in workers for h in _helpers(w)]
        assert helpers, "the dashboard started no helper process"
        sess.close()  # mid-computation
        end = time.monotonic() + 40
        while True:  # queued work is cancelled; a job already running is one bounded request
            before = _cpu_ticks(helpers)
            time.sleep(2.0)
            busy = _cpu_ticks(helpers) - before
            if busy == 0 or time.monotonic() > end:
                break
        assert busy == 0, f"helpers still working after the session closed ({busy} ticks in 2 s)\n{s.output()}"

        page = serving.get(s.url, timeout=120)[2]
        sess = serving.RawSocket(s.url, serving.session_token(page), timeout=120)
        end = time.monotonic() + 60
        while time.monotonic() < end and not [h for w in workers for h in _helpers(w)]:
            time.sleep(0.2)
        # one shared helper per server process (PENDABSORB_HELPER_PROCS=1), however many sessions came
        assert all(len(_helpers(w)) <= 1 for w in workers), [_helpers(w) for w in workers]
        tree = serving.descendants(s.proc.pid)
        try:
            assert s.stop() == 0, s.output()
        finally:
            sess.close()
        assert _wait_gone(tree) == [], s.output()


# ---- health: /readiness, and no writable numba cache anywhere ------------------------------------
def test_readiness_fails_while_pages_cannot_be_built_and_liveness_stays_cheap():
    import json

    with serving.Server(env={"PENDABSORB_TEST_BROKEN_APP": "1"}) as s:
        assert serving.get(s.url + "liveness")[0] == 200  # the process answers...
        st, _, body = serving.get(s.url + "readiness", timeout=60)
        assert st == 503, body  # ...but it cannot serve a page
        doc = json.loads(body)
        assert doc["ready"] is False and "told to fail" in doc["reason"]
    # a server that can build its pages is ready: tests/serving/test_security.py (and the numba test below)


def _ro_prefix(dirs):
    """``unshare -m sh -c SETUP ro DIR... --`` then the command: DIRs are read-only for it alone."""
    setup = ('for d in "$@"; do [ "$d" = -- ] && break; mount --bind "$d" "$d"; mount -o remount,bind,ro "$d"; '
             'done; while [ "$1" != -- ]; do shift; done; shift; exec "$@"')
    return ["unshare", "-m", "sh", "-c", setup, "ro", *map(str, dirs), "--"]


def _need_namespaces():
    import shutil
    import subprocess

    if shutil.which("unshare") is None:
        pytest.skip("unshare(1) is not available")
    if subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode != 0:
        pytest.skip("no mount namespaces here (unshare -m needs privileges)")


def test_no_writable_numba_cache_anywhere_falls_back_to_a_private_one(tmp_path):
    """Read-only HOME, NUMBA_CACHE_DIR and package directories: `simulate` died with "cannot cache
    function 'rhs_printed_like': no locator available" and every dashboard page was blank; now the
    kernels go to a private temporary cache (seeded from the read-only ones, so nothing recompiles),
    one log line says so, and the server is ready."""
    import os
    import subprocess

    import pendabsorb

    _need_namespaces()
    home, cache = tmp_path / "home", tmp_path / "numba"
    home.mkdir()
    cache.mkdir()
    pkg = Path(pendabsorb.__file__).resolve().parent
    ro = _ro_prefix([home, cache, pkg])
    env = dict(os.environ, HOME=str(home), NUMBA_CACHE_DIR=str(cache), XDG_CACHE_HOME=str(home / ".cache"))
    env.pop("PENDABSORB_NUMBA_FALLBACK", None)
    r = subprocess.run(ro + [sys.executable, "-m", "pendabsorb.cli", "simulate", "--t-end", "1", "--points", "3"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert len(r.stdout.strip().splitlines()) == 4
    notes = [line for line in r.stderr.splitlines() if "numba cache" in line]
    assert len(notes) == 1 and "temporary" in notes[0] and "Traceback" not in r.stderr, r.stderr
    # the same for the server: ready, one line, no traceback
    with serving.Server(env={"HOME": str(home), "NUMBA_CACHE_DIR": str(cache), "XDG_CACHE_HOME": str(home / ".cache")},
                        wrap=ro) as s:
        st, _, body = serving.get(s.url + "readiness", timeout=120)
        assert st == 200, body + s.output()[-2000:]
        assert s.output().count("no writable numba cache") == 1 and "Traceback" not in s.output()


def test_sigterm_under_load_stops_cleanly(tmp_path):
    """Two workers, three sessions computing and requests in flight: SIGTERM stops everything with
    status 0, no traceback, no worker restarted, nothing left running."""
    import threading

    jobfile = tmp_path / "jobs"
    with serving.Server("--num-procs", "2", env={"PENDABSORB_TEST_JOBFILE": str(jobfile)}) as s:
        sessions = []
        for _ in range(3):
            page = serving.get(s.url + "?work=60")[2]
            sessions.append(serving.RawSocket(s.url, serving.session_token(page)))
        stop = threading.Event()
        answered = []

        def hammer():
            while not stop.is_set():
                try:
                    answered.append(serving.get(s.url + "liveness", timeout=2)[0])
                except OSError:
                    pass

        threads = [threading.Thread(target=hammer, daemon=True) for _ in range(2)]
        for t in threads:
            t.start()
        time.sleep(1.0)
        tree = serving.descendants(s.proc.pid)
        try:
            rc = s.stop(signal.SIGTERM, timeout=40)
        finally:
            stop.set()
            for t in threads:
                t.join(5)
            for sess in sessions:
                try:
                    sess.close()
                except Exception:  # noqa: BLE001 - the server is gone: closing is best effort
                    pass
        assert rc == 0, s.output()[-3000:]
        assert answered and set(answered) <= {200}
        assert _wait_gone(tree) == [], s.output()[-3000:]
        out = s.output()
        assert "Traceback" not in out and "restarting" not in out, out[-3000:]
