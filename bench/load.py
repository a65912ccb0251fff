"""Load test of ``pendabsorb serve``: N concurrent sessions moving a control for a fixed time.

Each simulated student is a Bokeh websocket client in its own thread (lighter than a browser):
it GETs the page through the server's session gate, joins the session with the page's token,
announces the document as rendered (the ``document_ready`` event BokehJS sends: until Panel sees
it, it treats the session as unconnected and *drops* every change made under ``pn.io.hold`` --
so without it the dashboard's plot data never reaches this client), then repeatedly moves one
slider (by default the dashboard's epsilon) and waits for the first change of the plots' data
source (``run``, replaced or streamed) -- the "update latency" a student sees, minus the
browser's drawing, the same event bench/latency.py times in Chromium.  The server runs on
127.0.0.1 as a subprocess.

Load pattern (a classroom, not a stress test): a student releases the slider at most about once a
second (the dashboard recomputes on the release), so each simulated
student moves every ``--period`` s (default 1.0 s, the top of that range; if the reply is later,
the next move follows it after 0.1 s), at a random phase (seeded) so the class is not in
lock-step, and always to a value it has not asked for yet (a grid of slider steps in a random
order), so every move is a real computation, never a replay from the session's cache.  Students
start moving once the whole class has joined, each with its page settled (what the server sends
after ``document_ready`` -- the views below the first screen, the resonance curve -- has arrived:
0.5 s without a message), as a student cannot move a slider in a page still being drawn.

Printed: p50/p95/max update latency (and their ratio to a one-session baseline measured in the
same run), errors, server RSS (all processes) idle / peak / after the sessions closed and the
idle-cleanup interval passed, RSS per session, and whether memory came back within 10 %.

    python bench/load.py                       # N = 20 then N = 50, 2 processes, 30 s each
    python bench/load.py --sessions 20 --num-procs 2 --duration 30

The client threads share this machine's cores with the server: the client's own CPU time per
wall second is printed, so a saturated client is visible rather than charged silently to the
server.

Targets: N = 20 with 2 processes: zero errors, p95 <= 500 ms, <= 20 MB per session, memory back
within 10 % of idle (the figures measured: docs/benchmarks.md, "Class server").  ``--app``
defaults to app/app.py (the dashboard's shim).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_URL_RE = re.compile(r"pendabsorb serve: (http://[0-9.]+:\d+/)")


# ---- server process -----------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    out = []
    for e in os.listdir("/proc"):
        if e.isdigit():
            try:
                rest = Path(f"/proc/{e}/stat").read_text().rsplit(")", 1)[-1].split()
            except OSError:
                continue
            if int(rest[1]) == pid:
                out.append(int(e))
    return out


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def _get(url: str, timeout: float = 60.0):
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.status, r.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode("utf-8", "replace")


class Server:
    def __init__(self, app: str, num_procs: int, max_sessions: int, lifetime_ms: int, check_ms: int,
                 pymalloc: bool = False):
        self.log = tempfile.NamedTemporaryFile("w+", suffix=".log", delete=False)
        # the Docker image's allocator (Dockerfile: PYTHONMALLOC=malloc), unless asked for pymalloc
        env = dict(os.environ, PYTHONMALLOC="pymalloc" if pymalloc else "malloc")
        cmd = [sys.executable, "-m", "pendabsorb.cli", "serve", "--app", app, "--port", "0",
               "--address", "127.0.0.1", "--num-procs", str(num_procs), "--max-sessions", str(max_sessions),
               "--unused-session-lifetime", str(lifetime_ms), "--check-unused-sessions", str(check_ms)]
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT, env=env)
        end = time.monotonic() + 120
        self.url = None
        while time.monotonic() < end and self.url is None:
            m = _URL_RE.search(Path(self.log.name).read_text(errors="replace"))
            if m and _get(m.group(1) + "liveness", 5)[0] == 200:
                self.url = m.group(1)
            elif self.proc.poll() is not None:
                raise RuntimeError(Path(self.log.name).read_text())
            else:
                time.sleep(0.2)
        if self.url is None:
            self.stop()
            raise RuntimeError("server did not start")

    def pids(self) -> list[int]:
        """The server and every process below it (workers and any helper process the app starts)."""
        out, todo = [self.proc.pid], [self.proc.pid]
        while todo:
            kids = _children(todo.pop())
            out += kids
            todo += kids
        return out

    def rss_mb(self) -> float:
        return sum(_rss_mb(p) for p in self.pids())

    def stop(self) -> int:
        kids = self.pids()[1:]
        self.proc.send_signal(signal.SIGTERM)
        try:
            rc = self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait(10)
        self.leftover = [k for k in kids if Path(f"/proc/{k}").exists()]
        for k in kids:
            try:
                os.kill(k, signal.SIGKILL)
            except ProcessLookupError:
                pass
        return rc


_DATA_KINDS = frozenset({"ColumnDataChanged", "ColumnsStreamed", "ColumnsPatched"})


# ---- one simulated student ----------------------------------------------------------------------
_DATA_KINDS = frozenset({"ColumnDataChanged", "ColumnsStreamed", "ColumnsPatched"})


def _session_class():
    from bokeh.client.session import ClientSession
    from bokeh.util.token import get_session_id

    class TokenSession(ClientSession):
        """A light Bokeh protocol client on the session the served page created (the page's token).

        It speaks the same protocol as the browser -- pulls the document (PULL-DOC-REQ, so the
        server serializes the whole page as it does for a browser), sends ``document_ready`` and
        ``ModelChanged`` patches, reads every message in full -- but *decodes* nothing: it keeps the
        pulled document as JSON and times incoming patches when they are read from the socket.
        Bokeh's Python client decodes a 500-row x 17-column replace in ~90 ms and the dashboard's
        816-model document in ~2.8 s of pure Python (measured; BokehJS maps the same binary buffers
        as typed arrays), and N client threads share one GIL on the machine that also runs the
        server -- decoding would measure the load generator, not the server.
        """

        def __init__(self, token: str, websocket_url: str):
            self._page_token = token
            self.on_patch = None  # fn(message) for every PATCH-DOC from the server
            self.data_bytes = 0
            super().__init__(session_id=get_session_id(token), websocket_url=websocket_url)

        @property
        def token(self) -> str:
            return self._page_token

        def _handle_patch(self, message) -> None:
            self.data_bytes += sum(memoryview(b.data).nbytes for b in message.buffers)
            if self.on_patch is not None:
                self.on_patch(message)

        def pull_json(self) -> dict:
            conn = self._connection
            reply = conn._send_message_wait_for_reply(conn._protocol.create("PULL-DOC-REQ"))
            if reply is None:
                raise RuntimeError("connection lost while pulling the document")
            if reply.header["msgtype"] == "ERROR":
                raise RuntimeError("pull refused: " + str(reply.content.get("text")))
            return reply.content["doc"]

        def send_patch(self, event) -> None:
            self._connection._send_patch_document(self.id, event)

    return TokenSession


def _index(doc_json: dict) -> dict:
    """id -> object representation of every model in a pulled document's JSON."""
    out, todo = {}, [doc_json]
    while todo:
        x = todo.pop()
        if isinstance(x, dict):
            if x.get("type") == "object" and "id" in x and "name" in x:
                out.setdefault(x["id"], x)
            todo.extend(x.values())
        elif isinstance(x, list):
            todo.extend(x)
    return out


def _subtree_ids(obj, index: dict) -> list[str]:
    seen, order, todo = set(), [], [obj]
    while todo:
        x = todo.pop()
        if isinstance(x, dict):
            i = x.get("id")
            if i is not None and set(x) <= {"id"}:  # a reference: follow it
                x = index.get(i, {})
            if x.get("type") == "object":
                if x.get("id") in seen:  # models reference each other (parents, ranges): visit once
                    continue
                seen.add(x["id"])
                order.append(x["id"])
            todo.extend(v for k, v in x.items() if k != "id")
        elif isinstance(x, list):
            todo.extend(x)
    return order


def _find_models(doc_json: dict, control: str | None) -> tuple[dict, str | None]:
    """The control to move and the ``run`` source's id.

    The control is the ``ctl-CONTROL`` widget's value holder: a dashboard ``NumberControl``'s data
    model (the page's slider commits there, once per release), else the first Bokeh ``Slider``
    under that widget or, failing both, in the page.
    """
    index = _index(doc_json)
    slider = None
    if control:
        for obj in index.values():
            a = obj.get("attributes", {})
            cc = a.get("css_classes") or []
            if isinstance(cc, list) and f"ctl-{control}" in cc:
                data = index.get((a.get("data") or {}).get("id"))
                if data is not None and "value" in data.get("attributes", {}):
                    slider = data
                    break
                kids = [index[i] for i in _subtree_ids(obj, index) if index.get(i, {}).get("name") == "Slider"]
                if kids:
                    slider = kids[0]
                    break
    if slider is None:
        slider = next((o for o in index.values() if o.get("name") == "Slider"), None)
    if slider is None:
        raise RuntimeError("no slider in the page")
    run = next((i for i, o in index.items() if o.get("name") == "ColumnDataSource"
                and o.get("attributes", {}).get("name") == "run"), None)
    if run is None:  # another --app: time any data source
        run = "*"
    return slider, run


class Student(threading.Thread):
    """Moves one slider for ``duration`` s, one move per ``period`` s, recording update latencies."""

    def __init__(self, url: str, control: str | None, duration: float, period: float, timeout: float,
                 go: dict, seed: int = 0):
        super().__init__(daemon=True)
        self.url, self.control, self.duration, self.period, self.timeout = url, control, duration, period, timeout
        self.rng = random.Random(seed)
        self.go = go  # {"event": threading.Event, "at": monotonic start}, set once every student joined
        self.phase = self.rng.uniform(0.0, period)  # each student its own phase
        self.latencies: list[float] = []
        self.first_reply: list[float] = []
        self.open_s: float | None = None  # page request -> page settled (usable)
        self.pulled_s: float | None = None  # page request -> document pulled
        self.errors: list[str] = []
        self.updates_sent = 0
        self.data_bytes = 0
        self.connected = threading.Event()
        self.done = threading.Event()

    def run(self):
        asyncio.set_event_loop(asyncio.new_event_loop())
        sess = None
        t_open = self.t_open = time.perf_counter()
        try:
            status, page = _get(self.url, timeout=120)
            if status != 200:
                raise RuntimeError(f"page: HTTP {status}")
            m = re.search(r'"token":\s*"([^"]+)"', page)
            if not m:
                raise RuntimeError("page without a session token")
            sess = _session_class()(m.group(1), self.url.replace("http://", "ws://") + "ws")
            sess.connect()
            if not sess.connected:
                c = sess._connection
                raise RuntimeError(f"websocket refused ({getattr(c, 'error_reason', '')}: "
                                   f"{getattr(c, 'error_detail', '')})")
            doc_json = sess.pull_json()
            slider, run_id = _find_models(doc_json, self.control)
            self.pulled_s = time.perf_counter() - t_open
            self._drive(sess, slider, run_id)
        except Exception as exc:  # noqa: BLE001 - every failure is a counted error, not a crash
            self.errors.append(f"{type(exc).__name__}: {exc}")
        finally:
            self.connected.set()
            if sess is not None:
                self.data_bytes = sess.data_bytes
                try:
                    sess.close()
                except Exception:  # noqa: BLE001
                    pass
            self.done.set()

    def _drive(self, sess, slider_json: dict, run_id: str):
        from bokeh.document import Document
        from bokeh.document.events import MessageSentEvent, ModelChangedEvent
        from bokeh.events import DocumentReady
        from bokeh.models import Slider

        a = slider_json.get("attributes", {})
        throttled = slider_json.get("name") == "Slider"
        lo, hi = float(a.get("start", 0.0)), float(a.get("end", 1.0))
        step = float(a.get("step") or (hi - lo) / 100.0)
        v0 = a.get("value")
        # a stand-in for the page's slider with the page's id, in a document of its own (not the
        # session's, so creating it sends nothing): the patches it makes name the server's model
        local = Document()
        slider = Slider(start=lo, end=hi, step=step, value=float(v0 if v0 is not None else lo))
        slider._id = slider_json["id"]  # bokeh takes an explicit id only for deferred initialization
        local.add_root(slider)
        # Panel treats a session as unconnected -- and drops every change made under pn.io.hold,
        # i.e. all plot data -- until the page reports it rendered, as BokehJS does once idle
        sess.send_patch(MessageSentEvent(local, "bokeh_event", DocumentReady()))

        # slider steps between 20 % and 80 % of the range, in a random order: no value repeats,
        # so no move is answered from the session's cache (as a student exploring would not)
        grid = [round(lo + k * step, 10) for k in range(int(0.2 * (hi - lo) / step), int(0.8 * (hi - lo) / step) + 1)]
        values = [v for v in grid if v != slider.value] or [lo + 0.5 * (hi - lo)]
        self.rng.shuffle(values)
        # the client connection runs its own IOLoop (not this thread's current one); incoming
        # messages are read only while the connection loops, so drive from inside that loop
        loop = sess._connection.io_loop
        state = {"sent": None, "hit": asyncio.Event(), "any": None, "last": time.monotonic()}

        def on_patch(message):
            now = time.perf_counter()
            state["last"] = time.monotonic()
            events = message.content.get("events", []) if isinstance(message.content, dict) else []
            if state["any"] is not None:  # the server's first reaction of any kind (status, busy flag)
                self.first_reply.append(now - state["any"])
                state["any"] = None
            if state["sent"] is None:
                return
            for e in events:  # the plots' data source replaced or streamed
                if e.get("kind") in _DATA_KINDS and (run_id == "*" or e.get("model", {}).get("id") == run_id):
                    self.latencies.append(now - state["sent"])
                    state["sent"] = None
                    state["hit"].set()
                    return

        sess.on_patch = on_patch

        async def drive():
            try:
                await _drive()
            except Exception as exc:  # noqa: BLE001
                self.errors.append(f"{type(exc).__name__}: {exc}")
            finally:
                sess.close()  # closing ends loop_until_closed below

        async def _drive():
            # the page is usable once it has settled: what the server sends after document_ready
            # (the views below the first screen, the resonance curve, the equations) has arrived
            # -- 0.5 s without a message, as a browser would be drawing until then
            settle_end = time.monotonic() + 30.0
            while time.monotonic() < settle_end and time.monotonic() - state["last"] < 0.5:
                await asyncio.sleep(0.05)
            self.open_s = time.perf_counter() - self.t_open
            self.connected.set()
            while not self.go["event"].is_set():  # the class is still arriving
                await asyncio.sleep(0.05)
            await asyncio.sleep(max(0.0, self.go["at"] + self.phase - time.monotonic()))
            end = time.monotonic() + self.duration
            i = 0
            while time.monotonic() < end:
                t_move = time.monotonic()
                state["hit"].clear()
                v = values[i % len(values)]
                i += 1
                # what a browser sends when a drag ends: for a dashboard control its committed
                # value; for a Bokeh slider the value, then value_throttled (read-only in Python,
                # so the events are built by hand)
                state["sent"] = time.perf_counter()
                state["any"] = state["sent"]
                sess.send_patch(ModelChangedEvent(local, slider, "value", v))
                if throttled:
                    sess.send_patch(ModelChangedEvent(local, slider, "value_throttled", v))
                self.updates_sent += 1
                try:
                    await asyncio.wait_for(state["hit"].wait(), self.timeout)
                except TimeoutError:
                    state["sent"] = None
                    self.errors.append(f"no update within {self.timeout:g} s")
                await asyncio.sleep(max(0.1, t_move + self.period - time.monotonic()))

        loop.add_callback(drive)
        sess._connection.loop_until_closed()


# ---- the run ------------------------------------------------------------------------------------
def _pct(xs, q):
    if not xs:
        return float("nan")
    xs = sorted(xs)
    k = max(0, min(len(xs) - 1, int(round(q / 100.0 * (len(xs) - 1)))))
    return xs[k]


def run_load(server: Server, n: int, duration: float, control: str | None, period: float, timeout: float,
             arrival: float = 0.5, seed: int = 0) -> dict:
    # every session joins before anyone moves: students arrive `arrival` s apart, then all work
    # (a barrier, not a guess: building a session costs seconds of server CPU, so a fixed start
    # time let early students move while later sessions were still being built; the time from
    # page request to a usable page is reported separately as "page open -> page settled")
    go = {"event": threading.Event(), "at": 0.0}
    students = [Student(server.url, control, duration, period, timeout, go, seed=1000 * seed + i)
                for i in range(n)]
    peak = server.rss_mb()
    cpu0, wall0 = time.process_time(), time.monotonic()
    for s in students:
        s.start()
        time.sleep(arrival)  # a class arriving, not one packet
    join_end = time.monotonic() + 300.0
    while time.monotonic() < join_end and not all(s.connected.is_set() for s in students):
        peak = max(peak, server.rss_mb())
        time.sleep(0.25)
    peak_joining = peak
    joined = server.rss_mb()  # every page settled, nobody moving yet: what the open sessions hold
    go["at"] = time.monotonic() + 2.0
    go["event"].set()
    end = time.monotonic() + duration + 120 + 0.5 * n
    while time.monotonic() < end and not all(s.done.is_set() for s in students):
        peak = max(peak, server.rss_mb())
        time.sleep(0.25)
    client_cpu = (time.process_time() - cpu0) / max(time.monotonic() - wall0, 1e-9)
    lat = [x for s in students for x in s.latencies]
    moves = sum(s.updates_sent for s in students)
    data_mb = sum(s.data_bytes for s in students) / 1e6
    first = [x for s in students for x in s.first_reply]
    opens = [s.open_s for s in students if s.open_s is not None]
    errors = [e for s in students for e in s.errors]
    errors += ["session did not finish"] * sum(not s.done.is_set() for s in students)
    return {"sessions": n, "updates": len(lat), "p50_ms": 1e3 * _pct(lat, 50), "p95_ms": 1e3 * _pct(lat, 95),
            "max_ms": 1e3 * max(lat) if lat else float("nan"),
            "mean_ms": 1e3 * statistics.fmean(lat) if lat else float("nan"), "errors": len(errors),
            "error_kinds": sorted(set(errors))[:5], "peak_rss_mb": peak, "peak_joining_rss_mb": peak_joining,
            "joined_rss_mb": joined,
            "first_reply_p50_ms": 1e3 * _pct(first, 50), "first_reply_p95_ms": 1e3 * _pct(first, 95),
            "open_p50_s": _pct(opens, 50), "open_p95_s": _pct(opens, 95), "client_cpu_per_s": client_cpu,
            "plot_data_mb_per_move": data_mb / moves if moves else float("nan")}


def _settle(server: Server, wait_s: float) -> float:
    time.sleep(wait_s)
    return server.rss_mb()


def _memory_back(server: Server, wait_s: float, idle_mb: float, extra_s: float = 60.0) -> tuple[float, float]:
    """RSS once the cleanup interval passed, and the seconds after the sessions closed until it was
    within 10 % of ``idle_mb``.  An overloaded server (N = 50) destroys closed sessions late: its
    loop is still working through their queued updates when the interval ends, so this keeps
    looking for up to ``extra_s`` more seconds and says how long it took (``inf``: never)."""
    t0 = time.monotonic()
    rss = _settle(server, wait_s)
    while rss > 1.10 * idle_mb and time.monotonic() - t0 < wait_s + extra_s:
        time.sleep(1.0)
        rss = server.rss_mb()
    return rss, (time.monotonic() - t0 if rss <= 1.10 * idle_mb else float("inf"))


def _back_text(r: dict) -> str:
    if not r["memory_back_within_10pct"]:
        return f"NOT back within 10 % of idle {r['memory_back_after_s']:.0f} s after the sessions closed"
    late = r["memory_back_after_s"] > r["cleanup_interval_s"] + 0.5
    return (f"back within 10 % of idle {r['memory_back_after_s']:.0f} s after the sessions closed"
            + (f", later than the {r['cleanup_interval_s']:.0f} s cleanup interval" if late else
               ", within the cleanup interval"))


def main(argv=None) -> int:
    # bokeh's Python client handles each incoming message one stack level deeper than the last
    # (ClientConnection._next -> _handle_messages -> _next ...): a busy session overflows the
    # default recursion limit after a few hundred messages, so give the student threads room
    sys.setrecursionlimit(1_000_000)
    threading.stack_size(512 * 1024 * 1024)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--app", default=str(ROOT / "app" / "app.py"))
    ap.add_argument("--sessions", type=int, nargs="+", default=[20, 50])
    ap.add_argument("--num-procs", type=int, default=2)
    ap.add_argument("--duration", type=float, default=30.0, help="seconds each session moves the control")
    ap.add_argument("--period", type=float, default=1.0,
                    help="seconds between one student's moves (a released slider about once a second at most)")
    ap.add_argument("--timeout", type=float, default=15.0, help="an update later than this is an error (s)")
    ap.add_argument("--arrival", type=float, default=0.5, help="seconds between students opening the page")
    ap.add_argument("--control", default="eps", help="dashboard control to move (its ctl-NAME class)")
    ap.add_argument("--lifetime-ms", type=int, default=5000, help="server's --unused-session-lifetime")
    ap.add_argument("--check-ms", type=int, default=1000, help="server's --check-unused-sessions")
    ap.add_argument("--pymalloc", action="store_true",
                    help="serve with CPython's pymalloc (default: glibc malloc, as the Docker image does)")
    ap.add_argument("--json", action="store_true", help="print one JSON document instead of text")
    args = ap.parse_args(argv)

    server = Server(args.app, args.num_procs, max(args.sessions) + 10, args.lifetime_ms, args.check_ms,
                    pymalloc=args.pymalloc)
    cleanup_s = (args.lifetime_ms + 2 * args.check_ms) / 1000.0 + 3.0
    out = {"load_average_start": os.getloadavg(), "app": args.app,
           "num_procs": args.num_procs, "duration_s": args.duration, "period_s": args.period,
           "runs": []}
    try:
        out["rss_cold_mb"] = server.rss_mb()
        # baseline: one session (also imports and compiles everything each worker needs)
        for k in range(max(1, args.num_procs)):
            run_load(server, 1, 3.0, args.control, args.period, args.timeout, seed=90 + k)
        base = run_load(server, 1, min(args.duration, 10.0), args.control, args.period, args.timeout, seed=99)
        out["baseline"] = base
        idle = _settle(server, cleanup_s)
        out["rss_idle_mb"] = idle
        for n in args.sessions:
            r = run_load(server, n, args.duration, args.control, args.period, args.timeout, args.arrival, seed=n)
            after, back_s = _memory_back(server, cleanup_s, idle)
            r["rss_idle_before_mb"] = idle
            r["rss_after_mb"] = after
            r["memory_back_after_s"] = back_s
            r["cleanup_interval_s"] = cleanup_s
            r["rss_per_session_mb"] = (r["peak_rss_mb"] - idle) / n
            r["memory_back_within_10pct"] = after <= 1.10 * idle
            r["p50_ratio_to_baseline"] = r["p50_ms"] / base["p50_ms"] if base["updates"] else float("nan")
            r["p95_ratio_to_baseline"] = r["p95_ms"] / base["p95_ms"] if base["updates"] else float("nan")
            out["runs"].append(r)
            idle = after
    finally:
        out["server_exit_status"] = server.stop()
        out["load_average_end"] = os.getloadavg()
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"app {out['app']}, {args.num_procs} server processes "
          f"({'pymalloc' if args.pymalloc else 'PYTHONMALLOC=malloc, as the Docker image'}), "
          f"{args.duration:g} s per run, "
          f"one move per student every {args.period:g} s, students {args.arrival:g} s apart")
    la0, la1 = out["load_average_start"][0], out["load_average_end"][0]
    print(f"machine: {os.cpu_count()} cores, 1-min load average {la0:.1f} at start, {la1:.1f} at end "
          "(other work on the machine inflates every latency below)")
    b = out["baseline"]
    print(f"baseline (1 session): {b['updates']} updates, p50 {b['p50_ms']:.0f} ms, p95 {b['p95_ms']:.0f} ms, "
          f"first server reaction p50 {b['first_reply_p50_ms']:.0f} ms, page settled in {b['open_p50_s']:.1f} s, "
          f"errors {b['errors']}")
    print(f"server RSS: cold {out['rss_cold_mb']:.0f} MB, idle after warm-up {out['rss_idle_mb']:.0f} MB")
    for r in out["runs"]:
        print(f"N = {r['sessions']:3d}: {r['updates']} updates, p50 {r['p50_ms']:.0f} ms "
              f"(x{r['p50_ratio_to_baseline']:.2f}), p95 {r['p95_ms']:.0f} ms (x{r['p95_ratio_to_baseline']:.2f}), "
              f"max {r['max_ms']:.0f} ms, errors {r['errors']} {r['error_kinds'] or ''}")
        print(f"        first server reaction p50 {r['first_reply_p50_ms']:.0f} ms, "
              f"p95 {r['first_reply_p95_ms']:.0f} ms; "
              f"page open -> page settled p50 {r['open_p50_s']:.1f} s, p95 {r['open_p95_s']:.1f} s; "
              f"load client CPU {r['client_cpu_per_s']:.2f} s/s; "
              f"plot data received {r['plot_data_mb_per_move']:.2f} MB per move")
        print(f"        RSS idle {r['rss_idle_before_mb']:.0f} MB -> peak {r['peak_rss_mb']:.0f} MB "
              f"({r['rss_per_session_mb']:.1f} MB/session) -> after close + cleanup {r['rss_after_mb']:.0f} MB "
              f"({_back_text(r)})")
        i, n = r["rss_idle_before_mb"], r["sessions"]
        print(f"        of which: every page settled, nobody moving {(r['joined_rss_mb'] - i) / n:.1f} MB/session "
              f"(peak while joining {(r['peak_joining_rss_mb'] - i) / n:.1f}), the rest while moving")
    print(f"server stopped with status {out['server_exit_status']}, "
          f"{len(server.leftover)} processes left behind")
    if any(r["errors"] for r in out["runs"]) or out["baseline"]["errors"]:
        log = Path(server.log.name).read_text(errors="replace").splitlines()
        print("last server log lines:\n  " + "\n  ".join(log[-15:]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
