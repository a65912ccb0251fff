"""Cold start of ``pendabsorb serve``: process start -> first rendered dashboard page with data.

Run: ``python bench/coldstart.py [--rounds 3]``.  Each round starts ``pendabsorb serve`` on a free
port (numba cache warm: any earlier run or test has compiled the kernels), with Chromium already
running, and times the phases a student waits through:

* port open (the server accepts connections),
* page HTML received (the session was created on the server: app module run, ``App`` built),
* first screen drawn with data: every root view rendered -- BokehJS reports the document idle,
  from inside the animation frame that paints it (a Chromium trace shows that frame's Paint and
  Commit ~25 ms later in the same task) -- with the ``run`` source holding samples at that moment
  (noted by a hook in the page, see ``IDLE_HOOK``; if the data came later, the time it came).
  The start of the next animation frame is printed too ("next frame"): an upper bound, late by
  whatever the page's main thread does next;
* every view drawn (eight plot-sized canvases): the views below the first screen are added once
  the browser reports the first screen rendered (progressive load).

Baseline, side by side in the same rounds: the same server command serving a one-line Panel app
(``pn.pane.Markdown``), so the printed ratio says how much of the wait is ours rather than
Panel's and the browser's.  The target is <= 5 s to the first rendered page with data
(docs/benchmarks.md, "Class server").  Timings are printed, never asserted.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# The first screen drawn: BokehJS logs "document idle" at the moment every root view has rendered
# (and sends the server ``document_ready``).  This hook, installed before any page script, notes
# that moment and whether the plots' ``run`` source already held samples then, and the start of
# the next animation frame.  Polling a
# predicate from here instead would be late whenever the page's main thread is busy -- e.g. with
# the views below the first screen, which arrive right after ``document_ready``.
IDLE_HOOK = """(() => {
  const now = () => performance.timeOrigin + performance.now();
  const wrap = (name) => {
    const orig = console[name];
    console[name] = function (...args) {
      try {
        if (window.__idle === undefined && args.some((a) => typeof a === 'string' && a.includes('document idle'))) {
          const d = window.Bokeh && Bokeh.documents[0];
          const run = d && d.get_model_by_name('run');
          window.__idle = {t: now(), data: !!(run && run.data.t && run.data.t.length > 0)};
          requestAnimationFrame(() => { window.__idle.painted = now(); });
        }
      } catch (e) {}
      return orig.apply(this, args);
    };
  };
  for (const n of ['info', 'log', 'debug']) wrap(n);
})()"""
PAINTED = "() => window.__idle !== undefined && window.__idle.painted !== undefined"
# fallback, when the data came after the first paint: the first screen's source holding samples
READY = ("() => window.Bokeh && Bokeh.documents.length > 0 && Bokeh.documents[0].is_idle "
         "&& Bokeh.documents[0].get_model_by_name('run') "
         "&& Bokeh.documents[0].get_model_by_name('run').data.t.length > 0")
# every figure of the page drawn: eight plot-sized Bokeh canvases (each plot draws on two <canvas>
# layers inside one .bk-Canvas element, so the elements are counted), found through shadow roots
ALL_VIEWS = """() => { const plots = new Set();
  const walk = (root) => { for (const el of root.querySelectorAll('*')) {
    if (el.tagName === 'CANVAS' && el.clientWidth > 150 && el.clientHeight > 150) plots.add(el.parentNode);
    if (el.shadowRoot) walk(el.shadowRoot); } };
  walk(document); return plots.size >= 8; }"""
TRIVIAL = 'import panel as pn\npn.extension(inline=True)\npn.pane.Markdown("hello").servable()\n'


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, t0: float, timeout: float = 120.0) -> float:
    """Block until 127.0.0.1:port accepts a connection; seconds since ``t0`` (perf_counter)."""
    while True:  # the port first: every GET of the app is a session
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return time.perf_counter() - t0
        except OSError:
            if time.perf_counter() - t0 > timeout:
                raise
            time.sleep(0.02)


def stop(proc: subprocess.Popen, grace: float = 30.0) -> None:
    """Terminate a server subprocess, killing it if it has not exited after ``grace`` seconds."""
    proc.terminate()
    try:
        proc.wait(grace)
    except subprocess.TimeoutExpired:
        proc.kill()


def _round(browser, app: str | None, data: bool, all_views: bool = False) -> dict:
    port = free_port()
    cmd = [sys.executable, "-c", "import sys; from pendabsorb.cli import main; sys.exit(main())",
           "serve", "--port", str(port), "--no-show"]
    if app:
        cmd += ["--app", app]
    page = browser.new_page(viewport={"width": 1500, "height": 1100})
    page.add_init_script(IDLE_HOOK)
    t0, wall0 = time.perf_counter(), 1000 * time.time()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    out = {}
    try:
        out["port"] = wait_for_port(port, t0)
        page.goto(f"http://127.0.0.1:{port}/", timeout=120_000, wait_until="commit")
        out["html"] = time.perf_counter() - t0
        page.wait_for_function(PAINTED, timeout=120_000, polling=20)
        idle = page.evaluate("() => window.__idle")
        out["next_frame"] = (idle["painted"] - wall0) / 1000
        if idle["data"] or not data:
            out["ready"] = (idle["t"] - wall0) / 1000
        else:  # painted before its data: ready when the data is in
            page.wait_for_function(READY, timeout=120_000, polling=20)
            out["ready"] = time.perf_counter() - t0
        out["data_at_first_paint"] = float(idle["data"])
        if app is None or all_views:
            page.wait_for_function(ALL_VIEWS, timeout=120_000, polling=50)
            out["all"] = time.perf_counter() - t0
    finally:
        page.close()
        stop(proc)
    return out


def _fmt(rs: list[dict]) -> str:
    med = {k: statistics.median(r[k] for r in rs) for k in rs[0]}
    extra = f", every view drawn {med['all']:.2f}" if "all" in med else ""
    return (f"{med['ready']:.2f} s  [port {med['port']:.2f}, HTML {med['html']:.2f}, "
            f"next frame {med['next_frame']:.2f}{extra}]"), med


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--compare", metavar="APP.py", help="also time this app file, side by side")
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    # bytecode as any install has it: pip compiles on install and Python writes .pyc on first
    # import -- unless PYTHONDONTWRITEBYTECODE is set, as it is on the development machines, where
    # an editable install would otherwise recompile the package (~0.2 s) at every start
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "src"), str(ROOT / "app")], env=env,
                   check=False, stdout=subprocess.DEVNULL)

    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        trivial = Path(tmp) / "trivial.py"
        trivial.write_text(TRIVIAL)
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        ours, base, other = [], [], []
        try:
            for _ in range(args.rounds):  # interleaved, so drift hits both alike
                base.append(_round(browser, str(trivial), data=False))
                ours.append(_round(browser, None, data=True))
                if args.compare:
                    other.append(_round(browser, args.compare, data=True, all_views=True))
        finally:
            browser.close()
    so, mo = _fmt(ours)
    sb, mb = _fmt(base)
    print(f"pendabsorb serve -> first dashboard page with data, median of {args.rounds}: {so}")
    print(f"baseline: same server, one-line Panel app -> first rendered page:    {sb}")
    print(f"ratio dashboard / baseline: {mo['ready'] / mb['ready']:.2f}  (target: dashboard <= 5 s)")
    if other:
        sc, mc = _fmt(other)
        print(f"{args.compare}: {sc}  ratio to the dashboard {mc['ready'] / mo['ready']:.2f}")
    print("rounds (s): " + ", ".join(f"{r['ready']:.2f}" for r in ours)
          + f"; data in the first paint in {sum(int(r['data_at_first_paint']) for r in ours)} of {len(ours)}")


if __name__ == "__main__":
    main()
