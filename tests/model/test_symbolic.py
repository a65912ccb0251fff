"""The numeric kernels against an independent sympy derivation from T and V (Eq. 2)."""

import numpy as np
import pytest
import sympy as sp

from pendabsorb import Parameters
from pendabsorb.model import equations as mo
from pendabsorb.model import symbolic as S


def _series_in_phi(expr, order=4):
    """Taylor-expand in phi to O(phi^order), treating every other symbol as a constant."""
    x = sp.Symbol("x")
    e = expr.subs(S.phi, x)
    return sp.expand(sp.series(e, x, 0, order).removeO().subs(x, S.phi))


@pytest.mark.parametrize("model", ["printed", "centered", "exact"])
def test_kernel_equals_sympy_at_random_states(model):
    rng = np.random.default_rng(7)
    ddphi, ddu = S.accelerations(model)
    for trial in range(4):
        p = Parameters(M=rng.uniform(0.5, 3), m=rng.uniform(0.2, 2), ell=rng.uniform(0.5, 2), ell0=rng.uniform(0, 1),
                       k1=rng.uniform(5, 40), k2=rng.uniform(-0.5, 3), C1=rng.uniform(0, 1), C2=rng.uniform(0, 1),
                       F=rng.uniform(0, 2), Omega=rng.uniform(0, 5), Omega1=rng.uniform(0, 5), a=rng.uniform(0, .3),
                       b=rng.uniform(0, .3))
        if trial == 0:  # the fixed-pivot path of the kernels (no cos/sin of Omega t), with a, b set
            p = p.with_values(Omega=0.0)
        subs = {sym: getattr(p, name) for name, sym in S.PARAMETER_SYMBOLS.items()}
        f = sp.lambdify((S.t, S.phi, S.dphi, S.u, S.du), [ddphi.subs(subs), ddu.subs(subs)], "math")
        pk = mo.pack(p, model)
        for _ in range(5):
            t = rng.uniform(0, 20)
            y = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-2, 2), rng.uniform(-0.3, 0.6), rng.uniform(-1, 1)])
            dy = np.zeros(4)
            mo.rhs(mo.MODEL_ID[model], t, y, pk, dy)
            ref = f(t, *y)
            assert dy[0] == y[1] and dy[2] == y[3]
            np.testing.assert_allclose(dy[[1, 3]], ref, rtol=1e-11, atol=1e-11)
            # the plain-Python twin used as the scipy reference is the same function
            np.testing.assert_allclose(mo.rhs_python(p, model)(t, y), dy, rtol=1e-13, atol=1e-13)


def test_exact_u_equation_expands_to_eq7_and_phi_equation_differs_by_bob_inertia():
    Rphi_e, Ru_e = S.residuals("exact")
    Rphi_p, Ru_p = S.residuals("printed")
    # u equation: Taylor expansion of the exact one to O(phi^3) is Eq. (7) term for term
    assert sp.simplify(_series_in_phi(Ru_e) - Ru_p) == 0
    # phi equation: Eq. (6) over-counts the inertia by m/(m+M) phi''
    diff = sp.simplify(Rphi_p - _series_in_phi(Rphi_e))
    assert sp.simplify(diff - S.m / (S.m + S.M) * S.ddphi) == 0


def test_centered_differs_from_printed_by_the_constant_gravity_term_only():
    Ru_p = S.residuals("printed")[1]
    Ru_c = S.residuals("centered")[1]
    assert sp.simplify(Ru_p - Ru_c + S.g) == 0
    assert sp.simplify(S.residuals("printed")[0] - S.residuals("centered")[0]) == 0


@pytest.mark.parametrize("model", ["printed", "exact"])
def test_static_sag_is_an_equilibrium_of_the_model(model):
    p = Parameters(k2=3.0)
    y = mo.initial_state(p.with_values(phi0=0.0), model)
    dy = np.zeros(4)
    mo.rhs(mo.MODEL_ID[model], 0.0, y, mo.pack(p, model), dy)
    assert abs(dy[3]) < 1e-12 and abs(dy[1]) < 1e-15


@pytest.mark.parametrize("model", ["printed", "centered", "exact"])
def test_linear_frequencies_are_the_eigenvalues_of_the_linearised_kernel(model):
    """docs/physics.md section 3 formulas against a finite-difference Jacobian of the kernel at equilibrium."""
    p = Parameters(k2=3.0, phi0=0.0)
    y0 = mo.initial_state(p, model)
    pk = mo.pack(p, model)
    J = np.zeros((4, 4))
    h = 1e-7
    for j in range(4):
        yp, ym = y0.copy(), y0.copy()
        yp[j] += h
        ym[j] -= h
        fp, fm = np.zeros(4), np.zeros(4)
        mo.rhs(mo.MODEL_ID[model], 0.0, yp, pk, fp)
        mo.rhs(mo.MODEL_ID[model], 0.0, ym, pk, fm)
        J[:, j] = (fp - fm) / (2 * h)
    w = np.sort(np.abs(np.linalg.eigvals(J).imag))[::2]
    w1, w2 = p.omega_linear(model)
    np.testing.assert_allclose(np.sort(w), np.sort([w1, w2]), rtol=1e-6)


def _kernel(model, t, y, p):
    dy = np.zeros(4)
    mo.rhs(mo.MODEL_ID[model], t, y, mo.pack(p, model), dy)
    return dy


def test_linear_model_is_the_first_order_expansion_of_exact():
    """State Jacobian of exact at rest equals linear's; so does the first-order response to f, a, b."""
    rest = Parameters(k2=3.0, phi0=0.0, C1=0.1, C2=0.2, Omega=1.7, Omega1=2.0)
    rng = np.random.default_rng(3)
    y_eq = mo.initial_state(rest, "exact")
    for _ in range(5):
        t = rng.uniform(0, 10)
        d = rng.normal(size=4) * 1e-6
        de = _kernel("exact", t, y_eq + d, rest) - _kernel("exact", t, y_eq, rest)
        dl = _kernel("linear", t, y_eq + d, rest) - _kernel("linear", t, y_eq, rest)
        np.testing.assert_allclose(dl, de, rtol=1e-4, atol=1e-14)
        for name in ("F", "a", "b"):
            forced = rest.with_values(**{name: 1e-6})
            de = _kernel("exact", t, y_eq, forced) - _kernel("exact", t, y_eq, rest)
            dl = _kernel("linear", t, y_eq, forced) - _kernel("linear", t, y_eq, rest)
            np.testing.assert_allclose(dl, de, rtol=1e-5, atol=1e-16)
