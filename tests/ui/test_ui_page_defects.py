"""Defects a new user found on the page, checked on the session's objects (no browser).

Pages opened from an address are built as a server builds them: a Document whose session
context carries the request (its URI holds the query).  What is asserted is what the user reads:
the message words, the controls' values, the address the page writes.
"""

from __future__ import annotations

import time
from types import SimpleNamespace
from urllib.parse import parse_qsl

import numpy as np
from bokeh.document import Document

from pendabsorb.model.presets import PRESETS
from pendabsorb.ui import App
from pendabsorb.ui.state import LabState, parse_url


def _page(query: str, **values) -> App:
    """The App a server builds for ``GET /app?<query>`` (its first run is left unapplied)."""
    request = SimpleNamespace(arguments={}, headers={}, cookies={}, uri="/app?" + query, path="/app",
                              host="localhost", protocol="http")
    ctx = SimpleNamespace(session=SimpleNamespace(_subscribed_connections=set()), server_context=None, id="s",
                          request=request)
    doc = Document()
    doc._session_context = lambda: ctx  # Document holds a weak reference to its context
    app = App(doc=doc, t_end=20.0, points=201, **values)
    app._shutdown()
    return app


def _note(app) -> str:
    return app.url_note.object if app.url_note.visible else ""


DEFAULTS = LabState()


def test_valid_keys_are_applied_and_each_invalid_one_is_named_once():
    app = _page("eps=abc&M=3")
    assert app.state.M == 3.0 and app.state.eps == DEFAULTS.eps
    note = _note(app)
    assert note.count("Not applied") == 1 and "eps = &#x27;abc&#x27;" in note and "0.01 to 0.5" in note
    assert "M" not in note.split("Not applied from the page address:")[1].split("Everything")[0].replace(
        "Omega", "")


_REFUSED = [  # (query part, key named, words naming what it allows)
    ("points=1e12", "points", "points = &#x27;1e12&#x27; (a whole number from 100 to"),
    ("full_points=2.5", "full_points", "full_points = &#x27;2.5&#x27; (a whole number from 10 to 400)"),
    ("model=<script>", "model", "model = &#x27;&lt;script&gt;&#x27; (one of printed, centered, exact, linear)"),
    ("locked=maybe", "locked", "locked = &#x27;maybe&#x27; (true or false)"),
    ("vary=__class__", "vary", "(one of Omega1, Omega, F, a, b)"),
    ("t_end=30&t_end=40", "t_end", "t_end (given 2 times"),
    ("k1=%EF%BC%92%EF%BC%90", "k1", "(a number from 0.5 to 500 N/m)"),  # full-width digits
    ("Omega=%E2%88%9E", "Omega", "(a number from 0 to 20 rad/s)"),  # the infinity sign
    ("ell=nan", "ell", "ell = &#x27;nan&#x27; (a number from 0.05 to 5 m)"),
    ("c1_hat=-1", "c1_hat", "c1_hat = &#x27;-1&#x27; (a number from 0 to 10)"),  # as typed, not its twin C1
    ("colour=blue", "colour", "colour (not a setting of this page)"),
    ("eps=" + "9" * 5000, "eps", "eps (a value of 5000 characters; a number from 0.01 to 0.5)"),
]


def test_each_refused_url_value_is_named_with_what_it_allows():
    """Every refused key of one address in one message; the valid key next to them is applied and
    nothing else changes (one bad value dropped the whole address, in silence)."""
    app = _page("&".join(q for q, _k, _w in _REFUSED) + "&M=3")
    note = _note(app)
    assert note.count("Not applied") == 1
    for _q, key, words in _REFUSED:
        assert words in note, (key, note)
    assert app.state.M == 3.0 and (app.state.points, app.state.t_end) == (201, 20.0)  # as the page was built
    for k in ("eps", "model", "locked", "vary", "k1", "c1_hat", "Omega", "ell"):
        assert getattr(app.state, k) == getattr(DEFAULTS, k), k


def test_physical_values_alone_select_the_physical_form_and_mixed_forms_say_why_not():
    app = _page("C1=0.03")
    assert app.state.entry == "physical" and app.params.C1 == 0.03 and not _note(app)
    app = _page("entry=scaled&C1=0.03")
    note = _note(app)
    assert "C1" in note and "physical entry form" in note and "entry=physical" in note
    assert app.params.C1 == DEFAULTS.request().params.C1


def test_values_that_clash_together_keep_the_defaults_and_say_so():
    app = _page("preset=free&u0=0.45&entry=physical&k2=-10")  # each in range; the spring's well is smaller
    note = _note(app)
    assert "taken together" in note and "u0" in note
    assert app.state.preset == DEFAULTS.preset and app.params == DEFAULTS.request().params


def test_the_written_address_reads_back_to_the_same_state():
    app = _page("preset=internal-2to1&model=exact&eps=0.12&locked=true&t_end=150&vary=F")
    q = dict(parse_qsl(app.url_query()))
    assert q["preset"] == "internal-2to1" and q["model"] == "exact" and q["eps"] == "0.12"
    assert q["locked"] == "true" and q["t_end"] == "150" and q["vary"] == "F"
    assert q["resonance"] == PRESETS["internal-2to1"].resonance
    values, problems = parse_url(app.url_query())
    assert not problems
    again = _page(app.url_query())
    assert again.params == app.params and again.state.vary == "F" and again.state.locked


def _run_until_result(app, doc):
    done: set = set()
    while app.result is None or app.busy.value:
        app._executor.submit(lambda: None).result(timeout=60)
        for cb in [cb for cb in list(doc.callbacks.session_callbacks) if id(cb) not in done]:
            done.add(id(cb))
            cb.callback()


def test_locked_toggle_shows_the_overlay_in_its_own_handler():
    """Ticking "show response with absorber locked" drew nothing until the next change: the
    overlay now appears with the click (before any later tick of the server's loop), and goes
    with the next click."""
    from pendabsorb import service as svc

    doc = Document()
    app = App(sync=False, doc=doc, t_end=20.0, points=201)
    try:
        _run_until_result(app, doc)
        assert not any(r.visible for r in app.time.locked_renderers)
        app.state.locked = True  # no callback of the document has run since
        d = app.time.run.data
        ref = svc.locked_response(app.params, app.state.model, app.result.full["t"])
        np.testing.assert_allclose(d["phi_l"], ref[:, 0], rtol=2e-7, atol=1e-7 * np.max(np.abs(ref[:, 0])))
        assert all(r.visible for r in app.time.locked_renderers)
        app.state.locked = False
        assert not any(r.visible for r in app.time.locked_renderers)
    finally:
        app._shutdown()


def test_pivot_and_saturation_presets_draw_the_curve_of_their_own_drive():
    """The pivot and saturation presets drive at Ω (Ω₁ = 0), but their curve stayed on Ω₁: an
    empty plot with a lone star.  Loading one now puts its drive on the curve's axis."""
    app = App(t_end=20.0, points=201)
    for name, vary, label in (("pivot", "Omega", "Ω (rad/s)"), ("saturation", "a", "a (m)")):
        app.controls.w_preset.value = name
        assert app.state.vary == vary == PRESETS[name].curve_vary
        assert app.resonance.figure.xaxis[0].axis_label == label
        x = app.resonance.curve_s.data["x"]
        y = app.resonance.curve_s.data["y"]
        x, y = x[np.isfinite(x)], y[np.isfinite(y)]
        v0 = getattr(app.params, vary)
        assert len(x) > 20 and x.min() <= v0 <= x.max()  # drawn over a range around the operating point
        assert np.ptp(y) > 0.1 * np.max(y)  # the amplitude changes along it (a resonance, not a flat line)
        assert app.resonance.operating.data["x"] == [v0]
        assert dict(parse_qsl(app.url_query()))["vary"] == vary
    assert app.resonance.curve_s.data["x"][np.isfinite(app.resonance.curve_s.data["x"])].min() == 0.0  # a from 0
    app.controls.w_preset.value = "primary"
    assert app.state.vary == "Omega1"


def test_numbers_shown_and_linked_carry_no_float_noise():
    """``k1=26.159999999999997`` and ``xi0=0.20000000000000004`` in the address, ``C1
    0.015000000000000003`` in the JSON download, "detuning σ −8.882e-15" in the table: each is
    shown rounded to 12 significant digits (a tuned detuning as 0); the computation keeps them."""
    import json

    app = App(t_end=20.0, points=201)
    app.state.param.update(preset="custom", k1=26.159999999999997, xi0=0.20000000000000004)
    q = dict(parse_qsl(app.url_query()))
    assert (q["k1"], q["xi0"]) == ("26.16", "0.2")
    assert app.params.k1 == 26.159999999999997  # computed with the value as set
    assert app.params.C1 == 0.015000000000000003  # eps^2 c1_hat ell^2 (m + M), in floats
    assert '"C1": 0.015,' in app.downloads.json_text() and "0000000" not in app.downloads.json_text()
    assert json.loads(app.downloads.json_text())["parameters"]["k1"] == 26.16
    app.controls.w_preset.value = "primary"  # Omega1 tuned to omega1: its detuning is 0 up to rounding
    row = next(r for r in app.info.table.object.split("<tr>") if "Ω₁ = ω₁ + ε²σ₁" in r)
    assert row.endswith("<td>0</td></tr>") or "<td>0</td></tr></tbody>" in row, row


def _page_texts(app) -> str:
    parts = [app.resonance.curve_msg.object, app.info.validity.object, app.equations.latex.object, app.status.object]
    if app.error.visible:
        parts.append(app.error.object)
    return "\n".join(str(p) for p in parts)


def test_views_that_do_not_apply_say_why_in_words_never_an_exception_text():
    """"Matrix is singular to machine precision." (free preset) and "model = 'linear' is not
    allowed…" for a model the page offers reached users; each view now says in words why it
    does not apply."""
    app = App(t_end=20.0, points=201)
    app.controls.w_preset.value = "free"
    text = _page_texts(app)
    assert "Matrix" not in text and "singular" not in text
    assert "no steady forced response" in app.resonance.curve_msg.object
    app.controls.w_preset.value = "primary"
    app.state.model = "linear"
    text = _page_texts(app)
    assert "not allowed" not in text and "linear" in app.info.model_note.object.lower()
    assert "does not apply to the linear model" in app.resonance.curve_msg.object
    assert "does not apply to the linear model" in app.info.validity.object
    assert "linear model has no nonlinear terms" in app.equations.latex.object
    assert len(app.time.run.data["t"]) == 201 and not app.error.visible  # the numerical run is shown
    app.state.model = "centered"
    app.state.k1 = -5.0  # a value the core refuses: named with its range, in words
    assert "k1 = -5: allowed is k1 &gt; 0" in app.error.object and "is not allowed" not in app.error.object
    app.state.k1 = 20.0
    from pendabsorb.service.curves import CurveRequest, CurveResult

    req = CurveRequest(app.params, "centered", "primary", "Omega1", 2.0, 3.0)
    error = RuntimeError("Matrix is singular to machine precision.")
    app.mst.apply_curve(CurveResult(req, None, "failed", str(error), error))
    assert "Matrix" not in app.resonance.curve_msg.object and "could not be followed" in app.resonance.curve_msg.object


class _Unpicklable(Exception):
    """Like ParameterError before it pickled: unpickling calls __init__ with the message alone."""

    def __init__(self, name, allowed):
        super().__init__(f"{name}: {allowed}")


def _failing_job(_arg):
    raise _Unpicklable("model", "one of printed, centered, exact")


def _slow_job(arg):
    import time

    time.sleep(1.5)
    return arg * 2


def test_one_sessions_failing_helper_job_leaves_another_sessions_job_intact():
    """The helper pool is shared by every session: a job failing with an exception that cannot
    be unpickled broke the pool, and another student's job in flight failed with it ("A process
    in the process pool was terminated abruptly").  Now the other job completes with its result,
    and the failing session gets its own failure."""
    import threading

    from pendabsorb.service import workers

    docs = [Document(), Document()]
    apps = [App(sync=False, doc=d, t_end=10.0, points=101) for d in docs]
    got: dict = {}
    try:
        # one helper process by default: the failing job runs first, the other waits in the queue
        apps[1].runner.in_helper(_failing_job, None, lambda out: got.setdefault("failing", out))
        apps[0].runner.in_helper(_slow_job, 21, lambda out: got.setdefault("slow", out))
        done: set = set()
        for _ in range(1200):  # the helpers start (spawn) and run both jobs: up to ~2 min on a loaded machine
            for d in docs:
                for cb in [cb for cb in list(d.callbacks.session_callbacks) if id(cb) not in done]:
                    done.add(id(cb))
                    cb.callback()
            if len(got) == 2:
                break
            time.sleep(0.1)
        assert got.get("slow") == 42, got
        assert isinstance(got.get("failing"), Exception) and "_Unpicklable" in str(got["failing"]), got
        served, answer = threading.Event(), []
        workers.submit(abs, -3, lambda out: (answer.append(out), served.set()))
        assert served.wait(120) and answer == [3]  # the pool still serves
    finally:
        for a in apps:
            a._shutdown()


def _peak(p, model):
    from pendabsorb import perturbation

    w1 = p.omega_linear(model)[0]
    half = max(8 * p.eps**2, 0.02)
    c = perturbation.resonance_curve(p, model=model, resonance="primary", vary="Omega1", start=w1 - half,
                                     stop=w1 + half, points=120)
    xs = np.concatenate([np.asarray(b.values, float) for b in c.branches])
    amps = np.concatenate([np.asarray(b.phi_amp, float) for b in c.branches])
    return w1, float(xs[np.nanargmax(amps)])


def test_preset_texts_say_what_the_computation_shows():
    """"primary" said the curve bends (softening) while the MST, the Floquet orbits and the CLI
    put its fold above omega1; "free" promised an energy the page does not show."""
    from pendabsorb.model.presets import preset

    text = PRESETS["primary"].description
    for model in ("centered", "exact", "printed"):
        w1, peak = _peak(preset("primary", model), model)
        leans_right = peak > w1
        assert leans_right == (model != "printed"), (model, w1, peak)
    assert "softening" not in text and "hardening" in text and "printed model it leans slightly left" in text
    free = PRESETS["free"].description
    assert "energy" not in free.lower() and "nothing decays" in free
    app = App(t_end=200.0, points=2001)
    app.controls.w_preset.value = "free"
    env = np.asarray(app.time.run.data["env1"], float)
    n = len(env)
    first, last = np.nanmean(env[n // 8: n // 4]), np.nanmean(env[3 * n // 4:])
    assert 0.8 < last / first < 1.25  # the envelope keeps its level, as the text says
    assert "no steady forced response" in app.resonance.curve_msg.object  # and there is no resonance curve


def test_validity_recommends_the_ordering_when_a_hatted_value_is_far_from_order_one():
    """ĉ2 = 20 (c2 = 0.05 held at ε = 0.05): the alert names the absorber damping once and
    recommends ordering c2 at ε (the rule of docs/physics.md §6), not a second warning in other
    words from a threshold of the page's own."""
    app = App(t_end=20.0, points=201, eps=0.05, c2_hat=20.0)
    try:
        text = app.info.validity.object
        assert app.info.validity.alert_type == "warning"
        assert text.count("c2_hat = 20") == 1 and "Order c2 at eps" in text
    finally:
        app._shutdown()
