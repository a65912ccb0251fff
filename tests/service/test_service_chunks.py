"""The service pays for each part of a run once: chunked results equal whole-grid ones.

* the MST columns streamed chunk by chunk (modulation equations solved once, the series on each
  chunk's samples) equal one ``solve()`` on the whole grid, to round-off;
* the full-equation columns equal one ``simulate`` over the whole span (the chunks' stepper takes
  its steps), and the positions of the stored run are ``models.positions`` of its columns;
* ``integrate.samples`` is ``simulate`` without the Trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest

from pendabsorb import Parameters, integrate, perturbation
from pendabsorb import service as svc
from pendabsorb.model import equations as models

MST_KEYS = ("phi", "dphi", "u", "du", "a1", "a2")


def _default_view():
    from pendabsorb.ui.state import LabState

    s = LabState()
    return s.to_parameters(), s.model, s.resonance


def _assert_roundoff(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    scale = max(1.0, float(np.max(np.abs(b))))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-14 * scale, err_msg=what)


@pytest.mark.parametrize("opts", [svc.ServiceOptions(), svc.ServiceOptions(first_chunk=37, chunk=101)])
def test_chunked_mst_columns_equal_one_solve_on_the_whole_grid(opts):
    p, model, resonance = _default_view()
    req = svc.RunRequest(p, model=model, resonance=resonance)  # the dashboard's default view
    service = svc.SimulationService(opts)
    chunks = list(service.submit(req))
    res = service.cached(req)
    assert len(chunks) > 2 and res is not None
    ref = perturbation.solve(p, model=model, resonance=resonance, t=req.t)
    for k in MST_KEYS:
        streamed = np.concatenate([c.mst[k] for c in chunks])
        _assert_roundoff(streamed, getattr(ref, k), f"streamed {k}")
        _assert_roundoff(res.mst[k], getattr(ref, k), f"stored {k}")
    # the first chunk already carries the whole grid's values (no second solve replaces them)
    _assert_roundoff(chunks[0].mst["phi"], ref.phi[: chunks[0].stop], "first chunk")
    assert res.validity == list(ref.validity)
    assert res.mst_message == ("" if ref.status != "failed" else f"perturbation solution failed: {ref.message}")


def test_chunked_mst_with_rotating_frame_and_odd_chunks():
    """A case whose rotating frame turns (lam != 0), chunks of uneven sizes."""
    p = Parameters.preset("internal-2to1", "centered")
    req = svc.RunRequest(p, resonance="internal-2to1", t_end=40.0, points=777)
    service = svc.SimulationService(svc.ServiceOptions(first_chunk=50, chunk=123))
    chunks = list(service.submit(req))
    ref = perturbation.solve(p, model="centered", resonance="internal-2to1", t=req.t)
    for k in MST_KEYS:
        _assert_roundoff(np.concatenate([c.mst[k] for c in chunks]), getattr(ref, k), k)
    assert service.cached(req).validity == list(ref.validity)


def test_the_mst_is_solved_once_per_run(monkeypatch):
    p, model, resonance = _default_view()
    calls = {"modulate": 0, "solve": 0}
    real_modulate, real_solve = perturbation.modulate, perturbation.solve

    def modulate(*a, **k):
        calls["modulate"] += 1
        return real_modulate(*a, **k)

    def solve(*a, **k):
        calls["solve"] += 1
        return real_solve(*a, **k)

    monkeypatch.setattr(perturbation, "modulate", modulate)
    monkeypatch.setattr(perturbation, "solve", solve)
    service = svc.SimulationService(svc.ServiceOptions(first_chunk=100, chunk=700))
    res = service.run(svc.RunRequest(p, model=model, resonance=resonance, t_end=50.0, points=2001))
    assert res.chunks == 4 and res.mst is not None
    assert calls == {"modulate": 1, "solve": 0}


def test_modulation_slices_are_the_whole_grid_solution():
    p, model, resonance = _default_view()
    t = np.linspace(0.0, 200.0, 5000)
    mod = perturbation.modulate(p, model=model, resonance=resonance, t=t)
    sol = mod.solution()
    ref = perturbation.solve(p, model=model, resonance=resonance, t=t)
    for k in ("phi", "dphi", "u", "du", "gamma", "xi", "a1", "a2", "theta1", "theta2"):
        np.testing.assert_array_equal(getattr(sol, k), getattr(ref, k), err_msg=k)
    assert (sol.status, sol.message, sol.validity, sol.counts) == (ref.status, ref.message, ref.validity, ref.counts)
    pieces = [mod.columns(a, b) for a, b in ((0, 1), (1, 500), (500, 4321), (4321, None))]
    for k in ("phi", "dphi", "u", "du", "a1", "a2"):
        _assert_roundoff(np.concatenate([c[k] for c in pieces]), getattr(ref, k), k)
    with pytest.raises(svc.ParameterError, match="t"):
        perturbation.modulate(p, model=model, resonance=resonance, t=t[::-1])


def test_full_columns_equal_one_simulate_over_the_whole_span():
    """The chunks' stepper keeps its step size and last interpolant between chunks, so the run's
    columns are those of one run over [0, t_end] -- a run restarted per chunk (a fresh initial step
    each time) is only within the tolerance of it."""
    p, model, resonance = _default_view()
    req = svc.RunRequest(p, model=model, resonance=resonance, t_end=60.0, points=1500)
    opts = svc.ServiceOptions(first_chunk=200, chunk=600)
    res = svc.SimulationService(opts).run(req)
    tr = integrate.simulate(p, model=model, t_end=60.0, points=1500)
    got = np.column_stack([res.full[k] for k in ("phi", "dphi", "u", "du")])
    np.testing.assert_allclose(got, np.column_stack([tr.phi, tr.dphi, tr.u, tr.du]), rtol=1e-12, atol=1e-14)
    assert res.counts["n_accepted"] == tr.n_accepted and res.counts["n_rhs"] == tr.n_rhs
    assert res.counts["chunks"] == 4 and res.parameters == p.as_dict()  # 200 + 600 + 600 + 100 samples
    pos = models.positions(res.full["t"], res.full["phi"], res.full["u"], p, model)
    for k, v in pos.items():
        np.testing.assert_array_equal(res.full[k], v, err_msg=k)


def test_samples_is_simulate_without_the_trajectory():
    p = Parameters.preset("primary", "exact")
    tr = integrate.simulate(p, model="exact", t_end=30.0, points=301, t_start=2.0, y0=[0.1, 0.0, 0.2, 0.0])
    Y, status, msg = integrate.samples(p, "exact", np.linspace(2.0, 30.0, 301), [0.1, 0.0, 0.2, 0.0])
    np.testing.assert_array_equal(Y, np.column_stack([tr.phi, tr.dphi, tr.u, tr.du]))
    assert (status, msg) == (tr.status, tr.message)
    with pytest.raises(svc.ParameterError, match="t_eval"):
        integrate.samples(p, "exact", [1.0, 0.5])
    with pytest.raises(svc.ParameterError, match="model"):
        integrate.samples(p, "nonsense", [0.0, 1.0])


def test_samples_stops_early_with_the_simulate_status():
    p = Parameters(phi0=0.3, F=50.0, Omega1=1.0)  # a torque that whirls the pendulum past PHI_MAX
    t = np.linspace(0.0, 200.0, 2001)
    tr = integrate.simulate(p, model="printed", t_end=200.0, points=2001)
    Y, status, msg = integrate.samples(p, "printed", t)
    assert status == tr.status and msg == tr.message
    assert Y.shape == (len(tr.t), 4)
