"""Scenario suite: every preset used the way a class uses the page, in a real browser.

One server and one browser for the module, a fresh page (browser context, so a fresh session)
per scenario, one scenario per preset.  Each step asserts what a user sees -- the menus, the
resonance curve's axis label and number of points, the star, the texts in words, the address --
and waits on the Bokeh document's state (``wait_for_function``), never on a fixed sleep.  The
server's log is checked after each scenario (tests/browser_support.py): a traceback or an ERROR
line fails it, as do console errors and requests leaving 127.0.0.1.

Steps of a scenario (preset P):

1. load ``?preset=P`` alone: the menus, numbers and resonance set are P's, the curve is drawn
   against the parameter P drives, the address holds P;
2. open the Poincaré card: the section has its points and a verdict in words (the known kind of
   P's motion);
3. full equations: Compute (continuation) then Cancel (and, for the default preset, Compute to
   the end), the sweep (its default points) then Cancel: counts agree with the points drawn,
   messages in words, no jump from a cancelled sweep;
4. ``vary`` through each choice: the axis label follows, the curve has points (or says in words
   why not), the star lies on the axis range;
5. each model, and each resonance set P offers: the curve or a message in words;
6. the locked-absorber overlay on, then off: its lines appear and go;
7. bad values in every number box: a non-number is flagged in its box and never sent; a value
   out of range (every box for the default preset, two for the others) names the parameter and
   the range, and the plots keep the last good values;
8. the address copied right after a change opens, in a fresh page, the same state: every
   control and the plots' data.

66 items (6 presets x 11 steps); 8 min at load average ~4.5 (13 min at ~7) on the 2-core machine shared with
other work (page loads of 10-25 s dominate), about 3.5 min for two presets at load ~6.
"""

from __future__ import annotations

import re
import time
from urllib.parse import parse_qs, urlparse

import numpy as np
import pytest
from browser_support import BELOW, READY, new_page

from pendabsorb.model.presets import PRESETS

pytestmark = pytest.mark.ui

pytest.importorskip("playwright.sync_api")

VARY_LABEL = {"Omega1": "Ω₁ (rad/s)", "Omega": "Ω (rad/s)", "F": "F* (N m)", "a": "a (m)", "b": "b (m)"}
MODELS = ("printed", "centered", "exact", "linear")
# the parameter each preset drives (its resonance curve's natural abscissa): the torque's
# frequency; the pivot's for the pivot-driven pendulum; the pivot's vertical amplitude a for saturation
# (the absorber's amplitude capped past a threshold): Omega1 = 0 in both
DRIVE = {"free": "Omega1", "primary": "Omega1", "internal-1to1": "Omega1", "internal-2to1": "Omega1",
         "pivot": "Omega", "saturation": "a"}
# the section's verdict from the preset's initial state, 500 periods (the card's defaults); known
# from the physics of each preset (model/presets.py, docs/physics.md §5): a damped forced response settles to
# the forcing period; the 2:1 preset exchanges energy slowly (a closed curve); saturation answers
# at Omega/2
SECTION = {"primary": "one point (period T)", "internal-1to1": "one point (period T)",
           "internal-2to1": "quasi-periodic", "pivot": "one point (period T)", "saturation": "period-2T"}
# raw internal texts a user must never be shown
RAW = re.compile(r"Traceback|Error:|is not allowed|lam = |singular|_pending_writes|nan\b")

LAB_JS = """
window.__lab = (() => {
  const all = () => [...Bokeh.documents[0].all_models];
  const byClass = (c) => all().find((m) => Array.isArray(m.css_classes) && m.css_classes.includes(c));
  const text = (c) => { const m = byClass(c); return m ? String(m.text ?? '') : '' };
  const src = (n) => Bokeh.documents[0].get_model_by_name(n);
  const curveFig = () => all().find((m) => m.title && m.title.text && m.title.text.startsWith('Resonance curve'));
  const xlabel = () => curveFig().below.find((a) => a.axis_label !== undefined).axis_label;
  const idle = () => {
    const spin = byClass('loader');
    return !(spin && spin.css_classes.includes('spin')) && /^\\d+ samples/.test(text('status-line'))
      && !text('status-line').includes('computing')
      && !text('curve-msg').includes('computing');
  };
  const len = (n, k = 'x') => { const s = src(n); return s ? s.data[k].length : -1 };
  // the first element matching css, searched through every shadow root (Panel renders in them)
  const deep = (css, root = document) => {
    const hit = root.querySelector(css);
    if (hit) return hit;
    for (const e of root.querySelectorAll('*')) {
      if (e.shadowRoot) { const h = deep(css, e.shadowRoot); if (h) return h; }
    }
    return null;
  };
  const note = (name) => { const e = deep(`.ctl-${name}`); const n = e && (e.shadowRoot || e).querySelector('.note');
                           return n ? n.textContent : '' };
  // the number boxes on the page now: hosts (at any shadow depth) whose root holds an input.box
  const boxes = (root = document, out = []) => {
    for (const e of root.querySelectorAll('*')) {
      if (e.shadowRoot) {
        if (e.shadowRoot.querySelector(':scope > input.box, .top > input.box')) {
          const c = [...e.classList].find((k) => k.startsWith('ctl-'));
          if (c) out.push(c.slice(4));
        }
        boxes(e.shadowRoot, out);
      }
    }
    return out;
  };
  return {byClass, text, src, xlabel, idle, len, all, deep, note, boxes};
})();
"""


def _preset_sets(name: str) -> list[str]:
    """The resonance sets a preset offers: its own and each of its parts (in the page's menu)."""
    own = PRESETS[name].resonance
    parts = own.split(",")
    return list(dict.fromkeys(parts + [own])) if len(parts) > 1 else [own]


class Lab:
    """A user at one page: actions, and what the page shows (read from the Bokeh document)."""

    def __init__(self, page):
        self.page = page

    # ---- reading ------------------------------------------------------------------------------
    def js(self, expr, arg=None):
        return self.page.evaluate(expr, arg)

    def text(self, css_class):
        return self.js("(c) => window.__lab.text(c)", css_class)

    def col(self, source, key):
        return np.array(self.js("([s, k]) => Array.from(window.__lab.src(s).data[k])", [source, key]), dtype=float)

    def n(self, source, key="x"):
        return self.js("([s, k]) => window.__lab.len(s, k)", [source, key])

    def select(self, name):
        return self.page.locator(f".ctl-{name} select").first.input_value()

    def box(self, name):
        return self.page.locator(f".ctl-{name} input.box").first

    def query(self):
        return {k: v[0] for k, v in parse_qs(urlparse(self.page.url).query).items()}

    def wait(self, js, timeout=60_000):
        self.page.wait_for_function(js, timeout=timeout, polling=50)

    def settle(self, timeout=60_000):
        """Until the run, the curve and the spinner are at rest (no computation going on)."""
        self.wait("() => window.__lab.idle()", timeout)

    CURVE_SIG = ("() => { const s = window.__lab.src('curve_s').data, u = window.__lab.src('curve_u').data; "
                 "return JSON.stringify([window.__lab.text('curve-msg'), s.x.length, s.x[0], s.y[0], u.x.length, "
                 "u.y[0]]) }")

    def curve_sig(self):
        return self.js(self.CURVE_SIG)

    def wait_new_curve(self, before, same_ok_after=10_000):
        """Until the resonance curve (or its message) is not the one ``before`` any more, then at rest.

        A change may leave the curve as it was (the 1:1 internal resonance does not alter the
        primary curve at this order): after ``same_ok_after`` ms at rest with the same curve, that
        is the answer."""
        from playwright.sync_api import TimeoutError as PwTimeout

        try:
            self.wait(f"() => ({self.CURVE_SIG})() != {before!r} "
                      "&& !window.__lab.text('curve-msg').includes('computing')", same_ok_after)
        except PwTimeout:
            pass
        self.settle()

    def run_sig(self):
        return self.js("() => { const d = window.__lab.src('run').data; return [d.phi[1], d.phi[d.phi.length - 1], "
                       "d.t.length] }")

    # ---- acting ---------------------------------------------------------------------------------
    def choose(self, name, value):
        self.page.locator(f".ctl-{name} select").first.select_option(value)

    def boxes(self):
        """Names of the number boxes on the page now (visible controls)."""
        return list(dict.fromkeys(self.js("() => window.__lab.boxes()")))


class _Scenario:
    """The page of the preset now being played (one fresh browser context per preset)."""

    name = None
    lab = None
    ctx = None
    pages: list = []
    watches: list = []


def _open_lab(browser, server, query=""):
    page = new_page(browser, f"{server}{query}", _Scenario.watches, _Scenario.pages, wait=False,
                    init_scripts=(LAB_JS,))
    page.wait_for_function(READY, timeout=180_000, polling=100)
    page.wait_for_function(BELOW, timeout=180_000, polling=100)
    return Lab(page)


def _close_scenario():
    for ctx in _Scenario.pages:
        ctx.close()
    _Scenario.pages, _Scenario.watches, _Scenario.name, _Scenario.lab = [], [], None, None


@pytest.fixture(scope="module", autouse=True)
def _scenarios_closed(browser):  # closed before the browser is
    yield
    _close_scenario()


@pytest.fixture
def scene(request, browser, server):
    """``(Lab, opener)`` for this item's preset: its page is opened (bare ``?preset=``) by the
    first step of the preset; each step fails on page/console errors, outside requests and
    server-log errors that happened during it (tests/browser_support.py)."""
    name = request.node.callspec.params["name"]
    if _Scenario.name != name:
        _close_scenario()
        _Scenario.name = name
    server.log.mark()
    n_problems = sum(len(w.problems) for w in _Scenario.watches)
    yield (lambda query="": _open_lab(browser, server, query))
    problems = [p for w in _Scenario.watches for p in w.problems][n_problems:]
    assert not problems, problems
    server.log.check()


# ---- steps ------------------------------------------------------------------------------------
def step_load(L, name):
    """The bare ``?preset=`` address applies the preset: menus, the resonance set, the address."""
    L.settle()
    pr = PRESETS[name]
    assert L.select("preset") == name
    assert len(L.col("run", "t")) == 5000
    assert L.text("preset-note").strip() and not RAW.search(L.text("preset-note"))
    assert L.select("resonance") == pr.resonance, "the preset's resonance set"
    q = L.query()
    assert q.get("preset") == name and q.get("resonance") == pr.resonance, q


def step_curve(L, name):
    """The curve is drawn against the parameter the preset drives, with the star on it."""
    assert L.select("vary") == DRIVE[name], f"the curve should vary what {name} drives"
    assert L.js("() => window.__lab.xlabel()") == VARY_LABEL[DRIVE[name]]
    _assert_curve_shown(L, name, star=True)


def _assert_curve_shown(L, name, star=False):
    """The resonance curve has points on the star's axis, or a message in words saying why not."""
    msg = L.text("curve-msg")
    assert not RAW.search(msg), msg
    n = L.n("curve_s") + L.n("curve_u")
    if name == "free" or L.select("model") == "linear" or L.select("resonance") == "none":
        assert n > 0 or len(msg.split()) >= 8, msg  # points, or a sentence saying why not
        return
    assert n > 0, f"no curve drawn: {msg}"
    if not star:
        return
    xs = np.concatenate([L.col("curve_s", "x"), L.col("curve_u", "x")])
    star = L.col("operating", "x")
    lo, hi = np.nanmin(xs), np.nanmax(xs)  # NaN rows separate the branches
    assert len(star) == 1 and lo - 1e-9 <= star[0] <= hi + 1e-9, (star, lo, hi)


def step_poincare(L, name):
    L.page.locator(".poincare-card .card-header").first.click()
    if name == "free":  # nothing periodic drives it: no forcing period to sample at, said in words
        L.wait("() => window.__lab.text('section-kind').length > 0 && window.__lab.src('spectrum') "
               "&& window.__lab.len('spectrum', 'omega') > 0")
        kind = L.text("section-kind")
        assert "no section" in kind and not RAW.search(kind), kind
        L.page.locator(".poincare-card .card-header").first.click()
        return
    L.wait("() => window.__lab.src('poincare') && window.__lab.len('poincare', 'phi') > 0 "
           "&& window.__lab.text('section-kind').length > 0")
    L.wait("() => window.__lab.len('poincare', 'phi') == 500")
    kind = L.text("section-kind")
    assert "500 points" in kind and not RAW.search(kind), kind
    if name in SECTION:
        assert SECTION[name] in kind, kind
    L.page.locator(".poincare-card .card-header").first.click()  # closed again: no section per later run


def _progress(L):
    return L.text("full-progress-text")


FINISHED = "() => /— (done|cancelled|stopped|failed)/.test(window.__lab.text('full-progress-text'))"


def _compute(L):
    """Press Compute and wait until the new run has started (or already ended: a new progress line),
    or the page said why it computes nothing."""
    before, msg = _progress(L), L.text("full-msg")
    L.page.locator(".full-compute button").first.click()
    L.wait(f"() => window.__lab.text('full-progress-text') != {before!r} || window.__lab.text('full-msg') != {msg!r}")


def _cancel(L):
    """Press Cancel, unless the run ended first (then the button is disabled: a user's click does nothing)."""
    from playwright.sync_api import TimeoutError as PwTimeout

    if L.js(FINISHED):
        return
    try:
        # (generous: the browser may be busy drawing the points streaming in)
        L.page.locator(".full-cancel button").first.click(timeout=20_000)
    except PwTimeout:
        assert L.js(FINISHED), ("Cancel stayed disabled while the run went on", _progress(L), L.text("full-msg"))


def step_full_curves(L, name):
    n_pts = "() => window.__lab.len('full_points')"
    finished = FINISHED
    # continuation, cancelled once points stream
    _compute(L)
    if name == "free":
        prog, msg, k = _progress(L), L.text("full-msg"), L.js(n_pts)
        assert "nothing drives this motion" in msg and k == 0 and not RAW.search(msg), msg
        return
    L.wait(f"() => ({n_pts})() > 0 || ({finished})()")
    _cancel(L)
    L.wait(finished)
    prog, msg, k = _progress(L), L.text("full-msg"), L.js(n_pts)
    assert not RAW.search(msg) and not RAW.search(prog), (prog, msg)
    assert f"{k} periodic orbits" in prog, prog  # the count is what is drawn
    if "cancelled" in prog:
        assert f"the {k} points so far are kept" in msg, msg
    if name != "primary":  # a whole branch once, for the default preset (the same code for every preset)
        return
    # to the end
    _compute(L)
    L.wait(finished, timeout=90_000)
    prog, msg, k = _progress(L), L.text("full-msg"), L.js(n_pts)
    assert "— done" in prog and f"{k} periodic orbits" in prog and " / " not in prog, prog
    assert "reached the end of the range at" in msg and not RAW.search(msg), msg
    disc = L.text("full-discrepancy")
    assert not RAW.search(disc) and "no MST branch" not in disc, disc


def step_sweep(L, name):
    """The settled sweep at its own default points, cancelled after a few values."""
    n_pts = "() => window.__lab.len('full_points')"
    finished = FINISHED
    L.choose("full-method", "settled up/down sweep")
    L.wait("() => window.__lab.byClass('ctl-full-points').value == 24")
    if name == "free":  # the page already says why it computes nothing; pressing again keeps saying it
        L.page.locator(".full-compute button").first.click()
        L.settle()
        msg = L.text("full-msg")
        assert "nothing drives this motion" in msg and L.js(n_pts) == 0 and not RAW.search(msg), msg
        return
    _compute(L)
    L.wait(f"() => ({n_pts})() >= 2 || ({finished})()")
    _cancel(L)
    L.wait(finished, timeout=90_000)
    prog, msg, k = _progress(L), L.text("full-msg"), L.js(n_pts)
    assert f"{k} / 48 sweep values" in prog and f"{k} of 48 sweep values" in msg, (prog, msg)
    if "cancelled" in prog:
        labels = L.js("() => Array.from(window.__lab.src('full_labels').data.text)")
        assert not [t for t in labels if "jump" in t], labels  # no jump from a sweep cut short
    assert not RAW.search(msg), msg


def step_vary(L, name):
    for v in [x for x in VARY_LABEL if x != DRIVE[name]] + [DRIVE[name]]:
        L.choose("vary", v)
        L.wait(f"() => window.__lab.xlabel() == {VARY_LABEL[v]!r}")
        L.settle()
        assert L.select("vary") == v and L.query().get("vary") == v
        _assert_curve_shown(L, name, star=v == DRIVE[name])


def step_models(L, name):
    for m in ("printed", "linear", "exact"):
        before, curve = L.run_sig(), L.curve_sig()
        L.choose("model", m)
        L.wait(f"() => JSON.stringify([window.__lab.src('run').data.phi[1], "
               f"window.__lab.src('run').data.phi[window.__lab.src('run').data.phi.length - 1], "
               f"window.__lab.src('run').data.t.length]) != {str(before).replace('None', 'null')!r} "
               "|| window.__lab.text('error-box').length > 0")
        if name == "free":  # no curve for any model: the same sentence each time
            L.settle()
        else:
            L.wait_new_curve(curve)
        assert L.select("model") == m
        try:  # the address follows the switch (a moment after, at most)
            L.wait(f"() => new URLSearchParams(location.search).get('model') == {m!r}", timeout=5_000)
        except Exception:
            pytest.fail(f"after switching to model {m!r} the address still says {L.query().get('model')!r}")
        assert "← in use" in L.text("info-table") and not RAW.search(L.text("model-note"))
        err = L.text("error-box")
        assert not err.strip() or not RAW.search(err), err
        _assert_curve_shown(L, name)


def step_resonance(L, name):
    for r in _preset_sets(name):  # the parts, then the preset's own set (where the page stays)
        if L.select("resonance") == r:
            continue
        curve = L.curve_sig()
        L.choose("resonance", r)
        L.wait_new_curve(curve)
        assert L.select("resonance") == r
        L.wait(f"() => new URLSearchParams(location.search).get('resonance') == {r!r}", timeout=5_000)
        _assert_curve_shown(L, name)
    assert L.select("resonance") == PRESETS[name].resonance


def step_locked(L, name):
    locked = ("() => window.__lab.all().filter((m) => m.glyph && m.glyph.y && m.glyph.y.field == 'phi_l')"
              ".map((m) => m.visible)")
    for on in (True, False):
        box = L.page.locator(".ctl-locked input").first
        box.set_checked(on)
        L.wait(f"() => ({locked})().every((v) => v === {str(on).lower()}) && ({locked})().length > 0")
        L.settle()
        assert L.query().get("locked") == str(on).lower()
        if on:
            phi_l = L.col("run", "phi_l")
            assert len(phi_l) == 5000 and np.isfinite(phi_l).sum() > 4000


def step_bad_values(L, name):
    names = L.boxes()
    assert len(names) >= 8, names
    sig = L.run_sig()
    for k in names:
        box = L.box(k)
        good = box.input_value()
        box.fill("1.2.3")
        box.press("Enter")
        note = L.page.locator(f".ctl-{k} .note").first
        assert "not a" in note.inner_text() and "1.2.3" in note.inner_text(), (k, note.inner_text())
        box.press("Escape")
        assert box.input_value() == good and note.inner_text() == ""
    assert L.run_sig() == sig  # never sent
    # out of range: every box for the default preset, the first two elsewhere (each costs a round
    # trip and a run to restore; the check is the same code path for every box)
    for k in names if name == "primary" else names[:2]:
        box = L.box(k)
        good = box.input_value()
        hi = float(L.page.locator(f".ctl-{k} input[type=range]").first.get_attribute("max"))
        bad = "1e9" if hi < 1e8 else "-1e9"
        box.fill(bad)
        box.press("Enter")
        L.wait(f"() => window.__lab.note({k!r}).length > 0 || window.__lab.text('error-box').length > 0",
               timeout=30_000)
        shown = (L.page.locator(f".ctl-{k} .note").first.inner_text() + " " + L.text("error-box"))
        assert k in shown or L.page.locator(f".ctl-{k} label").first.inner_text() in shown, (k, shown)
        assert re.search(r"\d", shown) and not RAW.search(shown), (k, shown)
        assert L.run_sig() == sig, k  # the plots keep the last good values
        box.press("Escape")  # back to the value in use (a refused value was never applied)
        if L.text("error-box"):  # the page took the value and refused the set: type the good one back
            box.fill(good)
            box.press("Enter")
            L.wait("() => window.__lab.text('error-box').length == 0", timeout=30_000)
        L.settle()
        assert box.input_value() == good, k
        sig = L.run_sig()


def step_round_trip(L, open_lab, name):
    before = L.run_sig()
    h = L.page.locator(".ctl-eps input[type=range]").first
    h.focus()
    h.press("ArrowRight")
    L.wait(f"() => window.__lab.src('run').data.phi[1] != {before[0]!r}")
    url = L.page.url  # copied right after the change, as a teacher does
    L.settle()
    eps = L.box("eps").input_value()
    assert parse_qs(urlparse(url).query).get("eps") == [eps], (url, eps)
    state = _state(L)
    other = open_lab(url[url.index("?"):])
    other.settle()
    other.wait("() => window.__lab.len('curve_s') + window.__lab.len('curve_u') > 0 "
               f"|| window.__lab.text('curve-msg') == {L.text('curve-msg')!r}")
    got = _state(other)
    for k in state["controls"]:
        assert got["controls"][k] == state["controls"][k], k
    for k, a in state["data"].items():
        np.testing.assert_allclose(got["data"][k], a, rtol=1e-12, atol=1e-14, err_msg=k)


def _state(L):
    controls = {k: L.select(k) for k in ("preset", "model", "resonance", "vary", "full-method")}
    controls["locked"] = L.page.locator(".ctl-locked input").first.is_checked()
    for k in L.boxes():
        controls[k] = L.box(k).input_value()
    controls["full-points"] = L.page.locator(".ctl-full-points input").first.input_value()
    data = {f"{s}.{c}": L.col(s, c) for s, c in (("run", "phi"), ("run", "v"), ("run", "phi_m"), ("run", "phi_l"),
                                                  ("curve_s", "x"), ("curve_s", "y"), ("operating", "x"),
                                                  ("operating", "y"))}
    return {"controls": controls, "data": data}


STEPS = {"load": step_load, "curve": step_curve, "poincare": step_poincare, "full curve": step_full_curves,
         "sweep": step_sweep, "vary": step_vary, "models": step_models, "resonance": step_resonance,
         "locked": step_locked, "bad values": step_bad_values, "round trip": step_round_trip}
# steps that fail until a fix outside this suite's files lands (marked at the time of writing;
# strict: a step that passes fails the run, so each mark goes as soon as its fix is in)
KNOWN: dict = {}


def _items():
    out = []
    for name in PRESETS:
        for step in STEPS:
            why = KNOWN.get((name, step)) or KNOWN.get(("*", step))
            # one xdist group per preset: its steps run in order on one worker (tests/conftest.py)
            marks = [pytest.mark.xdist_group(f"scenarios-{name}")]
            marks += [pytest.mark.xfail(strict=True, reason=why)] if why else []
            out.append(pytest.param(name, step, marks=marks, id=f"{name}-{step}"))
    return out


TIMES: dict = {}


@pytest.mark.parametrize("name, step", _items())
def test_scenario(scene, name, step):
    t0 = time.monotonic()
    if step == "load":
        _Scenario.lab = scene(f"?preset={name}")
    L = _Scenario.lab
    if L is None:
        pytest.fail("the preset's page did not load (see its load step)")
    try:
        if step == "round trip":
            step_round_trip(L, scene, name)
        else:
            STEPS[step](L, name)
    finally:
        TIMES[(name, step)] = time.monotonic() - t0
        print(f"{name} {step}: {TIMES[(name, step)]:.1f} s")
