"""The compiled DOP853 against scipy's solve_ivp, its order, its step control and its failure modes.

References are independent of the code under test: scipy's ``solve_ivp(method="DOP853")`` on
the plain-Python right-hand side ``models.rhs_python`` (a separate transcription of the
equations), and the classical order 8 of the method measured from fixed-step runs.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from pendabsorb import ParameterError, Parameters, SimulationOptions, Trajectory, simulate
from pendabsorb.integrate import STATUS_NAMES, integrate_raw
from pendabsorb.model import equations as models
from pendabsorb.model.parameters import MODELS, PHI_MAX
from pendabsorb.model.presets import PRESETS


def _scipy(params, model, t_eval, rtol, atol, **kw):
    return solve_ivp(models.rhs_python(params, model), (t_eval[0], t_eval[-1]), models.initial_state(params, model),
                     method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval, **kw)


# ---- acceptance: every model and preset agrees with a tighter scipy run ------------------
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", list(PRESETS))
def test_agrees_with_solve_ivp_every_model_and_preset(model, name):
    params = Parameters.preset(name, model)
    traj = simulate(params, model=model, t_end=100.0, points=2001, rtol=1e-11, atol=1e-13)
    assert traj.success, traj.message
    assert len(traj.t) == 2001 and traj.t[-1] == 100.0
    ref = _scipy(params, model, traj.t, 1e-12, 1e-14)
    assert ref.success
    err_phi = np.max(np.abs(traj.phi - ref.y[0]))
    err_u = np.max(np.abs(traj.u - ref.y[2]))
    assert err_phi <= 1e-8, err_phi
    assert err_u <= 1e-8, err_u
    # velocities too (not required, but a wrong dense-output derivative stage would show here)
    assert np.max(np.abs(traj.dphi - ref.y[1])) <= 1e-7
    assert np.max(np.abs(traj.du - ref.y[3])) <= 1e-7


# ---- the step control is scipy's -----------------------------------------------------------
@pytest.mark.parametrize("model,name", [("centered", "primary"), ("exact", "internal-2to1"), ("printed", "pivot")])
def test_same_steps_as_scipy(model, name):
    """Accepted steps and RHS counts equal solve_ivp's (this is what copying its control means)."""
    params = Parameters.preset(name, model)
    rtol, atol = 1e-9, 1e-11
    steps = solve_ivp(models.rhs_python(params, model), (0.0, 60.0), models.initial_state(params, model),
                      method="DOP853", rtol=rtol, atol=atol)
    n_acc_scipy = len(steps.t) - 1
    # scipy: 2 evaluations to start (f(t0) and select_initial_step), 12 per step attempt
    attempts_scipy = (steps.nfev - 2) // 12
    assert (steps.nfev - 2) % 12 == 0
    # sample at scipy's own step ends: each then costs the 3 extra dense-output stages
    Y, n_out, status, n_steps, n_acc, n_rej, n_rhs = integrate_raw(
        models.MODEL_ID[model], models.initial_state(params, model), models.pack(params, model), steps.t, rtol, atol)
    assert status == 0 and n_out == len(steps.t)
    assert abs(n_acc - n_acc_scipy) <= 2
    assert abs(n_steps - attempts_scipy) <= 2
    assert n_steps == n_acc + n_rej
    if n_acc == n_acc_scipy:
        # same steps -> the samples at the step ends are the same numbers up to round-off
        assert np.max(np.abs(Y - steps.y.T)) <= 1e-11
    # sampled only at both ends, only the first and the last step pay for the dense stages
    *_, n_rhs_ends = integrate_raw(models.MODEL_ID[model], models.initial_state(params, model),
                                   models.pack(params, model), np.array([0.0, 60.0]), rtol, atol)
    assert abs(n_rhs_ends - (steps.nfev + 2 * 3)) <= 2 * 12


def test_rhs_count_equals_scipy_nfev_with_t_eval():
    """With a t_eval grid both evaluate the dense stages only on steps holding an output time."""
    params = Parameters.preset("internal-1to1", "centered")
    t_eval = np.linspace(0.0, 50.0, 37)
    ref = _scipy(params, "centered", t_eval, 1e-10, 1e-12)
    traj = simulate(params, model="centered", t_end=50.0, points=37, rtol=1e-10, atol=1e-12)
    assert abs(traj.n_rhs - ref.nfev) <= 2 * 15
    assert np.max(np.abs(traj.phi - ref.y[0])) <= 1e-10


# ---- dense output ------------------------------------------------------------------------------
def test_dense_output_equals_solve_ivp_dense_output():
    params = Parameters.preset("saturation", "exact")
    traj = simulate(params, model="exact", t_end=40.0, points=4001, rtol=1e-12, atol=1e-14)
    sol = solve_ivp(models.rhs_python(params, "exact"), (0.0, 40.0), models.initial_state(params, "exact"),
                    method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
    Yref = sol.sol(traj.t)
    for k, arr in enumerate((traj.phi, traj.dphi, traj.u, traj.du)):
        assert np.max(np.abs(arr - Yref[k])) <= 1e-11


def test_arbitrary_sorted_output_times():
    """integrate_raw samples any non-decreasing t_eval (repeats allowed), as solve_ivp's t_eval."""
    params = Parameters.preset("pivot", "printed")
    rng = np.random.default_rng(3)
    t_eval = np.sort(np.concatenate([[0.0, 30.0], rng.uniform(0, 30, 200), [7.5, 7.5]]))
    Y, n_out, status, *_ = integrate_raw(models.MODEL_ID["printed"], models.initial_state(params, "printed"),
                                         models.pack(params, "printed"), t_eval, 1e-11, 1e-13)
    ref = solve_ivp(models.rhs_python(params, "printed"), (0.0, 30.0), models.initial_state(params, "printed"),
                    method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
    assert status == 0 and n_out == len(t_eval)
    assert np.max(np.abs(Y - ref.sol(t_eval).T)) <= 1e-9


def test_any_state_dimension_variational_system():
    """The core is n-generic: the 20-dim variational system (models.rhs ids >= 10) vs solve_ivp."""
    params = Parameters.preset("primary", "exact")
    mid = models.VARIATIONAL + models.MODEL_ID["exact"]
    p = models.pack(params, "exact")
    y0 = np.concatenate([models.initial_state(params, "exact"), np.eye(4).ravel()])

    def fun(t, y):  # scipy drives the same compiled RHS: this isolates the integrator
        dy = np.empty(20)
        models.rhs(mid, t, np.ascontiguousarray(y), p, dy)
        return dy

    t_eval = np.linspace(0.0, 10.0, 51)
    Y, n_out, status, *_ = integrate_raw(mid, y0, p, t_eval, 1e-11, 1e-13)
    ref = solve_ivp(fun, (0.0, 10.0), y0, method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t_eval)
    assert status == 0 and n_out == 51 and Y.shape == (51, 20)
    assert np.max(np.abs(Y - ref.y.T) / (1.0 + np.abs(ref.y.T))) <= 1e-8


# ---- convergence order -------------------------------------------------------------------------
def test_fixed_step_error_shows_order_eight():
    """Global error at t = 10 s vs constant h: log-log slope ~ 8 (a wrong coefficient drops it)."""
    params = dataclasses.replace(Parameters.preset("free", "exact"), phi0=0.5)
    y0, p = models.initial_state(params, "exact"), models.pack(params, "exact")
    T = 10.0
    ref = solve_ivp(models.rhs_python(params, "exact"), (0.0, T), y0, method="DOP853", rtol=1e-13, atol=1e-15)
    hs, errs = [], []
    for n in (40, 56, 80, 113, 160):
        Y, n_out, status, n_steps, n_acc, n_rej, n_rhs = integrate_raw(
            2, y0, p, np.array([0.0, T]), 1e-9, 1e-11, fixed_step=T / n)
        assert status == 0 and n_acc == n and n_rej == 0
        hs.append(T / n)
        errs.append(np.max(np.abs(Y[-1] - ref.y[:, -1])))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 7.5 <= slope <= 8.6, (slope, errs)


def test_error_follows_tolerance():
    """Adaptive runs: error vs rtol has slope ~ 1 (the controller does what it promises)."""
    params = Parameters.preset("primary", "centered")
    t = np.linspace(0.0, 30.0, 301)
    ref = _scipy(params, "centered", t, 1e-13, 1e-15)
    tols, errs = [1e-6, 1e-7, 1e-8, 1e-9], []
    for tol in tols:
        traj = simulate(params, model="centered", t_end=30.0, points=301, rtol=tol, atol=tol * 1e-2)
        errs.append(np.max(np.abs(traj.phi - ref.y[0])))
    slope = np.polyfit(np.log(tols), np.log(errs), 1)[0]
    assert 0.7 <= slope <= 1.3, (slope, errs)


# ---- failure modes end with a status, never an exception or a hang ------------------------------
@pytest.mark.timeout(120)
def test_huge_forcing_diverges_with_message():
    params = Parameters(F=1e4, Omega1=0.0)
    traj = simulate(params, model="exact", t_end=100.0)
    assert traj.status == "diverged" and not traj.success
    assert "phi" in traj.message and f"{PHI_MAX:g} rad" in traj.message
    assert 0 < len(traj.t) < 2001 and traj.t[-1] < 100.0
    assert np.all(np.isfinite(traj.phi)) and np.all(np.isfinite(traj.u))
    assert np.all(np.abs(traj.phi[:-1]) <= PHI_MAX)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("model", ["printed", "centered", "exact"])
def test_softening_spring_blow_up_diverges(model):
    """A strong kick pushes u over the softening well's rim: u -> inf in finite time."""
    kmin = -(4 * 20.0**3) / (27 * 9.81**2)
    params = Parameters(k1=20.0, k2=0.5 * kmin, du0=20.0)
    traj = simulate(params, model=model, t_end=100.0)
    assert traj.status == "diverged", traj.message
    assert traj.message and len(traj.t) < 2001
    assert traj.u[-1] > 10.0  # it did run away along u
    # with the state bound off, the same blow-up ends as a step-size collapse, not a hang
    Y, n_out, status, *_ = integrate_raw(models.MODEL_ID[model], models.initial_state(params, model),
                                         models.pack(params, model), np.linspace(0, 100, 2001), 1e-9, 1e-11,
                                         y_max=math.inf)
    assert STATUS_NAMES[status] in ("step_size_collapse", "diverged")
    assert n_out < 2001


def test_max_steps_cap_is_honoured():
    traj = simulate(Parameters.preset("primary", "exact"), model="exact", t_end=100.0, max_steps=50)
    assert traj.status == "max_steps" and "max_steps" in traj.message
    assert traj.n_steps == 50 == traj.n_accepted + traj.n_rejected
    assert 0 < len(traj.t) < 2001
    # the samples it did produce are right
    ref = _scipy(traj.params, "exact", traj.t, 1e-12, 1e-14)
    assert np.max(np.abs(traj.phi - ref.y[0])) <= 1e-7


def test_non_finite_state_is_a_divergence():
    Y, n_out, status, *_ = integrate_raw(1, np.array([0.1, 0.0, 0.0, 0.0]), np.full(models.N_PACK, np.nan),
                                         np.linspace(0, 1, 5), 1e-9, 1e-11)
    assert STATUS_NAMES[status] == "diverged" and n_out == 0 and np.all(np.isnan(Y))


# ---- chunked runs and the result object -----------------------------------------------------------
def test_continuing_in_chunks_matches_one_run():
    params = Parameters.preset("internal-2to1", "centered")
    whole = simulate(params, model="centered", t_end=100.0, points=1001, rtol=1e-12, atol=1e-14)
    first = simulate(params, model="centered", t_end=50.0, points=501, rtol=1e-12, atol=1e-14)
    second = simulate(params, model="centered", t_start=50.0, t_end=100.0, points=501, rtol=1e-12, atol=1e-14,
                      y0=first.state)
    assert second.t[0] == 50.0
    assert np.max(np.abs(np.concatenate([first.phi, second.phi[1:]]) - whole.phi)) <= 1e-9
    assert np.max(np.abs(np.concatenate([first.u, second.u[1:]]) - whole.u)) <= 1e-9


def test_trajectory_contents():
    params = Parameters.preset("pivot", "exact")
    traj = simulate(params, model="exact", t_end=10.0, points=101)
    assert isinstance(traj, Trajectory) and traj.success
    assert list(traj.columns()) == ["t", "phi", "dphi", "u", "du"]
    assert traj.params is params and traj.model == "exact" and isinstance(traj.options, SimulationOptions)
    assert traj.n_steps == traj.n_accepted + traj.n_rejected and traj.n_rhs > 12 * traj.n_steps
    assert traj.energy is not None and traj.energy.shape == traj.t.shape
    # initial sample is the initial state, u = u_s + u0
    assert traj.phi[0] == params.phi0 and traj.u[0] == pytest.approx(params.u_s("exact") + params.u0, abs=0)
    pos = traj.positions
    assert set(pos) == {"pivot_x", "pivot_y", "bob_x", "bob_y", "absorber_x", "absorber_y"}
    np.testing.assert_allclose(np.hypot(pos["bob_x"] - pos["pivot_x"], pos["bob_y"] - pos["pivot_y"]), params.ell)
    np.testing.assert_allclose(pos["pivot_y"], params.b * np.sin(params.Omega * traj.t))
    summary = json.loads(json.dumps(traj.summary()))
    assert summary["status"] == "success" and summary["model"] == "exact"
    assert summary["parameters"] == params.as_dict() and summary["options"]["points"] == 101
    assert simulate(params, model="centered", t_end=1.0).energy is None


def test_simulate_rejects_bad_arguments():
    p = Parameters()
    with pytest.raises(ParameterError, match="model"):
        simulate(p, model="rigid")
    with pytest.raises(ParameterError, match="y0"):
        simulate(p, y0=[0.1, 0.0, np.nan, 0.0])
    with pytest.raises(ParameterError, match="y0"):
        simulate(p, y0=[0.1, 0.0])
    with pytest.raises(ParameterError, match="t_end"):
        simulate(p, t_end=-1.0)
    with pytest.raises(ParameterError, match="params"):
        simulate({"M": 2.0})
    with pytest.raises(ParameterError, match="t_eval"):
        integrate_raw(1, [0.1, 0, 0, 0], models.pack(p, "centered"), [1.0, 0.5], 1e-9, 1e-11)


# ---- options: hypothesis over bad inputs ---------------------------------------------------------
_not_a_number = st.sampled_from([float("nan"), float("inf"), -float("inf"), "abc", None, True])
_bad = {
    "t_end": st.one_of(_not_a_number, st.floats(-1e6, 0.0)),
    "points": st.one_of(st.integers(max_value=1), st.integers(min_value=10_000_001, max_value=10**12),
                        st.floats(2.5, 100.5).filter(lambda v: v != int(v)), st.just("100"), st.just(True)),
    "rtol": st.one_of(_not_a_number, st.floats(0.0, 9.9e-15), st.floats(0.0101, 1e6), st.floats(-1e3, 0.0)),
    "atol": st.one_of(_not_a_number, st.floats(-1e3, 0.0), st.floats(0.0, 1e-31, exclude_min=True),
                      st.floats(1.0001, 1e6)),
    "max_steps": st.one_of(st.integers(max_value=0), st.floats(1.5, 1e3), st.just("10"), st.just(None)),
    "t_start": st.one_of(_not_a_number, st.floats(1e9 + 1e3, 1e12)),
}


@settings(max_examples=150, deadline=None)
@given(data=st.data(), name=st.sampled_from(sorted(_bad)))
def test_options_reject_bad_values_naming_the_option(data, name):
    value = data.draw(_bad[name])
    with pytest.raises(ParameterError) as info:
        SimulationOptions(**{name: value})
    err = info.value
    assert err.name == name and name in str(err)
    assert isinstance(err, ValueError)


@settings(max_examples=50, deadline=None)
@given(t_start=st.floats(-1e3, 1e3), span=st.floats(1e-3, 1e4), points=st.integers(2, 100_000),
       rtol=st.floats(1e-14, 1e-2), atol=st.floats(1e-30, 1.0))
def test_options_accept_good_values(t_start, span, points, rtol, atol):
    opts = SimulationOptions(t_start=t_start, t_end=t_start + span, points=points, rtol=rtol, atol=atol)
    grid = opts.t_eval()
    assert grid.size == points and grid[0] == t_start


def test_options_t_end_must_exceed_t_start():
    with pytest.raises(ParameterError, match="t_end"):
        SimulationOptions(t_start=5.0, t_end=5.0)


# ---- the numba cache follows changes of models.py -------------------------------------------------
_DEP = '''from numba import njit


@njit(cache=True)
def value():
    return {v}
'''
_USER = '''import sys
from numba import njit

import dep
from pendabsorb.integrate import guard_numba_cache


@njit(cache=True)
def call():
    return dep.value()


if "--guard" in sys.argv:
    guard_numba_cache([call], [dep.__file__], "user.dep-stamp")
print(call())
'''


@pytest.mark.slow
def test_guard_numba_cache_recompiles_after_dependency_change(tmp_path):
    """Without the guard numba reuses a kernel that inlined the old dependency; with it, not."""
    import subprocess
    import sys
    import time

    (tmp_path / "user.py").write_text(_USER)

    def run(v, guard):
        (tmp_path / "dep.py").write_text(_DEP.format(v=v))
        time.sleep(0.02)  # distinct mtime for numba's own stamp of dep.py
        cmd = [sys.executable, "user.py"] + (["--guard"] if guard else [])
        out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, check=True)
        return float(out.stdout.split()[-1])

    assert run(1.0, guard=True) == 1.0
    assert run(2.0, guard=False) == 1.0  # numba's documented limitation: stale inlined code
    assert run(3.0, guard=True) == 3.0   # the guard notices the new source and recompiles


# ---- the resumable stepper (the service's chunked runs) ----------------------------------
from pendabsorb.integrate import METHODS, stepper  # noqa: E402

_CHUNKS = ((0, 1), (1, 500), (499, 3000), (3000, 3000), (3000, 3001), (3001, 5000))  # one overlap, one empty


def _chunked(st, t):
    rows = []
    for a, b in _CHUNKS:
        if a == b:
            continue
        r = st.step(t[a:b])
        rows.append(r.y[1:] if a == 499 else r.y)  # sample 499 served twice: from the kept interpolant
    return np.concatenate(rows), r


@pytest.mark.parametrize("model", ["centered", "exact"])
def test_stepper_chunks_equal_one_simulate_over_the_whole_span(model):
    """The chunks take the steps of one run over [0, t_end] (the step size and the last step's
    interpolant are kept), so they equal it exactly -- not to the tolerance, as a run restarted
    per chunk does (a fresh initial step at every chunk)."""
    p = Parameters.preset("primary", model)
    t = np.linspace(0.0, 200.0, 5000)
    tr = simulate(p, model=model, t_end=200.0, points=5000)
    Y, last = _chunked(stepper(p, model, 0.0, 200.0), t)
    np.testing.assert_allclose(Y, np.column_stack([tr.phi, tr.dphi, tr.u, tr.du]), rtol=1e-12, atol=1e-14)
    assert last.status == tr.status == "success" and last.message == tr.message
    assert (last.counts["n_accepted"], last.counts["n_rejected"], last.counts["n_rhs"]) == (
        tr.n_accepted, tr.n_rejected, tr.n_rhs)


def test_scipy_method_agrees_with_compiled():
    """scipy's own DOP853, stepped by hand on the same right-hand side, takes the same steps."""
    assert set(METHODS) == {"compiled", "scipy"}
    p = Parameters.preset("internal-2to1", "centered")
    t = np.linspace(0.0, 200.0, 5000)
    a, ra = _chunked(stepper(p, "centered", 0.0, 200.0, method="compiled", rtol=1e-11, atol=1e-13), t)
    b, rb = _chunked(stepper(p, "centered", 0.0, 200.0, method="scipy", rtol=1e-11, atol=1e-13), t)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert ra.counts == rb.counts and ra.status == rb.status == "success"


@pytest.mark.parametrize("method", ["compiled", "scipy"])
def test_stepper_stops_with_the_simulate_status_and_refuses_going_back(method):
    p = Parameters(phi0=0.3, F=50.0, Omega1=1.0)  # a torque that whirls the pendulum past PHI_MAX
    tr = simulate(p, model="printed", t_end=200.0, points=2001)
    t = np.linspace(0.0, 200.0, 2001)
    st = stepper(p, "printed", 0.0, 200.0, method=method)
    first = st.step(t[:1000])
    rest = st.step(t[1000:]) if first.success else first
    assert rest.status == tr.status == "diverged" and "phi" in rest.message
    assert len(first.t) + (len(rest.t) if rest is not first else 0) == len(tr.t)
    assert len(st.step(t[-2:]).t) == 0  # a stopped run stays stopped
    ok = stepper(p, "printed", 0.0, 200.0, method=method)
    ok.step(t[:10])
    with pytest.raises(ParameterError, match="t_eval"):
        ok.step(t[:5])  # before the last chunk
    with pytest.raises(ParameterError, match="method"):
        stepper(p, "printed", 0.0, 1.0, method="rk4")
