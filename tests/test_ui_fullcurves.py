"""The dashboard's full-equation overlay and Poincaré/spectrum card, driven without a server.

Known answers: the streamed points against :func:`pendabsorb.orbits.follow_orbits` called directly
on the same problem; the range against the MST curve on the page; a periodic orbit found by
shooting (:func:`pendabsorb.orbits.periodic_orbit`) whose section must be one point and whose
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
from pendabsorb.integrate import simulate
from pendabsorb.orbits import follow_orbits, periodic_orbit
from pendabsorb.ui import App
from pendabsorb.ui.fullcurves import FullCurves, Target, classify_section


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
    assert "done" in fc.progress_text.object and f"{len(br)} / 60 points" in fc.progress_text.object
    assert fc.progress.value == fc.progress.max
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
        fc.target_changed()  # what App._recompute calls
        doc.release()
        fc._executor.shutdown(wait=True)  # the worker saw the new generation and unwound
        doc.pump(lambda: doc.q.empty(), timeout=5)
        assert len(fc.points.data["x"]) == 0 and fc.last is None and not fc.running
        assert fc.counts["stale_dropped"] >= 1  # its queued points and its finish were dropped
        assert len(fc.point_log) <= 3  # stopped within a few points
        assert "parameters changed" in fc.message.object and "cancelled" in fc.message.object
    finally:
        doc.release()
        fc.shutdown()


def test_caps_are_enforced_with_a_message(monkeypatch):
    fc = FullCurves(figure(), _primary_target, sync=True)
    monkeypatch.setenv("PENDABSORB_MAX_CONTINUATION_POINTS", "30")
    fc.opts.points = 50
    fc.compute()
    assert len(fc.points.data["x"]) == 0 and fc.counts["capped"] == 1
    assert "max_continuation_points" in fc.message.object and "PENDABSORB_MAX_CONTINUATION_POINTS" in \
        fc.message.object
    # within the cap as requested, but the branch (folds) needs more steps: stopped at the cap
    fc.opts.points = 20  # 45 orbits over the fold region (follow_orbits' own count)
    fc.compute()
    assert fc.last["status"] == "capped" and len(fc.points.data["x"]) == 30
    assert "continuation_points" in fc.message.object and "kept" in fc.message.object
    monkeypatch.delenv("PENDABSORB_MAX_CONTINUATION_POINTS")
    monkeypatch.setenv("PENDABSORB_MAX_SWEEP_POINTS", "5")
    fc.opts.method = "settled up/down sweep"
    fc.opts.points = 6
    fc.compute()
    assert len(fc.points.data["x"]) == 0 and "max_sweep_points" in fc.message.object
    monkeypatch.delenv("PENDABSORB_MAX_SWEEP_POINTS")
    monkeypatch.setenv("PENDABSORB_COMPUTE_BUDGET_S", "0.01")
    fc.opts.points = 40
    fc.compute()
    assert fc.last["status"] == "capped" and "compute_budget_s" in fc.message.object
    assert 1 <= len(fc.points.data["x"]) < 80  # what was computed before the budget ran out stays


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
    fc.section_panel.collapsed = False
    assert len(fc.section_panel.objects) == 3 and fc.counts["sections"] == 1
    d = fc.section.data
    assert len(d["phi"]) == 100
    amp = {"phi": orb.stats["phi_amp"], "dphi": orb.stats["phi_amp"] * p.Omega1, "v": orb.stats["u_amp"],
           "dv": orb.stats["u_amp"] * p.Omega1}
    for k, a in amp.items():
        assert np.ptp(d[k]) < 1e-6 * a, k
    assert "periodic" in fc.section_kind.object and "quasi" not in fc.section_kind.object
    om, A = np.asarray(fc.spec.data["omega"]), np.asarray(fc.spec.data["phi"])
    dw = om[1] - om[0]
    assert abs(om[1 + np.argmax(A[1:])] - p.Omega1) <= dw
    assert fc.marks["Omega1"].location == p.Omega1 and fc.marks["Omega1"].visible
    assert fc.marks["omega1"].location == pytest.approx(p.omega_linear("centered")[0])
    # updated in place: the same sources, new numbers
    fc.trajectory_changed(p, "centered", {"t": tr.t, "phi": tr.phi, "u": tr.u})
    assert fc.section is src and fc.spec is spec and np.ptp(fc.section.data["phi"]) > 1e-4


def test_classify_section_known_kinds():
    k = np.arange(400)[:, None]
    scale = np.ones(4)
    alpha = (math.sqrt(5) - 1) / 2  # golden mean: a torus section fills a circle
    torus = np.hstack([np.cos(2 * np.pi * alpha * k), np.sin(2 * np.pi * alpha * k), np.zeros((400, 2))])
    assert classify_section(torus, scale).startswith("quasi-periodic")
    two = np.hstack([(-1.0) ** k, np.zeros((400, 3))])
    assert "period 2T" in classify_section(two, scale)
    one = np.ones((400, 4))
    assert "(period T)" in classify_section(one, scale)
    spiral = torus * 0.99 ** k
    assert classify_section(spiral, scale).startswith("transient still decaying")
    assert "quasi-periodic" in classify_section(torus, scale, periodic_forcing=False)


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
