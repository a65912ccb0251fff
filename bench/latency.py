"""Dashboard latency in Chromium: slider keypress -> plot data changed, server compute.

Run: ``python bench/latency.py [--changes 24]``.  Starts ``panel serve app/app.py`` on a free port
(the numba cache is warm once any test or run has compiled the kernels), and prints

* (cold start has its own benchmark: bench/coldstart.py);
* for the default view (t = 0..200, 5000 points, numerical + MST): keypress on the eps slider ->
  the ``run`` source's data changed in the browser, median and p95 over N changes (always moving
  the same way, so no change is served from the cache);
* the same measure for a control that triggers no computation (the animation's step button,
  which only moves the mechanism's frame), and the ratio of the two;
* server-side compute per update, as reported by the service (status line), and the in-process
  time of one control change of :class:`pendabsorb.ui.App` without a server (median).

Timings are printed, never asserted (tests carry no timing thresholds).
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

from coldstart import ARGS, READY, free_port, stop, wait_for_port  # bench/ is on sys.path when run as a script

ROOT = Path(__file__).resolve().parents[1]
# records the time of the last keydown/click anywhere (events from shadow roots are composed)
# and of the last data change (replace or stream) of a named source
PROBE = """(name) => {
  const s = Bokeh.documents[0].get_model_by_name(name);
  window.__t_in = 0; window.__t_chg = 0;
  document.addEventListener('keydown', () => { window.__t_in = performance.now(); }, true);
  document.addEventListener('pointerdown', () => { window.__t_in = performance.now(); }, true);
  const hit = () => { if (window.__t_in && !window.__t_chg) window.__t_chg = performance.now(); };
  s.connect(s.properties.data.change, hit);
  s.connect(s.streaming, hit);
}"""
STATUS = """() => { const out = [];
  const walk = (n) => {
    if (n.shadowRoot) { for (const c of n.shadowRoot.children) { out.push(c.innerText || ''); walk(c); } }
    for (const c of (n.children || [])) walk(c); };
  walk(document.body); return out.join('\\n'); }"""


def _pct(xs, q):
    xs = sorted(xs)
    k = (len(xs) - 1) * q
    lo, hi = int(k), min(int(k) + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def _measure(page, trigger, source, n, settle=0.25):
    """Latencies (ms) from input event to the first data change of ``source``."""
    page.evaluate(PROBE, source)
    out = []
    for i in range(n):
        page.evaluate("() => { window.__t_in = 0; window.__t_chg = 0; }")
        trigger(i)
        page.wait_for_function("() => window.__t_chg > 0 && window.__t_in > 0", timeout=30_000)
        out.append(page.evaluate("() => window.__t_chg - window.__t_in"))
        # let the remaining chunks land before the next change
        page.wait_for_function(f"() => !({STATUS})().includes('computing')", timeout=30_000)
        time.sleep(settle)
    return out


def _in_process(n):
    from pendabsorb.ui import App

    app = App()
    times = []
    for i in range(n):
        t0 = time.perf_counter()
        app.state.eps = 0.1 + 0.005 * (i + 1)
        times.append(1000 * (time.perf_counter() - t0))
    return times


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=24)
    args = ap.parse_args(argv)
    from playwright.sync_api import sync_playwright

    port = free_port()
    url = f"http://127.0.0.1:{port}/app"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 1100})
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "panel", "serve", str(ROOT / "app" / "app.py"), "--port",
                                 str(port), "--address", "127.0.0.1", f"--allow-websocket-origin=127.0.0.1:{port}"],
                                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_for_port(port, t0)
            page.goto(url, timeout=120_000, wait_until="commit")
            page.wait_for_function(READY, timeout=120_000)
            time.sleep(1.0)

            handle = page.locator(".ctl-eps input[type=range]").first
            handle.focus()
            lat = _measure(page, lambda i: handle.press("ArrowRight"), "run", args.changes)
            text = page.evaluate(STATUS)
            print(f"eps keypress -> plots' data changed, default view (t = 0..200, 5000 points), n = {len(lat)}: "
                  f"median {statistics.median(lat):.0f} ms, p95 {_pct(lat, 0.95):.0f} ms, max {max(lat):.0f} ms")

            # the player's single-step button (the one after play; the 6th button is play itself)
            step = page.locator(".ctl-player button:has(.icon-tabler-player-skip-forward-filled)").first
            base = _measure(page, lambda i: step.click(), "frame", args.changes, settle=0.05)
            print(f"no-computation control (animation step) -> frame data changed, n = {len(base)}: "
                  f"median {statistics.median(base):.0f} ms, p95 {_pct(base, 0.95):.0f} ms")
            print(f"ratio eps-update / no-computation: median {statistics.median(lat) / statistics.median(base):.2f}, "
                  f"p95 {_pct(lat, 0.95) / _pct(base, 0.95):.2f}")
            m = re.search(r"(\d+) samples, computed in (\d+) ms", text)
            if m:
                print(f"server-side compute of the last update (service, numerical + MST + chunks): {m.group(2)} ms")
        finally:
            browser.close()
            stop(proc, 10.0)
    ip = _in_process(args.changes)
    print(f"in-process App control change (no server: compute + source update), n = {len(ip)}: "
          f"median {statistics.median(ip):.0f} ms, p95 {_pct(ip, 0.95):.0f} ms")


if __name__ == "__main__":
    main()
