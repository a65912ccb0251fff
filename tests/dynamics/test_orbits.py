"""Variational kernels, shooting, Floquet multipliers and branch following of periodic orbits."""

import numpy as np
import pytest
import sympy as sp

from pendabsorb import Parameters
from pendabsorb.model import equations as models
from pendabsorb.model import symbolic as S

PARAMS = Parameters(C1=0.3, C2=0.2, F=0.5, Omega=2.3, Omega1=3.1, a=0.05, b=0.07, k2=3.0)


def _fd_jacobian(mid, t, y, pk, h=1e-6):
    Jf = np.empty((4, 4))
    for j in range(4):
        yp, ym = y.copy(), y.copy()
        yp[j] += h
        ym[j] -= h
        a, b = np.empty(4), np.empty(4)
        models.rhs(mid, t, yp, pk, a)
        models.rhs(mid, t, ym, pk, b)
        Jf[:, j] = (a - b) / (2 * h)
    return Jf


@pytest.mark.parametrize("model", ["printed", "centered", "exact", "linear"])
def test_jacobian_matches_finite_differences(model):
    pk = models.pack(PARAMS, model)
    mid = models.model_id(model)
    y = np.array([0.4, -0.3, PARAMS.u_s(model) + 0.1, 0.2])
    J = np.empty((4, 4))
    models.jacobian(mid, 0.7, y, pk, J)
    np.testing.assert_allclose(J, _fd_jacobian(mid, 0.7, y, pk), atol=1e-8)


@pytest.mark.parametrize("model", ["printed", "centered", "exact"])
def test_jacobian_matches_sympy(model):
    ap, au = S.accelerations(model)
    subs = {S.PARAMETER_SYMBOLS[k]: getattr(PARAMS, k) for k in S.PARAMETER_SYMBOLS}
    st = (S.phi, S.dphi, S.u, S.du)
    f = sp.lambdify((S.t,) + st, sp.Matrix([ap, au]).jacobian(st).subs(subs), "numpy")
    y = np.array([0.4, -0.3, PARAMS.u_s(model) + 0.1, 0.2])
    J = np.empty((4, 4))
    models.jacobian(models.model_id(model), 0.7, y, models.pack(PARAMS, model), J)
    np.testing.assert_allclose(J[[1, 3]], np.array(f(0.7, *y), dtype=float), rtol=1e-12, atol=1e-12)


def test_linear_jacobian_is_exact_jacobian_at_equilibrium():
    p = Parameters(C1=0.3, C2=0.2, k2=3.0)
    y = np.array([0.0, 0.0, p.u_s("exact"), 0.0])
    Je, Jl = np.empty((4, 4)), np.empty((4, 4))
    models.jacobian(2, 0.0, y, models.pack(p, "exact"), Je)
    models.jacobian(3, 0.0, y, models.pack(p, "linear"), Jl)
    np.testing.assert_allclose(Jl, Je, rtol=1e-13, atol=1e-14)


def test_variational_rhs_layout():
    mid = models.model_id("exact")
    pk = models.pack(PARAMS, "exact")
    x = np.array([0.2, 0.1, PARAMS.u_s("exact"), -0.1])
    Phi = np.arange(16.0).reshape(4, 4) / 7.0
    y = np.concatenate([x, Phi.ravel()])
    dy = np.empty(20)
    models.rhs(models.VARIATIONAL + mid, 1.1, y, pk, dy)
    d4 = np.empty(4)
    models.rhs(mid, 1.1, x, pk, d4)
    J = np.empty((4, 4))
    models.jacobian(mid, 1.1, x, pk, J)
    np.testing.assert_allclose(dy[:4], d4, rtol=1e-15)
    np.testing.assert_allclose(dy[4:].reshape(4, 4), J @ Phi, rtol=1e-13)


# ---- shooting, Floquet, continuation ----------------------------------------------------------
import math  # noqa: E402

from scipy.integrate import solve_ivp  # noqa: E402

from pendabsorb.dynamics.orbits import (  # noqa: E402
    OrbitOptions,
    follow_orbits,
    follow_period_doubled,
    forcing_period,
    linear_response,
    locate_period_doubling,
    periodic_orbit,
    resonance_rows,
)
from pendabsorb.errors import ParameterError  # noqa: E402
from pendabsorb.model.presets import preset  # noqa: E402


def _exact_linear_phi(p: Parameters, w: float):
    """Closed form of the linear model's torque response, from the reduced parameters alone:
    I0 phi'' + c1 phi' + g G0 phi = f cos(w t)  ->  phi = Re(Q e^{iwt})."""
    r = p.reduced
    us = r.u_s["linear"]
    I0 = p.M / (p.M + p.m) + r.beta * (p.ell + p.ell0 + us) ** 2
    k = p.g * (1.0 / r.ellc + r.beta * us)
    return r.f / (k - I0 * w * w + 1j * r.c1 * w)


def test_linear_limit_continued_amplitudes_equal_exact_response():
    p = preset("primary", "linear", eps=0.1)
    w1 = p.Omega1
    br = follow_orbits(p, model="linear", vary="Omega1", start=0.9 * w1, stop=1.1 * w1, points=60)
    assert br.status == "done" and br.lam[-1] == pytest.approx(1.1 * w1, rel=1e-14)
    assert br.lam.min() < w1 < br.lam.max()
    Q = np.array([_exact_linear_phi(p, w) for w in br.lam])
    rel_amp = np.abs(br.phi_amp / np.abs(Q) - 1)
    # phi(0) = Re Q, dphi(0) = Re(i w Q)
    rel_x = np.maximum(np.abs(br.x0[:, 0] - Q.real), np.abs(br.x0[:, 1] - (1j * br.lam * Q).real) / br.lam) / np.abs(Q)
    assert rel_amp.max() <= 1e-8 and rel_x.max() <= 1e-8
    assert br.stable.all() and not br.labels
    # multipliers of a damped linear oscillator: exp(lambda T) with lambda the eigenvalues
    r = p.reduced
    I0 = r.inertia0["linear"]
    k = p.g * (1 / r.ellc + r.beta * r.u_s["linear"])
    lam = np.roots([I0, r.c1, k])
    T = 2 * math.pi / br.lam[0]
    mu_phi = np.sort_complex(np.exp(lam * T))
    got = br.multipliers[0]
    assert min(abs(got - mu_phi[0])) < 1e-9 and min(abs(got - mu_phi[1])) < 1e-9


def test_linear_pivot_response_in_u_and_phi():
    # the pivot drives phi through b and u through a; continue in Omega across omega2
    p = Parameters(C1=0.05, C2=0.04, a=0.002, b=0.003, Omega=4.0, phi0=0.0)
    w2 = p.omega_linear("linear")[1]
    br = follow_orbits(p, model="linear", vary="Omega", start=0.9 * w2, stop=1.1 * w2, points=40)
    assert br.status == "done"
    r = p.reduced
    for i in range(0, len(br), 7):
        W = br.lam[i]
        Qv = W * W * p.a / (r.omega2_lin["linear"] ** 2 - W * W + 1j * r.c2 * W)
        assert br.u_amp[i] == pytest.approx(abs(Qv), rel=1e-8)
        assert linear_response(p.with_values(Omega=W))["u_amp"] == pytest.approx(abs(Qv), rel=1e-12)


def test_monodromy_matches_scipy_finite_differences():
    # exact model, both forcings commensurate (Omega = 2 Omega1): a known-answer check of the
    # variational equations against central differences of a tight solve_ivp flow
    p = Parameters(C1=0.05, C2=0.05, F=0.05, Omega1=2.5, Omega=5.0, a=0.003, b=0.002)
    orb = periodic_orbit(p, model="exact")
    assert orb.success
    assert orb.period == pytest.approx(2 * math.pi / 2.5, rel=1e-15)
    f = models.rhs_python(p, "exact")

    def flow(x):
        s = solve_ivp(f, (0, orb.period), x, method="DOP853", rtol=1e-13, atol=1e-14)
        return s.y[:, -1]

    np.testing.assert_allclose(flow(orb.x0), orb.x0, atol=1e-9)
    h = 1e-6
    Mfd = np.column_stack([(flow(orb.x0 + h * e) - flow(orb.x0 - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(orb.monodromy, Mfd, atol=2e-7)
    assert orb.stable == (np.max(np.abs(np.linalg.eigvals(Mfd))) < 1)


@pytest.fixture(scope="module")
def primary_branch():
    p = preset("primary", "centered", eps=0.1).with_values(f_hat=3.0)
    w1 = p.Omega1
    return p, follow_orbits(p, model="centered", vary="Omega1", start=0.995 * w1, stop=1.02 * w1, points=80)


def test_folds_have_a_multiplier_at_plus_one(primary_branch):
    p, br = primary_branch
    assert br.status == "done"
    folds = br.indices("fold")
    assert len(folds) == 2
    for i in folds:
        # the fold is located by the tangent alone; the monodromy there has mu = 1
        assert np.min(np.abs(br.multipliers[i] - 1.0)) < 1e-6
    i1, i2 = folds
    # stable - unstable - stable, switching exactly at the folds
    assert br.stable[:i1].all() and not br.stable[i1 + 1:i2].any() and br.stable[i2 + 1:].all()
    # and away from the folds no multiplier is near +1 on the middle branch's neighbours
    assert np.max(np.abs(br.multipliers[(i1 + i2) // 2])) > 1 + 1e-3


def test_period_and_quasi_periodic_message():
    p = Parameters(F=0.1, Omega1=2.0, Omega=3.0, a=0.01)
    assert forcing_period(p) == pytest.approx(2 * math.pi * 2 / 2.0)
    with pytest.raises(ParameterError, match="quasi-periodic"):
        forcing_period(p.with_values(Omega=2.0 * math.sqrt(2)))
    with pytest.raises(ParameterError, match="quasi-periodic"):
        periodic_orbit(p.with_values(Omega=2.0 * math.sqrt(2)), model="centered")
    with pytest.raises(ParameterError, match="quasi-periodic"):
        follow_orbits(p, model="centered", vary="Omega1", start=1.9, stop=2.1)
    with pytest.raises(ParameterError):
        forcing_period(Parameters())  # no forcing at all
    assert forcing_period(Parameters(Omega=3.0, b=0.01)) == pytest.approx(2 * math.pi / 3.0)
    with pytest.raises(ParameterError):
        follow_orbits(p, model="centered", vary="k1", start=1, stop=2)
    with pytest.raises(ParameterError):
        OrbitOptions(samples=3)


def test_resonance_rows_columns(primary_branch):
    p, _ = primary_branch
    w1 = p.Omega1
    rows = resonance_rows(p, model="centered", vary="Omega1", start=0.98 * w1, stop=0.99 * w1, points=10,
                          method="orbits")
    assert rows and set(rows[0]) == {"Omega1", "branch", "phi_amp", "u_amp", "a1", "a2", "stable", "label",
                                     "multipliers"}
    assert all(len(r["multipliers"].split(";")) == 4 for r in rows)
    # a1 is the scaled amplitude of phi's first harmonic: about phi_amp/eps for a near-sinusoid
    assert rows[0]["a1"] == pytest.approx(rows[0]["phi_amp"] / p.eps, rel=0.05)
    with pytest.raises(ParameterError):
        resonance_rows(p, vary="Omega1", start=1, stop=2, method="mst")


def test_period_doubling_detected_located_and_followed():
    # saturation: the pivot drives the absorber at Omega = omega2 = 2 omega1; past a threshold
    # the phi = 0 orbit loses stability through mu = -1 and the pendulum answers at Omega/2
    p = preset("saturation", "centered", eps=0.1)
    br = follow_orbits(p, model="centered", vary="a", start=1e-6, stop=2e-4, points=40)
    assert br.status == "done"
    pds = br.indices("period-doubling")
    assert len(pds) == 1
    assert np.all(np.abs(br.x0[:, :2]) < 1e-12)  # the semi-trivial branch: phi = 0
    pd = locate_period_doubling(br, pds[0])
    assert np.min(np.abs(pd["multipliers"] + 1)) < 1e-8
    assert br.lam[pds[0]] <= pd["lam"] <= br.lam[pds[0] + 1]
    assert br.stable[br.lam < pd["lam"]].all() and not br.stable[br.lam > pd["lam"]].any()
    b2 = follow_period_doubled(br, points=20)
    assert b2.status == "done" and b2.period_multiple == 2 and len(b2) > 3
    np.testing.assert_allclose(b2.period, 2 * br.period[0], rtol=1e-14)
    assert b2.stable.all() and np.all(b2.phi_amp > 1e-3) and np.all(np.diff(b2.phi_amp) > 0)
    # saturation: on the coupled branch the absorber keeps the amplitude it had at threshold
    u_thr = np.interp(pd["lam"], br.lam, br.u_amp)
    np.testing.assert_allclose(b2.u_amp, u_thr, rtol=0.02)


def _mst_available():
    try:
        from pendabsorb.perturbation import resonance_curve  # noqa: F401
    except ImportError:
        try:
            from pendabsorb.perturbation.steady import resonance_curve  # noqa: F401
        except ImportError:
            return False
    return True


@pytest.mark.skipif(not _mst_available(), reason="perturbation engine not installed")
@pytest.mark.parametrize("name,resonance", [("primary", "primary"), ("internal-1to1", "primary,internal-1to1"),
                                            ("internal-2to1", "primary,internal-2to1")])
def test_full_equations_agree_with_multiple_scales_at_eps_005(name, resonance):
    from pendabsorb.dynamics.orbits import compare_resonance

    p = preset(name, "centered", eps=0.05)
    w1 = p.Omega1
    c = compare_resonance(p, model="centered", resonance=resonance, vary="Omega1", start=0.995 * w1,
                          stop=1.005 * w1, points=60)
    assert c["full"].status == "done"
    assert all(b["n_compared"] >= 20 for b in c["branches"])
    assert c["max_rel_gap"] <= 0.03
    for b in c["branches"]:  # folds where the full equations fold, to a small fraction of the window
        assert all(abs(g) < 1e-3 * w1 for g in b["fold_gaps"])
        assert len(b["mst_folds"]) == len(b["full_folds"])
    br = c["full"]
    if name == "internal-2to1":
        # between the folds the 2:1 response is amplitude-modulated: a complex pair of multipliers
        # leaves the unit circle (Neimark-Sacker) and comes back
        ns = br.indices("neimark-sacker")
        assert len(ns) == 2
        for i in ns:
            mu = br.multipliers[i]
            k = np.argmin(np.abs(np.abs(mu) - 1))
            assert abs(abs(mu[k]) - 1) < 2e-2 and abs(mu[k].imag) > 1e-3
        assert not br.stable[ns[0] + 1:ns[1]].any()


def test_eps_branch_holds_the_hatted_values():
    # linear model at exact resonance: |phi| = f/(c1 w) = eps f_hat'/(c1_hat' w), so with the
    # hatted values held (scaled entry) the amplitude is exactly proportional to eps
    from pendabsorb.dynamics.orbits import params_with

    p = preset("primary", "linear", eps=0.05)
    br = follow_orbits(p, model="linear", vary="eps", start=0.05, stop=0.15, points=20)
    assert br.status == "done" and br.lam[-1] == pytest.approx(0.15)
    ratio = br.phi_amp / br.lam
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-8)
    q = params_with(p, "eps", 0.1)
    assert q.scaled.f_hat == pytest.approx(p.scaled.f_hat) and q.scaled.c1_hat == pytest.approx(p.scaled.c1_hat)


def test_points_stream_and_cancel():
    p = preset("primary", "linear", eps=0.1)
    w1 = p.Omega1
    seen = []

    def on_point(lam, d):
        seen.append((lam, d["phi_amp"], d["stable"]))
        return len(seen) < 5  # stop after the fifth orbit

    br = follow_orbits(p, model="linear", vary="Omega1", start=0.9 * w1, stop=1.1 * w1, points=60, on_point=on_point)
    assert br.status == "stopped" and len(br) == 5 == len(seen)
    np.testing.assert_allclose([s[1] for s in seen], br.phi_amp, rtol=1e-14)
