"""The dashboard's logic driven through its param state, with no server and no browser."""

from __future__ import annotations

import asyncio
import io
import json
import time
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from bokeh.document import Document
from panel.io.state import set_curdoc
from PIL import Image

from pendabsorb import Parameters
from pendabsorb import service as svc
from pendabsorb.model.parameters import load_parameters
from pendabsorb.model.presets import PRESETS
from pendabsorb.ui import App, LabState
from pendabsorb.ui.runner import first_chunks


@pytest.fixture
def app():
    """A fresh page for each test (a test that moves a control leaves nothing to the next)."""
    a = App(t_end=40.0, points=801)
    yield a
    a._shutdown()


def test_default_state_is_the_primary_preset():
    assert LabState().to_parameters() == Parameters.preset("primary", "centered")


def test_scaled_entry_maps_hatted_values_by_powers_of_eps():
    st = LabState(eps=0.05, c1_hat=2.0, c2_hat=0.3, f_hat=1.5, a_hat=0.7, b_hat=0.2, gamma0=0.4, xi0=-0.6)
    p = st.to_parameters()
    I = p.ell**2 * (p.m + p.M)  # C1 = c1 ell^2 (m+M), F = f ell^2 (m+M) (Eq. 5)
    assert p.C1 == pytest.approx(2.0 * 0.05**2 * I, rel=1e-12)
    assert p.C2 == pytest.approx(0.3 * 0.05**2 * p.m, rel=1e-12)
    assert p.F == pytest.approx(1.5 * 0.05**3 * I, rel=1e-12)
    assert (p.a, p.b) == pytest.approx((0.7 * 0.05**3, 0.2 * 0.05**3), rel=1e-12)
    assert (p.phi0, p.u0) == pytest.approx((0.02, -0.03), rel=1e-12)


def test_physical_entry_uses_si_values():
    st = LabState(entry="physical", C1=0.02, F=0.004, phi0=0.07, eps=0.2)
    p = st.to_parameters()
    assert (p.C1, p.F, p.phi0, p.eps) == (0.02, 0.004, 0.07, 0.2)
    assert p.scaled.gamma0 == pytest.approx(0.07 / 0.2)


def test_initial_run_fills_every_view(app):
    d = app.time.run.data
    assert len(d["t"]) == 801 and np.all(np.isfinite(d["phi"]))
    np.testing.assert_allclose(d["t"], np.linspace(0, 40, 801))
    assert d["phi"][0] == pytest.approx(app.params.phi0)
    assert len(app.mechanism.ellipse.data["x"]) > 0
    assert len(app.resonance.operating.data["x"]) == 1
    assert "ω₁" in app.info.table.object and "Routh" in app.equations.latex.object
    assert app.result is not None and not app.error.visible


def test_eps_changes_the_curves(app):
    before = np.array(app.time.run.data["phi"])
    app.state.eps = 0.05
    after = np.array(app.time.run.data["phi"])
    # scaled entry: phi(0) = eps gamma0, so the initial angle halves with eps (docs/physics.md §4)
    assert after[0] == pytest.approx(0.5 * before[0])
    assert app.params.eps == 0.05
    assert np.all(np.isfinite(app.time.run.data["phi_m"]))


def test_invalid_value_shows_error_and_keeps_last_plots(app):
    good = app.params
    data = app.time.run.data["phi"]
    app.state.k1 = -5.0
    assert app.error.visible and "k1" in app.error.object and "&gt; 0" in app.error.object  # HTML-escaped
    assert app.params == good and app.time.run.data["phi"] is data
    app.state.k1 = 20.0  # the page keeps working
    assert not app.error.visible and app.params == good


def test_preset_switch_sets_parameters_and_resonance(app):
    app.controls.w_preset.value = "saturation"
    assert app.state.preset == "saturation"
    assert app.params == Parameters.preset("saturation", app.state.model)
    assert app.state.resonance == PRESETS["saturation"].resonance
    assert "Saturation" in app.info.preset_note.object
    app.state.model = "exact"  # untouched preset: re-tuned to the new model's frequencies
    w1, w2 = app.params.omega_linear("exact")
    assert app.params.Omega == pytest.approx(w2, rel=1e-12)
    assert w2 == pytest.approx(2 * w1, rel=1e-9)
    assert "Lagrange" in app.info.model_note.object
    app.state.model = "centered"
    app.controls.w_preset.value = "primary"
    assert app.params == Parameters.preset("primary", "centered")


def test_entry_switch_keeps_parameters_and_shows_other_form(app):
    p = app.params
    app.state.entry = "physical"
    assert app.params == p and app.state.C1 == pytest.approx(p.C1)
    assert "Scaled values" in app.info.other_form.object
    app.state.C1 = 2 * p.C1
    assert app.state.c1_hat == pytest.approx(2 * p.scaled.c1_hat)
    app.state.entry = "scaled"
    assert app.params.C1 == pytest.approx(2 * p.C1)
    assert "Physical values" in app.info.other_form.object
    app.state.c1_hat = p.scaled.c1_hat
    assert app.params.C1 == pytest.approx(p.C1)


def _shown_controls(column):
    return [control.css_classes[0].removeprefix("ctl-") for control in column.objects]


def test_hidden_controls_are_built_when_first_shown():
    from pendabsorb.ui.state import PHYSICAL, SCALED
    from pendabsorb.ui.views.controls import MECHANISM

    app = App(t_end=20.0, points=201)
    effects, initial = SCALED[:5], SCALED[5:]
    assert initial == ("gamma0", "dgamma0", "xi0", "dxi0")
    # the inactive entry form and the collapsed cards carry no widgets until shown
    assert _shown_controls(app.controls._scaled_col) == list(effects) and app.controls._physical_col.objects == []
    assert app.controls._scaled_init.objects == [] and app.controls._physical_init.objects == []
    assert app.controls._mechanism.objects == [] and not set(PHYSICAL + MECHANISM + initial) & set(app.controls.widgets)
    app.controls._initial_card.collapsed = False  # opened: the active form's initial state is built
    assert _shown_controls(app.controls._scaled_init) == list(initial) and app.controls._physical_init.objects == []
    assert [app.controls.widgets[k].value for k in initial] == pytest.approx([getattr(app.state, k) for k in initial])
    app.state.entry = "physical"
    assert _shown_controls(app.controls._physical_col) == list(PHYSICAL[:5]) and app.controls._physical_col.visible
    assert _shown_controls(app.controls._physical_init) == list(PHYSICAL[5:]) and app.controls._physical_init.visible
    assert not app.controls._scaled_init.visible
    w = app.controls.widgets["C1"]
    assert [app.controls.widgets[k].value for k in PHYSICAL] == pytest.approx([getattr(app.state, k) for k in PHYSICAL])
    w.value = 0.3  # what a commit in the page does: the late-built control drives the state
    assert app.state.C1 == 0.3
    app.state.C1 = 0.4
    assert w.value == 0.4
    w.value = 3.0  # beyond the control's range (the box refuses it; sent by other means it changes nothing)
    assert app.state.C1 == 0.4 and w.value == 0.4
    assert app.error.visible and "C1 = 3: allowed is a number from 0 to 1" in app.error.object
    app.state.M = 25.0  # beyond the slider's soft range (0.1..10 kg), set while the slider does not exist
    card = app._layout[0][4]
    assert card.title == "5. Mechanism"
    card.collapsed = False
    assert _shown_controls(app.controls._mechanism) == list(MECHANISM)
    assert app.controls.widgets["M"].end >= 25.0
    shown = [app.controls.widgets[k].value for k in MECHANISM]
    assert shown == pytest.approx([getattr(app.state, k) for k in MECHANISM])


def test_locked_toggle_overlays_locked_response(app):
    assert np.all(np.isnan(app.time.run.data["phi_l"]))
    app.state.locked = True
    d = app.time.run.data
    assert d["phi_l"].dtype == np.float32  # plotted in float32; the reference is float64
    ref = svc.locked_response(app.params, app.state.model, app.result.full["t"])
    np.testing.assert_allclose(d["phi_l"], ref[:, 0], rtol=2e-7, atol=1e-7 * np.max(np.abs(ref[:, 0])))
    assert all(r.visible for r in app.time.locked_renderers)
    app.state.locked = False
    assert not any(r.visible for r in app.time.locked_renderers)


def test_tap_on_resonance_curve_sets_parameter(app):
    app.state.vary = "Omega1"
    app._on_tap(SimpleNamespace(x=2.6))
    assert app.params.Omega1 == pytest.approx(2.6) and app.state.Omega1 == pytest.approx(2.6)
    app.controls.w_preset.value = "free"
    app.controls.w_preset.value = "primary"


def test_downloads_are_well_formed(app):
    text = app.downloads.csv_text()
    rows = list(filter(None, text.splitlines()))
    header = rows[0].split(",")
    assert header[:5] == ["t", "phi", "dphi", "u", "du"]
    arr = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    assert arr.shape == (801, len(header))
    np.testing.assert_allclose(arr[:, 0], np.linspace(0, 40, 801), rtol=1e-9)
    p, model = load_parameters(json.loads(app.downloads.json_text()))
    # the download's numbers are rounded to 12 significant digits (no 0.015000000000000003)
    assert model == app.state.model
    for k, v in app.params.as_dict().items():
        assert getattr(p, k) == pytest.approx(v, rel=1e-11, abs=1e-300), k
    img = Image.open(io.BytesIO(app.downloads.png_bytes()))
    assert img.format == "PNG" and img.size == (900, 620)
    assert len(img.getcolors(maxcolors=100000) or []) > 2  # something was drawn


def _run_pending(doc, done):
    for cb in [cb for cb in list(doc.callbacks.session_callbacks) if id(cb) not in done]:
        done.add(id(cb))
        cb.callback()


def _drain(app, doc, done, until):
    """Run the doc's pending callbacks (as the server's event loop would) until ``until()``
    (the helper process's curve posts to the doc from the pool's thread; up to 2 min on a loaded
    machine, its first spawn included)."""
    deadline = time.monotonic() + 120
    while not until() and time.monotonic() < deadline:
        app._executor.submit(lambda: None).result(timeout=60)  # the worker has posted what it had
        pending = [cb for cb in list(doc.callbacks.session_callbacks) if id(cb) not in done]
        for cb in pending:
            done.add(id(cb))
            cb.callback()
        if not pending:
            time.sleep(0.05)


def test_stale_chunks_are_never_applied():
    doc = Document()  # later chunks are computed in the session's worker thread and posted to doc
    a = App(sync=False, doc=doc, t_end=100.0, points=3001)
    # first samples at once: the page is built with the first chunk in it (later chunks are only
    # posted to the doc by the worker, so this count does not race with them)
    assert len(a.time.run.data["t"]) == svc.ServiceOptions().first_chunk
    done = set()
    _run_pending(doc, done)
    a.state.eps = 0.05  # supersedes the run in flight
    _drain(a, doc, done, until=lambda: a.result is not None and a.result.request.params.eps == 0.05
           and a.counts["curves"] >= 1)
    assert a.counts["stale_dropped"] >= 1  # the old run's next chunk arrived and was dropped
    d = a.time.run.data
    assert len(d["t"]) == 3001 and a.result.request.params.eps == 0.05
    ref = svc.SimulationService().run(a.request())
    np.testing.assert_array_equal(d["phi"], ref.full["phi"].astype(np.float32))  # plotted in float32
    assert a.counts["curves"] >= 1 and len(a.resonance.curve_s.data["x"]) > 0
    a._shutdown()


def _with_eps(app, eps):
    req = app.request()
    return replace(req, params=replace(req.params, eps=eps))


def test_page_run_is_applied_by_the_locked_coroutine():
    """In a server session the page's first run is computed in the worker thread and applied by a
    coroutine the session runs holding the document lock (the browser's pull waits for it)."""
    a = App(sync=False, doc=Document(), t_end=100.0, points=3001)
    try:
        req = _with_eps(a, 0.07)
        job = a.service.submit(req)
        asyncio.run(a.runner.first_run_locked(job, a._step))  # the default budget covers the whole run
        d = a.time.run.data
        ref = svc.SimulationService().run(req)
        assert len(d["t"]) == 3001 and a.result.request == req
        np.testing.assert_array_equal(d["phi"], ref.full["phi"].astype(np.float32))
        assert not a.busy.value and "3001 samples" in a.status.object
    finally:
        a._shutdown()


def test_page_waits_for_later_chunks_only_within_its_budget():
    a = App(sync=False, doc=Document(), t_end=100.0, points=3001)
    try:
        first = first_chunks(a.service.submit(_with_eps(a, 0.06)), budget=0.0)
        assert len(first) == 1 and first[0].index == 0 and not first[0].done  # the rest streams later
        every = first_chunks(a.service.submit(_with_eps(a, 0.065)), budget=60.0)
        assert [c.index for c in every] == list(range(len(every))) and every[-1].done and len(every) > 1
    finally:
        a._shutdown()


def test_resonance_curves_kept_per_session_are_bounded():
    from pendabsorb.ui.curves import CURVES_KEPT

    app = App(t_end=20.0, points=201)
    eps = [0.05 + 0.002 * k for k in range(CURVES_KEPT + 3)]
    for e in eps:
        app.state.eps = e
    assert app.counts["curves"] >= len(eps)  # each move drew its own curve
    computed = app.mst.service.counts["curves_computed"]
    kept = app.curve
    app.state.eps = eps[-2]  # a recent value again: drawn from the cache, not recomputed
    assert app.mst.service.counts["curves_computed"] == computed and app.curve is not kept
    app.state.eps = eps[-1]
    assert app.curve is kept  # the newest curve was kept too
    app.state.eps = 0.05  # the oldest went first: computed again
    assert app.mst.service.counts["curves_computed"] == computed + 1
    app._shutdown()


def _session_doc():
    """A Document that claims a browser session (Panel defers onload callbacks for it)."""
    request = SimpleNamespace(arguments={}, headers={}, cookies={}, uri="/", path="/", host="localhost",
                              protocol="http")
    ctx = SimpleNamespace(session=SimpleNamespace(_subscribed_connections=set()), server_context=None, id="s",
                          request=request)
    doc = Document()
    doc._session_context = lambda: ctx  # Document holds a weak reference to its context
    return doc


# the views below the first screen: phase portraits, mechanism + resonance curve, the Poincaré card,
# the equations, the convergence table ("Watch it converge")
BELOW_VIEWS = 5


def test_views_below_the_first_screen_are_built_when_first_shown():
    doc = _session_doc()
    with set_curdoc(doc):
        app = App(t_end=20.0, points=201)
        root = app._layout.get_root(Document())
    try:
        assert not app.sync and app._has_session
        # the page's first document: the first screen only, nothing below it built yet
        assert app._below.objects == [] and app._full is None and not app.resonance.built
        assert {f.id for f in app.time.time_figures} <= {m.id for m in root.references()}
        with set_curdoc(doc):
            app.show_below()  # what Panel's onload does once the browser has drawn the first screen
        assert app.resonance.built and app._full is not None and len(app._below.objects) == BELOW_VIEWS
        built = list(app._below.objects)
        full = app.full
        with set_curdoc(doc):
            app.show_below()
        assert app._below.objects == built and app.full is full  # built once
    finally:
        app._shutdown()


def test_using_the_full_curves_first_builds_the_views_below():
    doc = _session_doc()
    with set_curdoc(doc):
        app = App(t_end=20.0, points=201)
        try:
            full = app.full  # e.g. the resonance curve after the pause, before the page reported drawn
            assert app.resonance.built and full is app._full and app._below.objects == []
            app.show_below()
            assert app.full is full and len(app._below.objects) == BELOW_VIEWS
        finally:
            app._shutdown()
