"""The dashboard's full-equation overlay and Poincaré/spectrum card, driven without a server.

Known answers: the streamed points against :func:`pendabsorb.dynamics.orbits.follow_orbits` called directly
on the same problem; the range against the MST curve on the page; a periodic orbit found by
shooting (:func:`pendabsorb.dynamics.orbits.periodic_orbit`) whose section must be one point and whose
spectrum must peak at the forcing frequency; synthetic sections of known kind.  Threaded runs
use a stand-in document whose ``add_next_tick_callback`` queues callbacks for the test to run
(the document thread), optionally holding the worker at its first post until released, so
cancel and supersede are tested at a known point of the run.
"""

from __future__ import annotations

import math
import queue
import threading
import time

import numpy as np
import pytest
from bokeh.plotting import figure

from pendabsorb import Parameters
from pendabsorb.dynamics.orbits import follow_orbits, periodic_orbit
from pendabsorb.dynamics.sections import classify_section
from pendabsorb.integrate import simulate
from pendabsorb.service.fullcurves import section
from pendabsorb.ui import App
from pendabsorb.ui.fullcurves import FullCurves, Target


@pytest.fixture
def app():
    """A fresh App per test (a session's state is never shared between tests)."""
    a = App(t_end=40.0, points=801)
    yield a
    a._shutdown()  # what the server does when the session closes


class GateDoc:
    """Stand-in Document: queues next-tick callbacks; the first post blocks until ``release()``."""

    def __init__(self, gated=True):
        self.q = queue.Queue()
        self.gate = threading.Event()
        if not gated:
            self.gate.set()
        self.posts = 0

    def add_next_tick_callback(self, cb):
        self.posts += 1
        self.gate.wait(30)
        self.q.put(cb)

    def release(self):
        self.gate.set()

    def pump(self, until=lambda: False, timeout=60.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if until():
                return True
            try:
                cb = self.q.get(timeout=0.05)
            except queue.Empty:
                continue
            cb()
        return until()


def _primary_target(points_range=None):
    p = Parameters.preset("primary", "centered")
    start, stop = points_range or (p.Omega1 - 0.08, p.Omega1 + 0.08)
    return Target(p, "centered", "Omega1", start, stop)


def _wait_posted(doc, n=1, timeout=30.0):
    end = time.monotonic() + timeout
    while doc.posts < n and time.monotonic() < end:
        time.sleep(0.005)
    assert doc.posts >= n


# ---- the overlay --------------------------------------------------------------------------
def test_streamed_points_equal_follow_orbits_on_the_mst_range(app):
    fc = app.full
    fc.opts.method = "periodic orbits + Floquet stability"
    fc.opts.points = 60
    fc.compute()
    tgt = app._full_target()
    if app.curve is not None:  # same x parameter and range as the MST curve on the page
        assert (app.curve.vary, app.curve.start, app.curve.stop) == (tgt.vary, tgt.start, tgt.stop)
    br = follow_orbits(tgt.params, model=tgt.model, vary=tgt.vary, start=tgt.start, stop=tgt.stop, points=60)
    d = fc.points.data
    assert fc.last["status"] == "done" and len(d["x"]) == len(br) > 20
    np.testing.assert_allclose(d["x"], br.lam, rtol=1e-12, atol=0)
    np.testing.assert_allclose(d["phi"], br.phi_amp, rtol=1e-10, atol=0)
    np.testing.assert_allclose(d["u"], br.u_amp, rtol=1e-10, atol=0)
    np.testing.assert_array_equal(d["fill"].astype(bool), br.stable)  # open markers: unstable
    assert 0 < np.count_nonzero(~br.stable) < len(br)  # the primary preset has an unstable middle branch
    # bifurcation labels at the branch's own labelled points
    want = sorted((float(br.lam[i]), {"fold": "fold", "period-doubling": "PD", "neimark-sacker": "NS"}[lab])
                  for i, lab in br.labels)
    got = sorted(zip(fc.labels.data["x"], fc.labels.data["text"]))
    assert got == want and any(t == "fold" for _, t in got)
    # the progress counts the orbits shown (not "of 60": folds add orbits), and says where it ended
    prog = fc.progress_text.object
    assert "done" in prog and f"{len(br)} periodic orbits" in prog and " / " not in prog
    assert f"Ω₁ = {br.lam[-1]:.4g}" in prog
    assert fc.progress.value == fc.progress.max
    # the continuation's own message ("reached lam = ...") is not shown: the page says it in words
    assert "lam" not in fc.message.object and "reached the end of the range at Ω₁ = " in fc.message.object
    # the MST discrepancy line (only where the perturbation engine is installed)
    if app.curve is not None:
        comp = fc.last["comparison"]
        assert comp is not None and comp["n_compared"] > 0 and math.isfinite(comp["max_rel_gap"])
        assert "max relative gap" in fc.discrepancy.object and "folds" in fc.discrepancy.object


def test_control_change_clears_the_overlay(app):
    fc = app.full
    if fc.last is None:
        fc.opts.points = 20
        fc.compute()
    assert len(fc.points.data["x"]) > 0
    gen = fc.generation
    app.state.eps = 0.105
    try:
        assert fc.generation > gen and len(fc.points.data["x"]) == 0 and fc.last is None
        assert "parameters changed" in fc.message.object
    finally:
        app.state.eps = 0.1
    # a change that leaves the curve's problem alone (the time window) keeps the points
    fc.opts.points = 20
    fc.compute()
    n = len(fc.points.data["x"])
    app.state.t_end = 41.0
    assert len(fc.points.data["x"]) == n > 0


def test_cancel_stops_within_a_few_points_and_keeps_them():
    doc = GateDoc()
    fc = FullCurves(figure(), _primary_target, doc=doc, sync=False)
    try:
        fc.opts.points = 300
        fc.compute()
        _wait_posted(doc)  # the worker is held at its first streamed point
        fc.cancel()
        n_at_cancel = len(fc.point_log)
        doc.release()
        assert doc.pump(lambda: not fc.running and fc.last is not None)
        assert fc.last["status"] == "cancelled"
        assert len(fc.point_log) - n_at_cancel <= 2
        shown = fc.points.data
        assert 1 <= len(shown["x"]) == len(fc.point_log) < 50  # the points computed are kept, shown
        np.testing.assert_array_equal(shown["x"], [p[1] for p in fc.point_log])
        assert "cancelled" in fc.progress_text.object and "kept" in fc.message.object
        assert not fc.b_compute.disabled and fc.b_cancel.disabled
    finally:
        doc.release()
        fc.shutdown()


def test_parameter_change_mid_run_discards_the_stale_run():
    doc = GateDoc()
    holder = {"t": _primary_target()}
    fc = FullCurves(figure(), lambda: holder["t"], doc=doc, sync=False)
    try:
        fc.opts.points = 300
        fc.compute()
        _wait_posted(doc)
        p2 = holder["t"].params.with_values(eps=0.11)
        holder["t"] = Target(p2, "centered", "Omega1", holder["t"].start, holder["t"].stop)
        job = fc._job
        fc.target_changed()  # what App._recompute calls
        doc.release()
        assert job.wait(60)  # the worker saw the job superseded and unwound
        doc.pump(lambda: doc.q.empty(), timeout=5)
        assert len(fc.points.data["x"]) == 0 and fc.last is None and not fc.running
        assert fc.counts["stale_dropped"] >= 1  # its queued points and its finish were dropped
        assert len(fc.point_log) <= 3  # stopped within a few points
        assert "parameters changed" in fc.message.object and "cancelled" in fc.message.object
    finally:
        doc.release()
        fc.shutdown()


def test_a_refused_compute_during_a_run_leaves_the_card_usable(monkeypatch):
    """Compute refused (over the server's cap) while a run goes: the run is dropped and Compute is
    enabled again (the superseded run's finish is stale, so nothing else would re-enable it)."""
    doc = GateDoc()
    fc = FullCurves(figure(), _primary_target, doc=doc, sync=False)
    try:
        fc.opts.points = 300
        fc.compute()
        _wait_posted(doc)
        job = fc._job
        monkeypatch.setenv("PENDABSORB_MAX_CONTINUATION_POINTS", "30")
        fc.compute()
        assert "at most 30 orbits per continuation" in fc.message.object
        assert not fc.running and not fc.b_compute.disabled and fc.b_cancel.disabled
        doc.release()
        assert job.wait(60) and job.cancelled
        doc.pump(lambda: doc.q.empty(), timeout=5)
        assert len(fc.points.data["x"]) == 0 and fc.last is None and fc.counts["stale_dropped"] >= 1
    finally:
        doc.release()
        fc.shutdown()


def test_caps_are_enforced_with_a_message(monkeypatch):
    fc = FullCurves(figure(), _primary_target, sync=True)
    monkeypatch.setenv("PENDABSORB_MAX_CONTINUATION_POINTS", "30")
    fc.opts.points = 50
    fc.compute()
    assert len(fc.points.data["x"]) == 0 and fc.counts["capped"] == 1
    assert "points = 50 is more than this server allows: at most 30" in fc.message.object
    assert "PENDABSORB_MAX_CONTINUATION_POINTS" in fc.message.object and "not allowed" not in fc.message.object
    # within the cap as requested, but the branch (folds) needs more steps: stopped at the cap
    fc.opts.points = 20  # 45 orbits over the fold region (follow_orbits' own count)
    fc.compute()
    assert fc.last["status"] == "capped" and len(fc.points.data["x"]) == 30
    assert "stopped after 30 orbits, the server's limit on continuation steps" in fc.message.object
    assert "the 30 points so far are kept" in fc.message.object and "not allowed" not in fc.message.object
    assert fc.last["comparison"] is not None or "no multiple-scales curve" in fc.discrepancy.object
    monkeypatch.delenv("PENDABSORB_MAX_CONTINUATION_POINTS")
    monkeypatch.setenv("PENDABSORB_MAX_SWEEP_POINTS", "10")
    fc.opts.method = "settled up/down sweep"
    fc.opts.points = 11
    fc.compute()
    assert len(fc.points.data["x"]) == 0 and "at most 10 values per sweep direction" in fc.message.object
    monkeypatch.delenv("PENDABSORB_MAX_SWEEP_POINTS")
    monkeypatch.setenv("PENDABSORB_COMPUTE_BUDGET_S", "0.01")
    fc.opts.points = 40
    fc.compute()
    n = len(fc.points.data["x"])
    assert fc.last["status"] == "capped" and 1 <= n < 80  # what was computed before the budget ran out stays
    # an explanation, not a validation error
    msg = fc.message.object
    assert f"stopped after 0.01 s, the server's compute budget per request; the {n} points so far are kept" in msg
    assert "not allowed" not in msg and "compute_budget_s =" not in msg
    assert f"{n} of 80 sweep values" in msg  # the summary counts what is shown


def test_cancelled_sweep_marks_no_jump_and_its_summary_counts_what_is_shown(app, monkeypatch):
    from pendabsorb.service import limits

    fc = app.full
    fc.opts.method = "settled up/down sweep"
    n = fc.opts.points  # the sweep's own default, not the continuation's
    assert n < 120 and 2 * n <= limits.current().max_sweep_points
    real = fc._on_point

    def counting(gen, value, record):
        real(gen, value, record)
        if len(fc.point_log) == n + 3:  # the student presses Cancel during the down pass, past the up pass's jump
            fc.cancel()

    monkeypatch.setattr(fc, "_on_point", counting)
    fc.compute()
    shown = len(fc.points.data["x"])
    assert fc.last["status"] == "cancelled" and shown == n + 3
    assert not [t for t in fc.labels.data["text"] if "jump" in t]  # no jump (nor fold) from passes cut short
    comp = fc.last["comparison"]
    if comp is not None:
        assert comp["full_folds"] == [] and comp["fold_gaps"] == []
    assert "MST −" not in fc.discrepancy.object
    assert f"{shown} of {2 * n} sweep values" in fc.message.object  # the summary agrees with the plot
    assert f"the {shown} points so far are kept" in fc.message.object
    assert f"{shown} / {2 * n} sweep values" in fc.progress_text.object and "cancelled" in fc.progress_text.object


def test_default_sweep_completes_and_marks_its_jumps(app):
    fc = app.full
    fc.opts.method = "settled up/down sweep"
    n = fc.opts.points
    fc.compute()
    assert fc.last["status"] == "done", fc.message.object  # within the default caps
    assert len(fc.points.data["x"]) == 2 * n and f"{2 * n} of {2 * n} sweep values" in fc.message.object
    jumps = dict(zip(fc.labels.data["text"], fc.labels.data["x"]))
    assert {"jump ↑", "jump ↓"} <= set(jumps)
    tgt = fc.last["target"]
    step = (tgt.stop - tgt.start) / (n - 1)
    # each jump is marked at the last value before it: the up pass falls off after its mark, the down
    # pass before its mark, so the step that holds the fold region lies right of the one and left of
    # the other
    assert jumps["jump ↓"] - step <= jumps["jump ↑"] + step
    if app.curve is not None:
        comp = fc.last["comparison"]
        assert comp is not None and comp["fold_gaps"]
        # the MST folds (an independent method) lie in the steps the sweep jumped over
        for f in comp["mst_folds"]:
            assert jumps["jump ↑"] - step <= f <= jumps["jump ↑"] + 2 * step
            assert jumps["jump ↓"] - 2 * step <= f <= jumps["jump ↓"] + step
    fc.opts.method = "periodic orbits + Floquet stability"
    assert fc.opts.points == 120  # back to the continuation's default
    fc.opts.points = 77
    fc.opts.method = "settled up/down sweep"
    assert fc.opts.points == 77  # a value the student chose stays
    fc.opts.param.update(method="periodic orbits + Floquet stability", points=24)  # as a page address sets them
    assert fc.opts.points == 24


def test_budget_stop_is_explained_and_keeps_the_comparison(app, monkeypatch):
    fc = app.full
    monkeypatch.setenv("PENDABSORB_COMPUTE_BUDGET_S", "0.3")
    fc.compute()
    n = len(fc.points.data["x"])
    assert fc.last["status"] == "capped" and n >= 2
    assert (f"stopped after 0.3 s, the server's compute budget per request; the {n} points so far are kept"
            in fc.message.object)
    if app.curve is not None:  # an MST curve is drawn: the points so far are compared with it
        assert fc.last["comparison"] is not None and "max relative gap" in fc.discrepancy.object
        assert "no MST" not in fc.discrepancy.object and "not compared" not in fc.discrepancy.object


# ---- Poincaré section and spectrum ----------------------------------------------------------
def test_section_of_a_periodic_orbit_is_one_point_and_spectrum_peaks_at_forcing():
    p = Parameters.preset("primary", "centered").with_values(Omega1=2.45)  # below the fold region
    orb = periodic_orbit(p, model="centered")
    assert orb.success and orb.stable
    x0 = orb.x0
    po = p.with_values(phi0=float(x0[0]), dphi0=float(x0[1]), u0=float(x0[2] - p.u_s("centered")),
                       du0=float(x0[3]))
    T = 2 * math.pi / p.Omega1
    tr = simulate(po, model="centered", t_end=200 * T, points=200 * 32 + 1)
    fc = FullCurves(figure(), lambda: None, sync=True)
    src, spec = fc.section, fc.spec
    fc.opts.periods = 100
    fc.trajectory_changed(po, "centered", {"t": tr.t, "phi": tr.phi, "u": tr.u})
    # the card starts collapsed and empty: nothing is integrated until it is opened
    assert fc.section_panel.objects == [] and fc.counts["sections"] == 0 and len(fc.section.data["phi"]) == 0
    card = fc.card
    fc.section_panel.collapsed = False
    assert len(fc.section_panel.objects) == 3 and fc.counts["sections"] == 1
    d = fc.section.data
    assert len(d["phi"]) == 100
    amp = {"phi": orb.stats["phi_amp"], "dphi": orb.stats["phi_amp"] * p.Omega1, "v": orb.stats["u_amp"],
           "dv": orb.stats["u_amp"] * p.Omega1}
    for k, a in amp.items():
        assert np.ptp(d[k]) < 1e-6 * a, k
    assert "periodic" in card.kind.object and "quasi" not in card.kind.object
    om, A = np.asarray(fc.spec.data["omega"]), np.asarray(fc.spec.data["phi"])
    dw = om[1] - om[0]
    assert abs(om[1 + np.argmax(A[1:])] - p.Omega1) <= dw
    assert card.marks["Omega1"].location == p.Omega1 and card.marks["Omega1"].visible
    assert card.marks["omega1"].location == pytest.approx(p.omega_linear("centered")[0])
    # updated in place: the same sources, new numbers
    fc.trajectory_changed(p, "centered", {"t": tr.t, "phi": tr.phi, "u": tr.u})
    assert fc.section is src and fc.spec is spec and np.ptp(fc.section.data["phi"]) > 1e-4


def _synthetic_sections(n=500):
    k = np.arange(n)[:, None]
    z = np.zeros((n, 1))
    th = 2 * np.pi * (math.sqrt(5) - 1) / 2 * k  # golden-mean rotation: a torus section fills a circle
    x = np.zeros((n + 100, 2))
    x[0] = (0.1, 0.1)
    for i in range(n + 99):  # the Hénon map's strange attractor (chaotic, a fractal set of dimension ~1.26)
        x[i + 1] = (1 - 1.4 * x[i, 0] ** 2 + x[i, 1], 0.3 * x[i, 0])
    return {
        "fixed": np.ones((n, 4)),
        "period 2": np.hstack([(-1.0) ** k, z, z, z]),
        "period 3": np.hstack([np.cos(2 * np.pi * k / 3), np.sin(2 * np.pi * k / 3), z, z]),
        "period 7": np.hstack([np.cos(6 * np.pi * k / 7), np.sin(6 * np.pi * k / 7), z, z]),
        "circle": np.hstack([np.cos(th), np.sin(th), z, z]),
        "figure eight": np.hstack([np.cos(th), np.sin(2 * th), 0.3 * np.cos(3 * th), z]),
        "onto a torus": np.hstack([np.cos(th), np.sin(th), z, z]) * (1 + 0.8 * 0.97 ** k),
        "spiral": np.hstack([np.cos(th), np.sin(th), z, z]) * 0.99 ** k,
        "spiral onto period 2": np.hstack([(-1.0) ** k + 0.5 * 0.99 ** k * np.cos(2 * k),
                                           0.5 * 0.99 ** k * np.sin(2 * k), z, z]),
        "random": np.random.default_rng(1).normal(size=(n, 4)),
        "henon": np.hstack([x[100:], np.zeros((n, 2))]),
    }


def test_classify_section_known_kinds():
    S, scale = _synthetic_sections(), np.ones(4)
    kind = {name: classify_section(X, scale) for name, X in S.items()}
    assert "(period T)" in kind["fixed"]
    for q in (2, 3, 7):
        assert f"period {q}T" in kind[f"period {q}"], kind[f"period {q}"]
    for name in ("circle", "figure eight", "onto a torus"):  # an approach to a closed curve is no spiral
        assert kind[name].startswith("quasi-periodic: the section points fill a closed curve"), (name, kind[name])
    assert kind["spiral"].startswith("transient still settling") and "one point (period T)" in kind["spiral"]
    assert "period-2T response" in kind["spiral onto period 2"]
    for name in ("random", "henon"):  # scattered: neither repeats nor lies on a curve
        assert kind[name].startswith("irregular"), (name, kind[name])
    assert "quasi-periodic" in classify_section(S["circle"], scale, periodic_forcing=False)
    assert "too few" in classify_section(S["circle"][:6], scale)


def test_settling_verdict_agrees_with_what_the_section_shows_after_the_periods_it_predicts():
    """Skipping the periods the 'still settling' verdict predicts gives the periodic response it named."""
    n = 2000
    k = np.arange(n)[:, None]
    for rate, rot in ((0.99, 2.4), (0.995, 2.1)):
        spiral = np.hstack([np.cos(rot * k), np.sin(rot * k), 0.5 * np.cos(0.7 * rot * k) * 0.99 ** k,
                            np.zeros((n, 1))]) * rate ** k
        first = classify_section(spiral[:300], np.ones(4))
        assert first.startswith("transient still settling") and "one point (period T)" in first
        more = int(first.split("about ")[1].split(" more periods")[0])
        later = classify_section(spiral[int(1.2 * more):int(1.2 * more) + 300], np.ones(4))
        assert "periodic: the section is one point (period T)" in later, (first, later)


@pytest.mark.parametrize("preset, skip, want", [
    # the preset's physics (model/presets.py, docs/physics.md §5): past the saturation threshold the
    # pendulum answers at Omega/2, period 2T; the pivot-driven pendulum settles to the drive's period
    ("saturation", 0, "approaches a period-2T response"),
    ("saturation", 1500, "approaches a period-2T response"),
    ("pivot", 0, "approaches one point (period T)"),
    ("pivot", 1500, "periodic: the section is one point (period T)"),
])
def test_section_verdict_of_a_real_run(preset, skip, want):
    p = Parameters.preset(preset, "centered")
    out = section(p, "centered", {"t": np.zeros(2), "phi": np.zeros(2), "u": np.zeros(2)}, 500, skip)
    assert want in out["kind"], out["kind"]
    assert "quasi-periodic" not in out["kind"] and "irregular" not in out["kind"]


def test_app_recompute_updates_the_section(app):
    app.full.section_panel.collapsed = False  # opened by the student: from now on each run updates it
    before = np.array(app.full.section.data["phi"])
    n = app.full.counts["sections"]
    app.state.eps = 0.095
    try:
        assert app.full.counts["sections"] == n + 1
        assert not np.array_equal(before, app.full.section.data["phi"])
        assert len(app.full.spec.data["omega"]) == 801 // 2 + 1  # spectrum of the run on the page
    finally:
        app.state.eps = 0.1


def test_unforced_motion_is_explained_in_words_not_refused():
    """The free preset drives nothing: the curve says so in words, the card shows the spectrum."""
    p = Parameters.preset("free", "centered")
    fc = FullCurves(figure(), lambda: Target(p, "centered", "Omega1", 2.4, 2.7), sync=True)
    fc.compute()
    assert len(fc.points.data["x"]) == 0 and fc.last is None
    assert "nothing drives this motion periodically" in fc.message.object
    assert "not allowed" not in fc.message.object
    tr = simulate(p, model="centered", t_end=100.0, points=2001)
    fc.trajectory_changed(p, "centered", {"t": tr.t, "phi": tr.phi, "u": tr.u})
    fc.section_panel.collapsed = False
    assert "no section: nothing drives this motion periodically" in fc.card.kind.object
    assert "not allowed" not in fc.card.kind.object and len(fc.section.data["phi"]) == 0
    assert len(fc.spec.data["omega"]) == 1001  # the run's own frequencies are still shown


def test_amplitude_curve_from_zero_starts_just_inside_the_range():
    """Saturation's curve runs over a = 0 … 3a: at a = 0 nothing drives the motion, so the
    continuation starts a little way in, and the orbits found lie inside the page's range."""
    p = Parameters.preset("saturation", "centered")
    page = Target(p, "centered", "a", 0.0, 3 * p.a)
    fc = FullCurves(figure(), lambda: page, sync=True)
    fc.compute()
    x = np.asarray(fc.points.data["x"])
    assert fc.last["status"] in ("done", "partial") and len(x) > 10, fc.message.object
    assert "not allowed" not in fc.message.object
    assert np.all((x > 0) & (x <= 3 * p.a * (1 + 1e-9)))
    assert fc.last["target"] == page  # the page's problem: a later control change is compared with it


def test_points_box_has_the_range_the_page_address_accepts():
    """The continuation's points box, its label and the page address share one range: a value the box
    takes is one the shared link can carry (500 was taken by the box, then refused by the link)."""
    from pendabsorb.ui.state import FULL_NUMBERS

    fc = FullCurves(figure(), _primary_target, sync=True)
    lo, hi = FULL_NUMBERS["full_points"][1]
    assert fc.opts.param.points.bounds == (lo, hi)
    assert (fc.w_points.start, fc.w_points.end) == (lo, hi)
    assert f"{lo} to {hi}" in fc.w_points.name
    with pytest.raises(ValueError, match="points"):
        fc.opts.points = 500
    assert fc.opts.points != 500
