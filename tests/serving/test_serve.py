"""`pendabsorb serve`: options, environment, the session gate, idle cleanup, signed sessions.

Servers run as subprocesses on 127.0.0.1 with ``--port 0`` against a minimal fixture app
(tests/fixtures/serve_app.py), so these tests do not depend on the dashboard's code.
"""

import asyncio
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fixtures import serving

from pendabsorb.errors import ParameterError
from pendabsorb.serving import ServeOptions, SessionGauge, options_from_env


# ---- options and environment (no server) -----------------------------------------------------
def test_classroom_defaults():
    o = ServeOptions()
    assert o.address == "127.0.0.1" and o.loopback
    assert o.port == 5006 and o.num_procs == 1 and not o.show
    assert o.allow_websocket_origin == ()
    assert 1 <= o.max_sessions <= 200
    assert o.check_unused_sessions_ms <= o.unused_session_lifetime_ms
    assert o.warnings() == []


def test_environment_configures_and_flags_win():
    env = {"PENDABSORB_ADDRESS": "0.0.0.0", "PENDABSORB_PORT": "8080", "PENDABSORB_NUM_PROCS": "2",
           "PENDABSORB_MAX_SESSIONS": "25", "PENDABSORB_ALLOW_WEBSOCKET_ORIGIN": "lab.example.org, lab.example.org:443",
           "PENDABSORB_DASK_SCHEDULER": "tcp://scheduler:8786", "PENDABSORB_USE_XHEADERS": "yes"}
    o = options_from_env(env)
    assert (o.address, o.port, o.num_procs, o.max_sessions) == ("0.0.0.0", 8080, 2, 25)
    assert o.allow_websocket_origin == ("lab.example.org", "lab.example.org:443")
    assert o.dask_scheduler == "tcp://scheduler:8786" and o.use_xheaders
    o2 = options_from_env(env, port=9000, num_procs=None)
    assert o2.port == 9000 and o2.num_procs == 2


def test_open_address_without_origins_is_warned():
    assert any("allow-websocket-origin" in w for w in ServeOptions(address="0.0.0.0").warnings())
    assert any("any web site" in w for w in ServeOptions(allow_websocket_origin=("*",)).warnings())


@pytest.mark.parametrize("var, raw", [
    ("PENDABSORB_PORT", "http"), ("PENDABSORB_PORT", "70000"), ("PENDABSORB_NUM_PROCS", "0"),
    ("PENDABSORB_MAX_SESSIONS", "-3"), ("PENDABSORB_MAX_SESSIONS", "1e400"), ("PENDABSORB_DASK_SCHEDULER", "scheduler"),
    ("PENDABSORB_ALLOW_WEBSOCKET_ORIGIN", "https://lab.example.org/path"), ("PENDABSORB_USE_XHEADERS", "maybe"),
    ("PENDABSORB_ADDRESS", "not an address!"),
])
def test_bad_environment_names_the_variable(var, raw):
    with pytest.raises(ParameterError) as ei:
        options_from_env({var: raw})
    assert ei.value.name == var and var in str(ei.value)


def test_gauge_counts_each_session_once_across_workers_and_never_negative():
    g = SessionGauge(3, per_slot=4)
    g.bind(1)
    g.add(2)
    g.add(-5)
    assert g.total == 0
    # a page load on worker 1 reserves its place; its session's creation takes the reservation over
    assert g.reserve(cap=2)
    assert g.total == 1
    g.created("session-a")
    assert g.total == 1 and g.mine == 1
    # its websocket lands on worker 2, which builds its own copy of the same session: still one
    g.bind(2)
    assert g.counted("session-a")
    g.created("session-a")
    assert g.total == 1
    assert g.reserve(cap=2) and not g.reserve(cap=2)  # the second place goes; the lab is full
    g.created("session-b")
    assert g.total == 2
    g.destroyed("session-a")  # worker 2's copy closes; worker 1's still counts
    assert g.total == 2 and g.counted("session-a")
    g.destroyed("session-b")
    g.destroyed("never-seen")
    assert g.total == 1


def test_gauge_reservations_lapse_when_no_session_comes():
    t = [0.0]
    g = SessionGauge(1, pending_s=10.0)
    assert g.reserve(cap=1, clock=lambda: t[0])
    assert not g.reserve(cap=1, clock=lambda: t[0])
    t[0] = 11.0
    assert g.reserve(cap=1, clock=lambda: t[0])


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "pendabsorb.cli", *args], capture_output=True, text=True,
                          timeout=60, env=env)


def test_cli_dry_run_reports_effective_configuration(tmp_path):
    import os

    env = dict(os.environ, PENDABSORB_MAX_SESSIONS="7", PENDABSORB_PORT="6001")
    r = _cli("serve", "--app", str(serving.FIXTURE_APP), "--port", "6002", "--dry-run", env=env)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["port"] == 6002 and doc["max_sessions"] == 7 and doc["address"] == "127.0.0.1"
    assert doc["app"] == str(serving.FIXTURE_APP.resolve())


def test_the_dashboard_is_the_packages_entry_point_not_a_file_found_near_the_working_directory(tmp_path):
    """Without --app the server serves the module pendabsorb.serving.app of the imported package,
    whatever app/app.py the working directory or a source tree holds."""
    import pendabsorb.serving

    (tmp_path / "app").mkdir()
    (tmp_path / "app" / "app.py").write_text("raise SystemExit('not the dashboard')\n")
    env = {k: v for k, v in os.environ.items() if k != "PENDABSORB_APP"}
    r = subprocess.run([sys.executable, "-m", "pendabsorb.cli", "serve", "--dry-run"], capture_output=True,
                       text=True, timeout=60, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    served = Path(json.loads(r.stdout)["app"])
    assert served == Path(pendabsorb.serving.__file__).resolve().with_name("app.py") and served.is_file()


@pytest.mark.parametrize("args", [
    ["--port", "abc"], ["--port", "-1"], ["--num-procs", "100"], ["--max-sessions", "0"],
    ["--app", "/nonexistent/app.py"], ["--address", "a b"], ["--allow-websocket-origin", "http://x/y"],
    ["--unused-session-lifetime", "5"], ["--bogus"],
])
def test_cli_bad_flags_exit_2_without_traceback(args):
    r = _cli("serve", "--dry-run", *args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stderr.startswith("pendabsorb: error:")
    assert len(r.stderr.strip().splitlines()) <= 2


# ---- a running server ------------------------------------------------------------------------
def test_liveness_page_and_session_cap_with_idle_cleanup():
    # two sessions allowed; idle sessions die 1 s after their (never opened) connection
    with serving.Server("--max-sessions", "2", "--unused-session-lifetime", "1000",
                        "--check-unused-sessions", "250") as s:
        st, _, body = serving.get(s.url + "liveness")
        assert st == 200 and json.loads(body) == {"/liveness": True}
        for _ in range(2):
            st, _, page = serving.get(s.url)
            assert st == 200 and "bokeh" in page.lower()
            serving.session_token(page)
        st, headers, _ = serving.get(s.url, follow=False)
        assert st == 302 and headers["Location"].endswith("/full")
        st, headers, page = serving.get(s.url)  # the browser's view: the polite page
        assert st == 503 and headers["Retry-After"] == "30"
        assert "lab is full" in page and "2 sessions" in page
        assert "<script" not in page  # self-contained: no CDN, no JS needed
        # /liveness keeps answering while full, so the health check never flaps
        assert serving.get(s.url + "liveness")[0] == 200
        # unused sessions are cleaned up and the places come back
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            if serving.get(s.url, follow=False)[0] == 200:
                break
            time.sleep(0.25)
        else:
            pytest.fail("sessions were never cleaned up:\n" + s.output())


def test_websocket_with_a_made_up_session_is_refused_and_a_real_one_works():
    from bokeh.util.token import generate_jwt_token, generate_session_id
    from fixtures import bkclient

    with serving.Server() as s:
        sid = generate_session_id(secret_key=None, signed=False)
        with pytest.raises(ConnectionError):
            bkclient.open_session(s.url, generate_jwt_token(sid, secret_key=None, signed=False))
        page = serving.get(s.url)[2]
        sess = bkclient.open_session(s.url, serving.session_token(page))
        try:
            assert bkclient.find_models(sess.document, "Slider")
        finally:
            sess.close()
        assert "invalid signature" in s.output()


def test_single_process_stops_on_sigterm_with_status_0():
    s = serving.Server()
    with s:
        assert s.stop() == 0


def test_helper_processes_die_with_a_server_killed_outright():
    """The dashboard's helper pool (resonance curves) goes with its server even when the server is
    SIGKILLed (OOM killer, ``kill -9``) and runs none of its clean-up: before, the helper (~150 MB)
    and multiprocessing's resource tracker were adopted by init and ran for good."""
    code = ("import queue, time\nfrom pendabsorb.service import workers\nq = queue.Queue()\n"
            "workers.submit(abs, -3, q.put)\nprint(q.get(timeout=120), flush=True)\ntime.sleep(120)\n")
    stand_in = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert stand_in.stdout.readline().strip() == "3"
        helpers = serving.descendants(stand_in.pid)
        assert helpers, "the pool started no process"
    finally:
        stand_in.kill()
        stand_in.wait(10)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(serving.alive(p) for p in helpers):
        time.sleep(0.1)
    left = [p for p in helpers if serving.alive(p)]
    for p in left:  # never leave them behind, even when the test fails
        os.kill(p, signal.SIGKILL)
    assert not left, f"helper processes outlived their server: {left}"


def test_oauth_needs_a_cookie_secret_and_then_guards_the_page():
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("PANEL_")}
    r = _cli("serve", "--app", str(serving.FIXTURE_APP), "--port", "0", "--oauth-provider", "github", env=env)
    assert r.returncode == 2 and "PANEL_COOKIE_SECRET" in r.stderr and "Traceback" not in r.stderr
    oauth_env = {"PANEL_OAUTH_KEY": "test-key", "PANEL_OAUTH_SECRET": "test-secret",
                 "PANEL_COOKIE_SECRET": "x" * 40, "PANEL_OAUTH_ENCRYPTION": "", "PENDABSORB_OAUTH_PROVIDER": "github"}
    with serving.Server(env=oauth_env) as s:
        st, headers, _ = serving.get(s.url, follow=False)
        assert st == 302 and "/login" in headers["Location"]  # no page, no session, before login
        assert serving.get(s.url + "liveness")[0] == 200  # the health check needs no login


def _run_gc_scenario(scenario, policy):
    """Run ``scenario()`` on a Tornado loop, then stop the policy's timer and unfreeze the collector."""
    import gc

    from tornado.ioloop import IOLoop

    try:
        IOLoop.current().run_sync(scenario, timeout=10)
    finally:
        policy.stop()
        gc.unfreeze()


def test_sessions_are_frozen_out_of_the_collector_and_closed_ones_collected():
    """New sessions' objects move to the frozen generation; closing sessions collects their cycles."""
    import gc
    import weakref

    from pendabsorb.serving.memory import MemoryPolicy

    class Node:  # a cycle the reference counts alone never free
        pass

    policy = MemoryPolicy(interval_s=0.05, trim_delay_s=0.05)

    async def scenario():
        gc.collect()
        gc.unfreeze()
        a = Node()
        a.me = a
        dead = weakref.ref(a)
        policy.session_created()  # a session was built: its objects get frozen
        await asyncio.sleep(0.2)
        assert gc.get_freeze_count() > 0 and dead() is not None
        del a
        gc.collect()  # frozen: an ordinary full collection leaves the dead cycle alone
        assert dead() is not None
        policy.session_destroyed()  # a session closed: unfreeze, collect, freeze again
        await asyncio.sleep(0.3)
        assert dead() is None and gc.get_freeze_count() > 0

    _run_gc_scenario(scenario, policy)


def test_heap_is_trimmed_off_the_event_loop_while_sessions_are_open():
    """Each freeze tick with sessions open trims the heap in a helper thread; none once all closed."""
    import asyncio
    import threading

    from pendabsorb.serving.memory import TRIM_GROWTH, MemoryPolicy

    calls = []
    rss = {"now": 500 << 20}
    policy = MemoryPolicy(interval_s=0.05, trim_delay_s=0.01, rss=lambda: rss["now"],
                          trim=lambda: calls.append(threading.current_thread().name))

    async def scenario():
        policy.session_created()  # a session opened
        await asyncio.sleep(0.3)
        assert calls and set(calls) == {"pendabsorb-malloc-trim"}  # never the event loop's thread
        n = len(calls)
        assert n == 1  # RSS has not grown since: no second trim
        rss["now"] += TRIM_GROWTH
        await asyncio.sleep(0.3)
        assert len(calls) == n + 1  # grew by the threshold: trimmed again
        policy.session_destroyed()  # it closed: one trim after the collection, then no more
        await asyncio.sleep(0.1)
        n = len(calls)
        await asyncio.sleep(0.3)
        assert len(calls) == n and policy.open == 0

    _run_gc_scenario(scenario, policy)


def test_stop_hooks_run_once_each_newest_first_and_a_failing_one_stops_no_other(capsys):
    """The app file runs per session, so it registers its clean-up (the helper pool's shutdown) again
    and again: the server must call it once at stop, and one clean-up failing must not skip another."""
    from pendabsorb.serving import processes

    calls = []
    first, second = (lambda: calls.append("pool")), (lambda: calls.append("other"))

    def broken():
        raise OSError("gone")

    for _session in range(3):
        processes.at_stop(first)
    processes.at_stop(broken)
    processes.at_stop(second)
    processes.run_stop_hooks()
    assert calls == ["other", "pool"]
    assert "clean-up at stop failed: OSError: gone" in capsys.readouterr().err
    processes.run_stop_hooks()  # nothing left to run
    assert calls == ["other", "pool"]


# ---- two worker processes: a class arriving together, a worker killed -------------------------
def _arrive_together(url: str, n: int) -> list:
    """``n`` visitors load the page at the same moment; returns (status, page) of each."""
    import threading

    barrier = threading.Barrier(n)
    out = [None] * n

    def visit(k):
        barrier.wait()
        st, _, page = serving.get(url, follow=False, timeout=60)
        out[k] = (st, page)

    threads = [threading.Thread(target=visit, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(90)
    return out


def test_a_class_arriving_together_gets_exactly_the_cap_on_two_workers():
    """Cap 5, 2 processes, 8 visitors at once: exactly 5 pages and their 5 websockets (which may land
    on the other worker and be built there again), 3 polite refusals, and the lab stays full."""
    with serving.Server("--num-procs", "2", "--max-sessions", "5") as s:
        assert len(s.workers()) == 2
        results = _arrive_together(s.url, 8)
        admitted = [page for st, page in results if st == 200]
        refused = [st for st, _ in results if st == 302]
        assert (len(admitted), len(refused)) == (5, 3), [st for st, _ in results]
        socks = [serving.RawSocket(s.url, serving.session_token(page)) for page in admitted]
        try:
            assert all(sock.ack is not None for sock in socks), s.output()[-3000:]  # every admitted page connects
            for _ in range(3):  # copies built by the other worker take no place: the lab is exactly full
                assert serving.get(s.url, follow=False)[0] == 302
        finally:
            for sock in socks:
                sock.close()
        assert "Traceback" not in s.output()


def test_a_killed_worker_drops_only_its_own_sessions():
    with serving.Server("--num-procs", "2", "--max-sessions", "40") as s:
        workers = s.workers()
        assert len(workers) == 2
        socks, holders = [], []
        for _ in range(20):  # until both workers hold at least one connection
            page = serving.get(s.url)[2]
            sock = serving.RawSocket(s.url, serving.session_token(page))
            socks.append(sock)
            holders.append(serving.connection_holder(s.port, sock.local_port, workers))
            if len(socks) >= 4 and len(set(holders) - {None}) == 2:
                break
        try:
            assert set(holders) == set(workers), holders
            sids = [sock.model_id("Slider") for sock in socks]
            victim = holders[0]
            os.kill(victim, signal.SIGKILL)
            for sock, sid, holder in zip(socks, sids, holders):
                if holder == victim:
                    continue
                sock.send("PATCH-DOC", {"events": [{"kind": "ModelChanged", "model": {"id": sid}, "attr": "value",
                                                    "new": 2.0}]})
                assert sock.read()[0]["msgtype"] == "OK"  # the other worker's sessions carry on
            for sock, holder in zip(socks, holders):
                if holder == victim:
                    assert sock.read() is None  # the killed worker's connections are closed
            assert serving.wait_liveness(s.url, timeout=30)
        finally:
            for sock in socks:
                sock.close()
