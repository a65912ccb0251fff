"""Shared browser-test machinery: Playwright on Debian's chromium against ``panel serve app/app.py``.

Registered as fixtures for every test module by ``tests/conftest.py``:

``server`` (one per module)
    The served app's URL (a :class:`ServerURL`, a ``str``); the server's stdout and stderr go to
    ``artifacts/ui_server_<module>[_<xdist worker>].log`` (:class:`ServerLog`).
``browser`` (one per module)
    Chromium, headless, offline flags.
``open_page`` (per test)
    ``open_page(url=None) -> Page``: a fresh browser context (a new Bokeh session, so a new
    :class:`~pendabsorb.ui.App`) per call, loaded until the first run and the views below the
    first screen are in.  At the test's teardown it fails on any console error, page error,
    failed request, request leaving 127.0.0.1, and on any ``Traceback`` or ``ERROR`` line the
    server logged during the test (the new part of the log since the test started).

Helpers: :data:`READY`, :data:`BELOW`, :data:`DEEP_TEXT` (text of Panel's shadow roots),
:func:`_text`, :func:`_col`, :func:`_wait_idle`, :func:`_wait_new_run`, :func:`_press_slider`.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "artifacts"
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
BELOW = "() => Bokeh.documents[0].get_model_by_name('full_points') != null"
READY = ("() => window.Bokeh && Bokeh.documents.length > 0 && Bokeh.documents[0].get_model_by_name('run') "
         "&& Bokeh.documents[0].get_model_by_name('run').data.t.length > 0")
LOCAL_SCHEMES = ("data", "blob", "about")
# what the page held at the moment BokehJS reported every root view rendered ("document idle",
# logged through the console methods, which BokehJS binds when it loads: after this script)
FIRST_PAINT = """
(() => {
  for (const name of ['info', 'log', 'debug']) {
    const orig = console[name];
    console[name] = function (...args) {
      try {
        const idle = args.some((a) => typeof a === 'string' && a.includes('document idle'));
        if (window.__firstIdle === undefined && idle) {
          const run = Bokeh.documents[0].get_model_by_name('run');
          const spinner = [...Bokeh.documents[0].all_models].find((m) => (m.css_classes || []).includes('loader'));
          const css = performance.getEntriesByType('resource').map((e) => e.name).filter((u) => u.includes('.css'));
          window.__firstIdle = {samples: run.data.t.length, phi1: run.data.phi[1], spinner: spinner.css_classes, css};
        }
      } catch (e) { window.__firstIdle = {error: String(e)}; }
      return orig.apply(this, args);
    };
  }
})();
"""
# Panel renders into shadow roots, which document.body.innerText does not see: collect them too
DEEP_TEXT = """
window.__deepText = (root) => {
  const out = [];
  const walk = (n) => {
    // hidden elements (display: none) report their textContent in innerText: skip them
    if (n.nodeType === 1 && getComputedStyle(n).display === 'none') return;
    if (n.shadowRoot) {
      for (const c of n.shadowRoot.children) {
        if (c.tagName === 'STYLE' || c.tagName === 'LINK') continue;
        out.push(c.innerText || '');
        walk(c);
      }
    }
    for (const c of (n.children || [])) walk(c);
  };
  walk(root || document.body);
  return out.join('\\n');
};
"""

# a server log line that fails the test: a traceback, or a record logged at ERROR level (Python's
# logging, tornado and bokeh write the level name as a word: "ERROR:tornado..." or "... ERROR ...")
_BAD_LINE = re.compile(r"Traceback \(most recent call last\)|\bERROR\b")


def log_problems(text: str) -> list[str]:
    """Lines of a server log that fail a browser test.

    Parameters
    ----------
    text : str
        Part of the server's stdout+stderr.

    Returns
    -------
    list of str
        Each line holding ``Traceback (most recent call last)`` or the word ``ERROR``, followed
        (for a traceback) by the rest of its block, so the failure shows what was raised.
    """
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        if _BAD_LINE.search(lines[i]):
            j = i + 1
            if "Traceback" in lines[i]:  # the frames and the exception line (indented, then one unindented)
                while j < len(lines) and (lines[j].startswith((" ", "\t")) or not lines[j].strip()):
                    j += 1
                j = min(j + 1, len(lines))
            out.extend(lines[i:j])
            i = j
        else:
            i += 1
    return out


class ServerLog:
    """A server's log file, read in parts: what each test added to it.

    Parameters
    ----------
    path : Path
        The file the server's stdout and stderr are written to.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self._mark = 0

    def mark(self) -> None:
        """Start of a test: later :meth:`new_problems` sees only what is written from now on."""
        self._mark = self.path.stat().st_size if self.path.exists() else 0

    def new_text(self) -> str:
        """What the server wrote since the last :meth:`mark`."""
        if not self.path.exists():
            return ""
        with open(self.path, "rb") as f:
            f.seek(self._mark)
            return f.read().decode("utf-8", "replace")

    def new_problems(self) -> list[str]:
        """Offending lines (:func:`log_problems`) since the last :meth:`mark`."""
        return log_problems(self.new_text())

    def check(self) -> None:
        """Fail the running test if the server logged a traceback or an ERROR line since :meth:`mark`."""
        bad = self.new_problems()
        if bad:
            pytest.fail(f"the server logged errors during this test ({self.path}):\n" + "\n".join(bad),
                        pytrace=False)


class ServerURL(str):
    """The app's URL, carrying the server's :class:`ServerLog` as ``.log``."""

    log: ServerLog


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server(request):
    """``panel serve app/app.py`` on a free port for this module, its output captured to a file."""
    ARTIFACTS.mkdir(exist_ok=True)
    port = _free_port()
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")  # two workers may each serve a module's groups
    path = ARTIFACTS / f"ui_server_{request.module.__name__.rsplit('.', 1)[-1]}{'_' + worker if worker else ''}.log"
    env = dict(os.environ, PYTHONUNBUFFERED="1")  # each line reaches the file when written
    with open(path, "wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "panel", "serve", str(ROOT / "app" / "app.py"), "--port", str(port),
             "--address", "127.0.0.1", f"--allow-websocket-origin=127.0.0.1:{port}"],
            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env)
    url = ServerURL(f"http://127.0.0.1:{port}/app")
    url.log = ServerLog(path)
    # wait for the port only: every GET of the app creates a session (and its first computation)
    deadline = time.time() + 120
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=2):
                break
        except OSError:
            pass
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            pytest.fail(f"panel serve did not start:\n{path.read_text(errors='replace')[-3000:]}")
        time.sleep(0.2)
    url.log.mark()
    bad = url.log.new_problems()  # nothing at start-up either
    yield url
    proc.terminate()
    try:
        proc.wait(15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
    assert not bad, bad


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium, headless (one per module)."""
    sync_api = pytest.importorskip("playwright.sync_api")
    ARTIFACTS.mkdir(exist_ok=True)
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


class _Watch:
    def __init__(self, page):
        self.problems = []
        page.on("console", self._console)
        page.on("pageerror", lambda e: self.problems.append(f"page error: {e}"))
        page.on("requestfailed", lambda r: self.problems.append(f"failed request: {r.url} {r.failure}"))
        page.on("request", self._request)

    def _console(self, msg):
        if msg.type == "error":
            self.problems.append(f"console error: {msg.text}")

    def _request(self, req):
        u = urlparse(req.url)
        if u.scheme in LOCAL_SCHEMES:
            return
        if u.hostname not in ("127.0.0.1", "localhost"):
            self.problems.append(f"request outside the server: {req.url}")


def new_page(browser, url, watches=None, contexts=None, wait=True, init_scripts=()):
    """A fresh context and page on ``url`` (a new session), watched; loaded like :func:`open_page`."""
    ctx = browser.new_context(viewport={"width": 1500, "height": 1100}, accept_downloads=True)
    page = ctx.new_page()
    page.add_init_script(DEEP_TEXT)
    page.add_init_script(FIRST_PAINT)
    for js in init_scripts:
        page.add_init_script(js)
    if watches is not None:
        watches.append(_Watch(page))
    if contexts is not None:
        contexts.append(ctx)
    page.goto(url, timeout=180_000)
    if wait:
        page.wait_for_function(READY, timeout=180_000)
        # the views below the first screen (resonance curve and its overlay, ...) follow once
        # the page has reported itself rendered (progressive load)
        page.wait_for_function(BELOW, timeout=180_000)
        _wait_idle(page)
    return page


@contextlib.contextmanager
def watched_pages(browser, server):
    """``with watched_pages(browser, server) as open_: page = open_(url)``: fresh watched pages.

    On exit the contexts are closed, then it fails on anything a page's watch recorded, and on
    a traceback or ERROR line the server logged since entry (:meth:`ServerLog.check`).
    """
    contexts, watches = [], []
    server.log.mark()

    def _open(url=None, **kw):
        return new_page(browser, url or server, watches, contexts, **kw)

    yield _open
    problems = [p for w in watches for p in w.problems]
    for ctx in contexts:
        ctx.close()
    assert not problems, problems
    server.log.check()


@pytest.fixture
def open_page(browser, server):
    """``open_page(url=None)``: a fresh, watched page (new context, new session) per call."""
    with watched_pages(browser, server) as _open:
        yield _open


def _wait_idle(page, timeout=30.0):
    """Wait until the streamed run is complete (the status line reports the sample count)."""
    page.wait_for_function(
        "() => Bokeh.documents[0].get_model_by_name('run').data.t.length == 5000 "
        "&& !window.__deepText().includes('computing…')", timeout=timeout * 1000)
    time.sleep(0.3)


def _wait_new_run(page, before):
    """Wait until the run source no longer starts with ``before`` (a new run arrived), then idle."""
    page.wait_for_function(f"() => Bokeh.documents[0].get_model_by_name('run').data.phi[1] != {before!r}",
                           timeout=60_000)
    _wait_idle(page)


def _col(page, name, source="run", n=None):
    js = f"() => Array.from(Bokeh.documents[0].get_model_by_name('{source}').data['{name}'])"
    arr = np.array(page.evaluate(js), dtype=float)
    return arr if n is None else arr[:n]


def _text(page, css):
    return page.locator(css).first.evaluate("(e) => window.__deepText(e)")


def _press_slider(page, name, key="ArrowRight"):
    before = page.evaluate("() => Bokeh.documents[0].get_model_by_name('run').data.phi[1]")
    h = page.locator(f".ctl-{name} input[type=range]").first
    h.focus()
    h.press(key)
    page.wait_for_function(f"() => Bokeh.documents[0].get_model_by_name('run').data.phi[1] != {before!r}",
                           timeout=30_000)
    _wait_idle(page)
