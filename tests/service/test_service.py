"""The dashboard's simulation service: locked-absorber kernel, chunking, cancellation, cache.

Known answers: scipy's solve_ivp at tight tolerance, closed forms (linear oscillator,
harmonic envelope, detuning definitions) and the locked kernel's measured RK4 convergence order.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pendabsorb import ParameterError, Parameters
from pendabsorb import service as svc
from pendabsorb.model import equations as M


def _locked_reference(p, model, t, rtol=1e-12, atol=1e-13):
    """solve_ivp of the model's phi-equation with u held at u_s (du = 0), rtol 1e-12 by default."""
    f = M.rhs_python(p, model)
    us = p.u_s(model)

    def g(tt, y):
        d = f(tt, [y[0], y[1], us, 0.0])
        return [d[0], d[1]]

    sol = solve_ivp(g, (t[0], t[-1]), [p.phi0, p.dphi0], t_eval=t, rtol=rtol, atol=atol, method="DOP853")
    return sol.y


@pytest.mark.parametrize("model", ["printed", "centered", "exact"])
def test_locked_matches_scipy(model):
    p = Parameters.preset("primary", model)
    t = np.linspace(0, 40, 801)
    rows = svc.locked_response(p, model, t)
    ref = _locked_reference(p, model, t)
    assert np.max(np.abs(rows[:, 0] - ref[0])) < 1e-7
    assert np.max(np.abs(rows[:, 1] - ref[1])) < 1e-6
    # the absorber really is locked at its static equilibrium
    assert np.all(rows[:, 2] == p.u_s(model)) and np.all(rows[:, 3] == 0.0)


def test_locked_linear_is_harmonic_at_omega1():
    # linear model, no forcing or damping, fixed pivot: phi = phi0 cos(omega1_lin t) in closed form
    p = Parameters(phi0=0.02, u0=0.0, eps=0.1)
    w1 = p.omega_linear("linear")[0]
    t = np.linspace(0, 30, 601)
    rows = svc.locked_response(p, "linear", t)
    assert np.max(np.abs(rows[:, 0] - 0.02 * np.cos(w1 * t))) < 1e-8


def test_locked_rk4_kernel_fourth_order():
    """The locked kernel's error against the locked system solved by scipy falls as h^4."""
    from pendabsorb.service import locked

    p = Parameters.preset("primary", "exact")
    t = np.linspace(0, 10, 11)
    mid, pk = M.model_id("exact"), M.pack(p, "exact")
    y0 = np.array([p.phi0, p.dphi0, p.u_s("exact"), 0.0])
    ref = _locked_reference(p, "exact", t, rtol=1e-13, atol=1e-14)
    errs = []
    for sub in (8, 16, 32):
        out = np.empty((t.size, 4))
        locked._rk4_grid(mid, pk, y0, t, sub, out)
        errs.append(np.max(np.abs(out[:, :2] - ref.T)))
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert all(3.6 < o < 4.4 for o in orders), (errs, orders)


def test_chunked_run_equals_reference_and_streams_in_pieces():
    p = Parameters.preset("primary", "centered")
    service = svc.SimulationService(svc.ServiceOptions(first_chunk=100, chunk=400))
    req = svc.RunRequest(p, model="centered", resonance="primary", t_end=60.0, points=1201, locked=True)
    job = service.submit(req)
    chunks = list(job)
    assert [c.stop - c.start for c in chunks] == [100, 400, 400, 301]
    assert chunks[-1].done and not any(c.done for c in chunks[:-1])
    t = np.concatenate([c.full["t"] for c in chunks])
    phi = np.concatenate([c.full["phi"] for c in chunks])
    np.testing.assert_array_equal(t, np.linspace(0, 60, 1201))
    ref = solve_ivp(M.rhs_python(p, "centered"), (0, 60), M.initial_state(p, "centered"), t_eval=t, rtol=1e-12,
                    atol=1e-13, method="DOP853").y
    assert np.max(np.abs(phi - ref[0])) < 1e-7
    assert np.max(np.abs(job.result.full["u"] - ref[2])) < 1e-7
    lref = _locked_reference(p, "centered", t)
    assert np.max(np.abs(job.result.locked["phi"] - lref[0])) < 1e-7
    # positions of the mechanism: the bob is ell from the pivot
    f = job.result.full
    d = np.hypot(f["bob_x"] - f["pivot_x"], f["bob_y"] - f["pivot_y"])
    np.testing.assert_allclose(d, p.ell, rtol=1e-12)


def test_new_submission_cancels_the_old_one():
    p = Parameters.preset("primary", "centered")
    service = svc.SimulationService(svc.ServiceOptions(first_chunk=50, chunk=200))
    old = service.submit(svc.RunRequest(p, t_end=50.0, points=1001))
    first = next(old)
    assert first.index == 0 and not first.done
    new = service.submit(svc.RunRequest(p.with_values(eps=0.05), t_end=50.0, points=1001))
    assert not old.current and new.current
    assert list(old) == []  # the stale job yields nothing more
    assert service.cancelled == 1
    rest = list(new)
    assert rest[-1].done and new.result is not None
    assert new.result.request.params.eps == 0.05
    assert service.cached(old.request) is None  # a cancelled run is never cached


def test_jobs_are_freed_without_the_garbage_collector(gc_off):
    """A job -- superseded mid-run or finished -- and the arrays of its suspended chunk generator
    go as soon as the last reference is dropped: no reference cycle waits for a collection
    (under load those cycles held ~7 MB per session, see service.Job)."""
    import weakref

    p = Parameters.preset("primary", "centered")
    service = svc.SimulationService(svc.ServiceOptions(first_chunk=50, chunk=200))
    old = service.submit(svc.RunRequest(p, t_end=50.0, points=1001))
    chunk = next(old)
    column = weakref.ref(chunk.full["phi"].base if chunk.full["phi"].base is not None else chunk.full["phi"])
    refs = [weakref.ref(old)]
    new = service.submit(svc.RunRequest(p.with_values(eps=0.05), t_end=50.0, points=1001))
    del old, chunk  # superseded while suspended: the generator still holds the run's arrays
    assert all(r() is None for r in refs) and column() is None
    done = list(new)
    assert done[-1].done and new.result is not None
    refs = [weakref.ref(new), weakref.ref(new.result)]
    del new, done
    service.cancel()  # the service holds its latest job; the cache holds the result
    assert refs[0]() is None and refs[1]() is not None


def test_cache_per_parameter_set_and_lru():
    p = Parameters.preset("free", "exact")
    service = svc.SimulationService(svc.ServiceOptions(cache_size=2))
    reqs = [svc.RunRequest(p.with_values(eps=e), model="exact", t_end=20.0, points=201) for e in (0.1, 0.05, 0.02)]
    r0 = service.run(reqs[0])
    again = service.run(svc.RunRequest(Parameters.preset("free", "exact"), model="exact", t_end=20.0, points=201))
    assert again is r0 and service.cache_hits == 1 and service.computed == 1
    service.run(reqs[1])
    service.run(reqs[2])  # evicts reqs[0]
    assert service.cached(reqs[0]) is None and service.cached(reqs[2]) is not None
    assert service.computed == 3


def test_request_validation():
    p = Parameters()
    with pytest.raises(ParameterError, match="t_end"):
        svc.RunRequest(p, t_end=0.0)
    with pytest.raises(ParameterError, match="points"):
        svc.RunRequest(p, points=1)
    with pytest.raises(ParameterError, match="model"):
        svc.RunRequest(p, model="nonsense")
    with pytest.raises(ParameterError, match="request"):
        svc.SimulationService().submit("not a request")


def test_envelope_of_harmonic_signal_is_its_amplitude():
    t = np.linspace(0, 10, 1001)
    w = 2.3
    x, dx = 0.7 * np.cos(w * t + 0.4) + 0.1, -0.7 * w * np.sin(w * t + 0.4)
    np.testing.assert_allclose(svc.envelope(x, dx, w, centre=0.1), 0.7, rtol=1e-12)
    with pytest.raises(ParameterError):
        svc.envelope(x, dx, 0.0)


def test_detunings_and_hat_warnings():
    p0 = Parameters.preset("primary", "centered")
    w1, w2 = p0.omega_linear("centered")
    p = p0.with_values(Omega1=w1 + 1.5 * p0.eps**2, Omega=w2 - 0.5 * p0.eps**2)
    d = svc.detunings(p, "centered")
    assert d["primary"][0] == pytest.approx(1.5, rel=1e-9)
    assert d["pivot-absorber"][0] == pytest.approx(-0.5, rel=1e-9)
    assert d["internal-2to1"][0] == pytest.approx((w2 - 2 * w1) / p.eps, rel=1e-12)
    assert svc.hat_warnings(p) == []
    # c2_hat = 20 and f_hat = 8 at eps = 0.05: both beyond the one bound of docs/physics.md section 6
    words = svc.hat_warnings(p.with_values(eps=0.05, C2=0.05))
    assert len(words) == 2 and "absorber damping" in words[0] and "torque" in words[1]
    assert "c_1c_2 - c_3" in svc.routh_hurwitz_latex(4)


def test_mst_columns_or_clear_message():
    p = Parameters.preset("internal-2to1", "centered")
    service = svc.SimulationService(svc.ServiceOptions(first_chunk=100, chunk=150))
    req = svc.RunRequest(p, resonance="internal-2to1", t_end=20.0, points=401)
    chunks = list(service.submit(req))
    res = service.cached(req)
    from pendabsorb import perturbation as eng

    # streamed MST pieces (the modulation solved once on the whole grid, the series per chunk) equal
    # one solve on the full grid (to round-off; tests/service/test_service_chunks.py checks it on the default view)
    ref = eng.solve(p, model="centered", resonance="internal-2to1", t=req.t)
    phi = np.concatenate([c.mst["phi"] for c in chunks])
    np.testing.assert_allclose(phi, ref.phi, rtol=0, atol=1e-13)
    np.testing.assert_allclose(res.mst["a1"], ref.a1, rtol=1e-12)
    # the third-order solution meets the initial state (initial amplitudes are solved for it)
    assert res.mst["phi"][0] == pytest.approx(p.phi0, rel=1e-9)
    assert res.mst["u"][0] == pytest.approx(p.u_s("centered") + p.u0, abs=1e-12)


def test_operator_caps_refuse_oversized_runs_naming_the_cap(monkeypatch):
    monkeypatch.setenv("PENDABSORB_MAX_T_END", "100")
    monkeypatch.setenv("PENDABSORB_MAX_POINTS", "1000")
    p = Parameters.preset("free", "centered")
    with pytest.raises(ParameterError, match="PENDABSORB_MAX_T_END") as info:
        svc.RunRequest(p, t_end=200.0, points=500)
    assert info.value.name == "t_end"
    with pytest.raises(ParameterError, match="PENDABSORB_MAX_POINTS"):
        svc.RunRequest(p, t_end=50.0, points=5000)
    svc.RunRequest(p, t_end=100.0, points=1000)  # at the caps: allowed


def test_compute_budget_stops_a_run_with_a_message_and_is_not_cached(monkeypatch):
    ticks = iter(float(i) for i in range(10**6))  # every deadline read advances 1 s of "compute"
    monkeypatch.setenv("PENDABSORB_COMPUTE_BUDGET_S", "2.5")
    monkeypatch.setattr(svc.limits.Limits, "deadline",
                        lambda self, *_: svc.limits.Deadline(self.compute_budget_s, lambda: next(ticks)))
    service = svc.SimulationService(svc.ServiceOptions(first_chunk=100, chunk=100))
    req = svc.RunRequest(Parameters.preset("free", "centered"), t_end=50.0, points=1001)
    res = service.run(req)
    assert res.status == "budget_exceeded" and "budget" in res.message
    t, phi = res.full["t"], res.full["phi"]
    assert np.isfinite(phi[:100]).all() and np.isnan(phi[-1]) and t[-1] == 50.0  # partial, not faked
    assert service.cached(req) is None
    monkeypatch.setenv("PENDABSORB_COMPUTE_BUDGET_S", "86400")
    assert service.run(req).status == "ok"


def test_a_too_long_run_is_refused_with_the_cap_in_force(monkeypatch):
    """t_end = 1e9 beyond both the hard bound (1e5 s) and this server's cap: the message names the
    cap the operator set, not the hard bound (a student reads the number and tries it)."""
    monkeypatch.setenv("PENDABSORB_MAX_T_END", "5000")
    with pytest.raises(ParameterError) as info:
        svc.RunRequest(Parameters(), t_end=1e9)
    assert "5000" in str(info.value) and "1e+05" not in str(info.value) and "1e5" not in str(info.value)
