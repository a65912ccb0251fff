"""Multiple-scales engine: bookkeeping, backbone, stability agreement, generated code, API errors."""

import importlib
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from pendabsorb import ParameterError, Parameters, simulate
from pendabsorb.model.presets import PRESETS
from pendabsorb.perturbation import (
    RESONANCES,
    codegen,
    derive,
    modulation_equations,
    resonance_curve,
    sets,
    solve,
    steady_states,
)

HATTED = ("c1_hat", "c2_hat", "f_hat", "a_hat", "b_hat", "gamma0", "dgamma0", "xi0", "dxi0")


def scaled_preset(name, eps, model="centered", **hatted):
    """The preset with its hatted values kept at the new eps (scaled entry)."""
    base = Parameters.preset(name, model)
    s = base.scaled
    vals = {k: getattr(s, k) for k in HATTED}
    vals.update(hatted)
    return base.with_values(eps=eps, **vals)


# ---- eps is bookkeeping ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["primary", "internal-1to1", "internal-2to1", "pivot", "saturation"])
def test_eps_is_bookkeeping_with_physical_entry(name):
    """Same physical inputs, eps = 0.1 and 0.05: the physical third-order solution is identical."""
    p1 = Parameters.preset(name, "centered").with_values(eps=0.1)
    p2 = p1.with_values(eps=0.05)  # physical values kept, hatted values change
    assert p1.F == p2.F and p1.C1 == p2.C1 and p1.phi0 == p2.phi0
    res = PRESETS[name].resonance
    s1 = solve(p1, model="centered", resonance=res, t_end=60.0, points=3001, entry="physical")
    s2 = solve(p2, model="centered", resonance=res, t_end=60.0, points=3001, entry="physical")
    scale = np.max(np.abs(s1.phi))
    rel = np.max(np.abs(s1.phi - s2.phi)) / scale
    rel_u = np.max(np.abs(s1.u - s2.u)) / np.max(np.abs(s1.u))
    print(f"{name}: max |phi(0.1) - phi(0.05)| / max|phi| = {rel:.2e}, u: {rel_u:.2e}")
    assert rel <= 1e-10
    assert rel_u <= 1e-9
    assert not np.allclose(s1.gamma, s2.gamma)  # the scaled solution does move with eps


# ---- backbone ------------------------------------------------------------------------------------
def _crossing_frequency(t, x):
    s = np.signbit(x)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return math.pi * (len(tc) - 1) / (tc[-1] - tc[0]), len(tc)


@pytest.mark.parametrize("eps", [0.05, 0.1])
def test_backbone_frequency(eps):
    """No damping or forcing (`none`): predicted omega1 + dtheta1/dt vs zero crossings of the full phi."""
    base = Parameters.preset("free", "centered")
    p = base.with_values(eps=eps, gamma0=1.0, dgamma0=0.0, xi0=0.0, dxi0=0.0, c1_hat=0.0, c2_hat=0.0, f_hat=0.0)
    w1, _ = p.omega_linear("centered")
    T = 60 * 2 * math.pi / w1
    sol = solve(p, model="centered", resonance="none", t_end=T, points=20001)
    pred = w1 + (sol.theta1[-1] - sol.theta1[0]) / (sol.t[-1] - sol.t[0])
    tr = simulate(p, model="centered", t_end=T, points=60001, rtol=1e-11, atol=1e-13)
    meas, n = _crossing_frequency(tr.t, tr.phi)
    shift = pred - w1
    print(f"eps={eps}: omega1={w1:.6f}, predicted {pred:.7f} (shift {shift:.3e}), measured {meas:.7f} "
          f"over {n} crossings; gap = {100 * abs(meas - pred) / abs(shift):.2f} % of the shift")
    assert n >= 100
    assert abs(shift) > 1e-4  # a real nonlinear shift to compare against
    assert abs(meas - pred) <= 0.05 * abs(shift)


# ---- stability: eigenvalues and Routh-Hurwitz agree on every branch point ------------------------
@pytest.mark.parametrize("name,span", [("primary", 4.0), ("internal-1to1", 4.0), ("internal-2to1", 3.0),
                                       ("saturation", 3.0)])
def test_eigenvalues_and_routh_hurwitz_agree(name, span):
    p = scaled_preset(name, 0.05)
    res = PRESETS[name].resonance
    vary = "sigma1" if "primary" in res else "sigma2"
    curve = resonance_curve(p, model="centered", resonance=res, vary=vary, start=-span, stop=span, points=200)
    assert curve.branches, curve.message
    n = 0
    for br in curve.branches:
        assert np.array_equal(br.stable, br.stable_rh), name
        n += len(br.values)
    rows = curve.rows()
    assert len(rows) == n and set(rows[0]) == {vary, "branch", "phi_amp", "u_amp", "a1", "a2", "stable", "label",
                                                "valid"}
    print(f"{name}: {len(curve.branches)} branches, {n} points, "
          f"{sum(int(b.stable.sum()) for b in curve.branches)} stable, folds "
          f"{sum(lab == 'fold' for b in curve.branches for lab in b.labels)}")


def test_primary_curve_has_two_folds_and_unstable_middle():
    """Softening primary resonance: one branch folding twice, the middle part unstable."""
    p = scaled_preset("primary", 0.05, f_hat=2.0)
    c = resonance_curve(p, model="centered", resonance="primary", vary="sigma1", start=-5, stop=5, points=300)
    folds = [i for b in c.branches for i, lab in enumerate(b.labels) if lab == "fold"]
    assert len(folds) == 2
    b = c.branches[0]
    i0, i1 = sorted(folds)
    assert not b.stable[i0 + 2: i1 - 1].any() and b.stable[: i0 - 2].all() and b.stable[i1 + 2:].all()


def test_steady_state_amplitude_agrees_with_eps_a1_and_linear_theory():
    """Weak forcing: a1 -> the linear resonance amplitude f/(c1 omega1) (inertia divided out)."""
    p = scaled_preset("primary", 0.02, f_hat=0.01)
    ss = [s for s in steady_states(p, model="centered", resonance="primary") if s.stable]
    assert len(ss) == 1
    w1, _ = p.omega_linear("centered")
    I0 = p.reduced.inertia0["centered"]
    r = p.reduced
    lin = (r.f / I0) / ((r.c1 / I0) * w1)  # phi amplitude of the linear oscillator at resonance
    assert ss[0].phi_amp == pytest.approx(lin, rel=2e-3)
    assert ss[0].phi_amp == pytest.approx(p.eps * ss[0].a1, rel=2e-3)


# ---- generated code ------------------------------------------------------------------------------
@pytest.mark.parametrize("model,res", [("centered", "primary"), ("exact", "primary,internal-2to1")])
def test_generated_module_is_reproduced(model, res):
    """The committed generated module equals a fresh derivation (no hand edits, no drift)."""
    mod = importlib.import_module(f"pendabsorb.perturbation._generated.{codegen.module_name(model, res)}")
    with open(mod.__file__, encoding="utf-8") as fh:
        committed = fh.read()
    assert codegen.generate(model, res) == committed


@pytest.mark.slow
def test_cold_derivation_time_is_reported():
    """A cold derivation of the largest case in a fresh interpreter (the time is printed; the
    60 s criterion is checked in bench/mst.py, not here)."""
    code = ("import time; t=time.perf_counter(); from pendabsorb.perturbation import codegen; "
            "codegen.generate('exact', 'pivot-absorber,internal-2to1'); print(time.perf_counter()-t)")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    print(f"cold derivation exact/pivot-absorber,internal-2to1: {float(out.stdout):.1f} s "
          f"(process {time.perf_counter() - t0:.1f} s)")


def test_every_consistent_set_is_generated_or_rejected():
    from pendabsorb.perturbation._generated import CASES

    for model in derive.MST_MODELS:
        for res in derive.supported_sets():
            if (model, res) in CASES:
                eq = modulation_equations(model, res)
                assert r"\dot A_{1}" in eq.latex() and "Routh" in eq.latex()
            else:
                with pytest.raises(ParameterError) as ei:
                    modulation_equations(model, res)
                assert ei.value.name == "resonance"


def test_expansion_frequencies_match_parameters():
    """The engine's omega_j^2 (from the sympy expansion) equal the linear frequencies of parameters.py."""
    import sympy as sp

    p = Parameters(k1=17.0, k2=3.0, M=1.5, m=0.7, ell=0.9, ell0=0.4)
    for model in derive.MST_MODELS:
        ex = derive.expand_model(model)
        vals = dict(zip(derive.INPUT_SYMBOLS, [p.M, p.m, p.ell, p.ell0, p.g, p.k1, p.k2, p.u_s(model)]))
        w1 = math.sqrt(float(sp.sympify(ex.w1sq).subs(vals)))
        w2 = math.sqrt(float(sp.sympify(ex.w2sq).subs(vals)))
        assert (w1, w2) == pytest.approx(p.omega_linear(model), rel=1e-12)


# ---- errors and validity ---------------------------------------------------------------------------
@pytest.mark.parametrize("bad", ["", "bogus", "none,primary", "primary,primary", "pivot-pendulum,pivot-absorber",
                                 "internal-1to1,internal-2to1"])
def test_bad_resonance_sets(bad):
    with pytest.raises(ParameterError) as ei:
        sets.parse(bad)
    assert ei.value.name == "resonance"


def test_resonance_names_and_order_independence():
    assert RESONANCES == ("none", "primary", "pivot-pendulum", "pivot-absorber", "internal-1to1", "internal-2to1")
    assert sets.key(sets.parse("internal-2to1, primary")) == "primary,internal-2to1"


def test_small_divisor_is_reported_not_divided_by():
    """The default printed spring sits 3 % from omega2 = 2 omega1: primary alone must flag it."""
    p = Parameters.preset("primary", "printed")
    s = solve(p, model="printed", resonance="primary", t_end=20.0, points=201)
    assert s.status == "warning" and any("small divisor" in w for w in s.validity)
    assert np.all(np.isfinite(s.phi))
    s2 = solve(p, model="printed", resonance="primary,internal-2to1", t_end=20.0, points=201)
    assert not any("small divisor" in w for w in s2.validity)


def test_validity_flags_large_hatted_values():
    p = scaled_preset("primary", 0.05, c2_hat=20.0)
    s = solve(p, model="centered", resonance="primary", t_end=10.0, points=101)
    assert any("c2_hat" in w and "O(1)" in w for w in s.validity)


def test_solution_api_contract():
    p = Parameters.preset("primary", "centered")
    t = np.linspace(0.0, 5.0, 11)
    s = solve(p, model="centered", resonance="primary", t=t)
    cols = s.columns()
    assert list(cols) == ["phi_mst", "dphi_mst", "u_mst", "du_mst", "a1", "a2", "theta1", "theta2"]
    assert all(len(v) == len(t) for v in cols.values())
    assert s.phi[0] == pytest.approx(p.phi0, abs=1e-13) and s.du[0] == pytest.approx(p.du0, abs=1e-13)
    import json

    json.dumps(s.summary())
    with pytest.raises(ParameterError):
        solve(p, model="linear", resonance="primary")
    with pytest.raises(ParameterError):
        solve(p, t=np.array([1.0, 0.5]))
    with pytest.raises(ParameterError):
        resonance_curve(p, vary="k1", start=0, stop=1)
    with pytest.raises(ParameterError):
        resonance_curve(p, resonance="primary", vary="sigma3", start=0, stop=1)


def test_cli_resonance_and_modulation(tmp_path, capsys):
    from pendabsorb.cli import main

    out = tmp_path / "r.csv"
    assert main(["resonance", "--preset", "primary", "--resonance", "primary", "--vary", "sigma1", "--from", "-2",
                 "--to", "2", "--points", "40", "--out", str(out)]) == 0
    head = out.read_text().splitlines()[0]
    assert head == "sigma1,branch,phi_amp,u_amp,a1,a2,stable,label,valid"
    js = tmp_path / "r.json"
    assert main(["resonance", "--preset", "primary", "--vary", "Omega1", "--from", "2.4", "--to", "2.7",
                 "--points", "40", "--out", str(js)]) == 0
    import json

    doc = json.loads(js.read_text())
    assert "equations" in doc and doc["equations"]["modulation"]
    assert main(["modulation", "--resonance", "primary,internal-1to1", "--latex"]) == 0
    assert r"\dot A_{2}" in capsys.readouterr().out
    assert main(["modulation", "--resonance", "primary,pivot-pendulum"]) == 2


def test_compiled_continuation_matches_shared_continuation():
    """The numba predictor-corrector and pendabsorb.dynamics.continuation trace the same branch and folds."""
    p = scaled_preset("primary", 0.05, f_hat=2.0)
    kw = dict(model="centered", resonance="primary", vary="sigma1", start=-5, stop=5, points=200)
    a = resonance_curve(p, engine="compiled", **kw)
    b = resonance_curve(p, engine="shared", **kw)
    assert len(a.branches) == len(b.branches) == 1
    fa = [a.branches[0].values[i] for i, lab in enumerate(a.branches[0].labels) if lab]
    fb = [b.branches[0].values[i] for i, lab in enumerate(b.branches[0].labels) if lab]
    assert len(fa) == len(fb) == 2
    span = 10.0 / 200
    assert np.allclose(sorted(fa), sorted(fb), atol=span)  # compiled flags the nearest point, shared locates
    # the same curve: amplitude at common parameter values on the stable lower/upper parts
    for br_a, br_b in zip(a.branches, b.branches):
        assert br_a.a1.max() == pytest.approx(br_b.a1.max(), rel=1e-3)
        assert np.array_equal(br_a.stable, br_a.stable_rh) and np.array_equal(br_b.stable, br_b.stable_rh)


@pytest.mark.parametrize("res", ["primary,internal-2to1", "pivot-absorber,internal-2to1", "primary,internal-1to1"])
def test_folded_series_equals_the_full_sum(res):
    """Folding onto one row per conjugate pair (rows sharing n + m summed) changes nothing."""
    from pendabsorb.perturbation.cases import get_case
    from pendabsorb.perturbation.reconstruct import reconstruct
    from pendabsorb.perturbation.solution import evaluate, series_at

    case = get_case("centered", res)
    ev = evaluate(case, Parameters.preset("internal-2to1", "centered"))
    t = np.linspace(0.0, 30.0, 301)
    xB = np.tile([0.3, -0.2, 0.25, 0.1], (len(t), 1))
    full = np.empty((4, len(t)))
    reconstruct(t, xB, ev.lam, ev.serc, case.SER_VAR, case.SER_MONO, case.SER_FREQ, ev.omega, full)
    assert np.allclose(series_at(ev, t, xB), full, rtol=1e-12, atol=1e-14)
